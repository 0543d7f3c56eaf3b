"""Adaptive: a recurrent policy over the last observations, trained with domain randomisation.

The policy (a 200-unit ReLU embedding, then a 200-unit LSTM over the last ``history``
observations) can in principle infer the environment from how it responds; it is pre-trained
like Robust, on random tasks, and restarted and adapted at every period.
"""

from __future__ import annotations

import torch

from llirl.envs.batched import BatchedTaskEnv
from llirl.methods.robust import Robust
from llirl.policies.recurrent import RecurrentGaussianActor


class Adaptive(Robust):
    """Robust's protocol with :class:`~llirl.policies.RecurrentGaussianActor`.

    Keyword Args:
        history: observations in the policy's window. Defaults to ``5``.
        embed: embedding width. Defaults to ``200``.
        hidden: LSTM width. Defaults to ``200``.
        pretrain_iterations, pretrain_cache, pretrain_cache_dir: as for Robust.
    """

    name = "adaptive"

    def __init__(self, *, history: int = 5, embed: int = 200, hidden: int = 200, **kwargs) -> None:
        super().__init__(**kwargs)
        self.history, self.embed, self.hidden = int(history), int(embed), int(hidden)

    def make_actor(
        self, env: BatchedTaskEnv, generator: torch.Generator, *, init_std: float
    ) -> RecurrentGaussianActor:
        return RecurrentGaussianActor(
            env.obs_dim,
            env.act_dim,
            history=self.history,
            embed=self.embed,
            hidden=self.hidden,
            init_std=float(init_std),
            generator=generator,
        )

    def cache_settings(self) -> dict:
        return {**super().cache_settings(), "history": self.history, "embed": self.embed,
                "hidden": self.hidden}  # fmt: skip
