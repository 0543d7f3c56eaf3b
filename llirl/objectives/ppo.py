"""PPO's clipped surrogate on padded batches of complete episodes.

:class:`MaskedPPOLoss` is torchrl's ``ClipPPOLoss`` applied to the valid steps of an
:class:`~llirl.collectors.EpisodeCollector` batch (``[m, T]`` with a ``("collector", "mask")``):
the mean over valid steps of ``min(r A, clip(r, 1 - eps, 1 + eps) A)``, as in the authors' code
(``weighted_mean`` over the episode mask). The advantage is read from the batch, where
:class:`~llirl.objectives.LinearBaselineAdvantage` (or any other estimator) has put it; there is
no critic network, and no entropy bonus by default, as in the paper.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import ClipPPOLoss


class MaskedPPOLoss(ClipPPOLoss):
    """``ClipPPOLoss`` over the valid steps of a padded ``[m, T]`` batch, without a critic.

    Args:
        actor: a policy with ``get_dist(tensordict)`` (:class:`~llirl.policies.GaussianMLPActor`,
            :class:`~llirl.policies.RecurrentGaussianActor`).

    Keyword Args:
        clip_epsilon: the ratio clip. Defaults to ``0.2``.
        entropy_coeff: weight of an entropy bonus; ``0`` for none (the paper's). Defaults to
            ``0.0``.
        mask_key: the valid-step mask. Defaults to ``("collector", "mask")``.
        log_prob_key: the behaviour policy's log-probabilities. Defaults to
            ``"action_log_prob"``.
    """

    def __init__(
        self,
        actor: torch.nn.Module,
        *,
        clip_epsilon: float = 0.2,
        entropy_coeff: float = 0.0,
        mask_key: NestedKey = ("collector", "mask"),
        log_prob_key: NestedKey = "action_log_prob",
    ) -> None:
        if not 0.0 < clip_epsilon < 1.0:
            raise ValueError(f"clip_epsilon must be in (0, 1), got {clip_epsilon}")
        if entropy_coeff < 0:
            raise ValueError(f"entropy_coeff must be >= 0, got {entropy_coeff}")
        super().__init__(
            actor_network=actor,
            critic_network=None,
            clip_epsilon=float(clip_epsilon),
            entropy_bonus=entropy_coeff > 0,
            entropy_coeff=float(entropy_coeff) if entropy_coeff > 0 else None,
            normalize_advantage=False,
            reduction="mean",
        )
        self.mask_key = mask_key
        self.set_keys(sample_log_prob=log_prob_key)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.mask_key in tensordict.keys(include_nested=True):
            tensordict = tensordict[tensordict.get(self.mask_key)]
        return super().forward(tensordict)


__all__ = ["MaskedPPOLoss"]
