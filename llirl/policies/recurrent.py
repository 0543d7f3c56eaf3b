"""The recurrent Gaussian policy of the Adaptive baseline: an LSTM over the last observations.

The action at step ``t`` depends on the window of the last ``history`` observations (the first
observation repeated before an episode has that many). The LSTM runs over the window from a zero
state at every step, rather than carrying its hidden state through the episode, for one reason:
training then evaluates exactly the log-probabilities of the actions as they were sampled, from
the same windows, without storing or replaying hidden states. (The authors' code did the same.)
The collector keeps the windows and writes them as ``"observation_history"``.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torch.distributions import Independent

from llirl.policies.gaussian import (
    diagonal_normal,
    diagonal_normal_log_prob,
    sample_diagonal_normal,
)


class RecurrentGaussianActor(TensorDictModuleBase):
    """Embedding (ReLU) then LSTM over an observation window, Gaussian head, learned log-std.

    Args:
        obs_dim: observation size.
        act_dim: action size.

    Keyword Args:
        history: the window length. Defaults to ``5``.
        embed: embedding width. Defaults to ``200``.
        hidden: LSTM width. Defaults to ``200``.
        init_std: initial standard deviation. Defaults to ``1.0``.
        generator: the generator actions are sampled from.
    """

    observation_key = "observation_history"

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        *,
        history: int = 5,
        embed: int = 200,
        hidden: int = 200,
        init_std: float = 1.0,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if history < 1:
            raise ValueError(f"history must be >= 1, got {history}")
        self.in_keys = [self.observation_key]
        self.out_keys = ["action", "action_log_prob"]
        self.obs_dim, self.act_dim, self.history = int(obs_dim), int(act_dim), int(history)
        self.init_std = float(init_std)
        self.embed = nn.Sequential(nn.Linear(obs_dim, embed), nn.ReLU())
        self.lstm = nn.LSTM(embed, hidden, batch_first=True)
        self.head = nn.Linear(hidden, act_dim)
        self.log_std = nn.Parameter(torch.full((act_dim,), math.log(init_std)))
        self.generator = generator
        self.reset_parameters()

    @torch.no_grad()
    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """Xavier-uniform weights, zero biases, ``std = init_std``."""
        for name, p in self.named_parameters():
            if name == "log_std":
                p.fill_(math.log(self.init_std))
            elif p.dim() >= 2:
                nn.init.xavier_uniform_(p, generator=generator)
            else:
                nn.init.zeros_(p)

    def loc(self, window: torch.Tensor) -> torch.Tensor:
        """Action means for windows ``[..., history, obs_dim]``."""
        lead = window.shape[:-2]
        seq = window.reshape(-1, *window.shape[-2:])
        out, _ = self.lstm(self.embed(seq))
        return self.head(out[:, -1]).reshape(*lead, self.act_dim)

    def sample(self, window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return sample_diagonal_normal(self.loc(window), self.log_std, self.generator)

    def log_prob(self, window: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return diagonal_normal_log_prob(action, self.loc(window), self.log_std)

    def get_dist(self, tensordict: TensorDictBase) -> Independent:
        """The action distribution as a ``torch.distributions`` object (for torchrl losses)."""
        return diagonal_normal(self.loc(tensordict.get(self.observation_key)), self.log_std)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action, log_prob = self.sample(tensordict.get(self.observation_key))
        tensordict.set("action", action)
        tensordict.set("action_log_prob", log_prob)
        return tensordict
