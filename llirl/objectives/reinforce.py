"""REINFORCE without a critic, as the paper uses on the navigation tasks.

The loss is ``-sum_{i,t} mask * log pi(a_it | s_it) * G_it / sum mask`` with the discounted
reward-to-go ``G_it = sum_{k >= t} gamma^(k - t) r_ik``: the mean over valid steps, as in the
authors' code (``weighted_mean`` over the episode mask). Steps after an episode ended are masked
out, so early-terminating episodes neither add terms nor leak rewards.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from llirl.collectors.layout import MASK_KEY, as_episodes, require_keys


def discounted_reward_to_go(reward: torch.Tensor, gamma: float) -> torch.Tensor:
    """Discounted reward-to-go along the last dimension of ``reward`` (``[..., T]``).

    Computed as one product with the upper-triangular matrix of ``gamma^(k - t)``, which is
    exact and faster than a reversed loop over time for horizons of a few hundred steps.
    """
    horizon = reward.shape[-1]
    idx = torch.arange(horizon, device=reward.device, dtype=reward.dtype)
    power = idx.unsqueeze(0) - idx.unsqueeze(1)  # [t, k] = k - t
    discount = torch.where(power >= 0, gamma ** power.clamp(min=0), torch.zeros_like(power))
    return reward @ discount.transpose(0, 1)


def reinforce_objective(
    log_prob: torch.Tensor,
    reward: torch.Tensor,
    mask: torch.Tensor,
    gamma: float,
    *,
    normalize_returns: bool = False,
) -> torch.Tensor:
    """The REINFORCE loss of one batch ``[..., T]``: mean over valid steps of ``-log pi * G``.

    Args:
        log_prob: log-probabilities of the actions taken, ``[..., T]``.
        reward: rewards ``[..., T]`` (steps past an episode's end are masked here).
        mask: the valid steps ``[..., T]``.
        gamma: the discount of the reward-to-go.
        normalize_returns: standardise the reward-to-go over the valid steps.
    """
    mask = mask.to(log_prob.dtype)
    returns = discounted_reward_to_go(reward * mask, gamma)
    valid = mask.sum().clamp(min=1.0)
    if normalize_returns:
        mean = (returns * mask).sum() / valid
        std = (((returns - mean) * mask).pow(2).sum() / valid).sqrt()
        returns = (returns - mean) / (std + 1e-8)
    return -(log_prob * returns.detach() * mask).sum() / valid


class ReinforceLoss(LossModule):
    """Vanilla policy gradient with discounted reward-to-go and no baseline.

    Args:
        actor: a policy with ``log_prob(observation, action)``, e.g.
            :class:`~llirl.policies.GaussianMLPActor`, or a stock torchrl
            ``ProbabilisticActor`` (its ``get_dist``; a per-dimension log-probability is summed
            over the action's last dimension).

    The batch may come in any collector layout (see :func:`~llirl.collectors.layout.as_episodes`):
    the reward-to-go is summed inside each episode.

    Keyword Args:
        gamma: the discount factor, in ``(0, 1]``. Defaults to ``0.99``.
        normalize_returns: standardise the reward-to-go over the valid steps of the batch.
            Defaults to ``False`` (the paper's vanilla form).

    Examples:
        >>> from llirl.policies import GaussianMLPActor
        >>> loss = ReinforceLoss(GaussianMLPActor(2, 2), gamma=0.99)
        >>> sorted(loss.tensor_keys.__dict__)
        ['action', 'mask', 'observation', 'reward']
    """

    @dataclass
    class _AcceptedKeys:
        observation: NestedKey = "observation"
        action: NestedKey = "action"
        reward: NestedKey = ("next", "reward")
        mask: NestedKey = ("collector", "mask")

    default_keys = _AcceptedKeys
    actor: Any

    def __init__(
        self, actor: torch.nn.Module, *, gamma: float = 0.99, normalize_returns: bool = False
    ):
        super().__init__()
        if not 0.0 < float(gamma) <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        self.actor = actor
        self.gamma = float(gamma)
        self.normalize_returns = bool(normalize_returns)
        self._set_in_keys()

    def _set_in_keys(self) -> None:
        keys = self.tensor_keys
        self._in_keys = [keys.observation, keys.action, keys.reward, keys.mask]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        self._set_in_keys()

    @property
    def in_keys(self) -> list[NestedKey]:
        return self._in_keys

    @property
    def out_keys(self) -> list[NestedKey]:
        return ["loss_objective"]

    def _log_prob(self, tensordict: TensorDictBase) -> torch.Tensor:
        keys = self.tensor_keys
        action = tensordict.get(keys.action)
        if isinstance(self.actor, ProbabilisticTensorDictSequential):
            log_prob = self.actor.get_dist(tensordict).log_prob(action)
            return log_prob.sum(-1) if log_prob.shape == action.shape else log_prob
        return self.actor.log_prob(tensordict.get(keys.observation), action)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        require_keys(tensordict, [keys.observation, keys.action, keys.reward], "ReinforceLoss")
        tensordict = as_episodes(tensordict, mask_key=keys.mask)
        mask = tensordict.get(MASK_KEY)
        reward = tensordict.get(keys.reward).squeeze(-1)
        log_prob = self._log_prob(tensordict)
        loss = reinforce_objective(
            log_prob, reward, mask, self.gamma, normalize_returns=self.normalize_returns
        )
        return TensorDict({"loss_objective": loss}, batch_size=[])
