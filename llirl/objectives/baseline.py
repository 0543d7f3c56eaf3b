"""The linear feature baseline (Duan et al. 2016) and generalised advantage estimation over it.

torchrl has no fitted, non-neural value function, so this module provides one: a linear map of
the features ``[s, s^2, t/100, (t/100)^2, (t/100)^3, 1]`` (zero on padded steps), refitted on every
batch to the discounted returns by ridge regression, as the paper's PPO learner does on the
locomotion tasks. :class:`LinearBaselineAdvantage` writes ``"state_value"`` and ``"advantage"``
(GAE over that baseline) into a collected ``[m, T]`` batch, so any torchrl loss that reads an
advantage (``ClipPPOLoss`` among them) can train on it; it is also a ``TrainerHookBase`` that
registers at the ``Trainer``'s ``"batch_process"`` point.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.trainers import Trainer, TrainerHookBase

from llirl.collectors.layout import MASK_KEY, as_episodes, is_padded, require_keys, scatter_back
from llirl.errors import NumericalError
from llirl.objectives.reinforce import discounted_reward_to_go

#: The time feature is the step index over this scale (the authors' horizon).
TIME_SCALE = 100.0


def baseline_features(observation: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Features ``[m, T, 2 * obs_dim + 4]`` of a padded batch; zero where ``mask`` is false."""
    valid = mask.to(observation.dtype).unsqueeze(-1)
    obs = observation * valid
    steps = observation.shape[-2]
    t = torch.arange(steps, device=obs.device, dtype=obs.dtype) / TIME_SCALE
    t = t.view(*([1] * (obs.dim() - 2)), steps, 1).expand(*obs.shape[:-1], 1) * valid
    return torch.cat([obs, obs.pow(2), t, t.pow(2), t.pow(3), valid], dim=-1)


def generalized_advantage(
    reward: torch.Tensor, value: torch.Tensor, mask: torch.Tensor, gamma: float, lmbda: float
) -> torch.Tensor:
    """GAE ``[m, T]`` for complete episodes, the value past an episode's last step being zero.

    ``delta_t = r_t + gamma V_{t+1} - V_t`` (``V`` zero on padded steps and after the last one),
    and the advantage is the ``gamma * lmbda``-discounted sum of future deltas, computed as one
    matrix product like the reward-to-go. With ``lmbda = 1`` it is the discounted return minus
    the baseline.
    """
    valid = mask.to(value.dtype)
    value = value * valid
    next_value = torch.cat([value[..., 1:], torch.zeros_like(value[..., :1])], dim=-1)
    delta = (reward * valid + gamma * next_value - value) * valid
    return discounted_reward_to_go(delta, gamma * lmbda) * valid


class LinearFeatureBaseline(torch.nn.Module):
    """A linear value function of hand-made features, refitted by ridge regression.

    Args:
        obs_dim: the observation size.
        reg_coeff: the ridge coefficient; raised (by 10 at a time, five tries) when the normal
            equations are singular, as in the authors' code.
    """

    weight: torch.Tensor

    def __init__(self, obs_dim: int, reg_coeff: float = 1e-5) -> None:
        super().__init__()
        if reg_coeff < 0:
            raise ValueError(f"reg_coeff must be >= 0, got {reg_coeff}")
        self.obs_dim = int(obs_dim)
        self.reg_coeff = float(reg_coeff)
        self.register_buffer("weight", torch.zeros(self.feature_dim))

    @property
    def feature_dim(self) -> int:
        return 2 * self.obs_dim + 4

    def fit(self, observation: torch.Tensor, mask: torch.Tensor, returns: torch.Tensor) -> None:
        """Fits the weights to ``returns`` on the valid steps (in double precision).

        Solves ``(X^T X + reg I) w = X^T y``; padded steps have zero features and do not count.
        """
        x = baseline_features(observation, mask).reshape(-1, self.feature_dim).double()
        y = (returns * mask.to(returns.dtype)).reshape(-1, 1).double()
        gram, rhs = x.T @ x, x.T @ y
        eye = torch.eye(self.feature_dim, dtype=gram.dtype, device=gram.device)
        reg = self.reg_coeff
        for _ in range(5):
            factor, info = torch.linalg.cholesky_ex(gram + reg * eye)
            if int(info) == 0:
                solution = torch.cholesky_solve(rhs, factor).squeeze(-1)
                if bool(torch.isfinite(solution).all()):
                    self.weight.copy_(solution.to(self.weight.dtype))
                    return
            reg += 10.0
        raise NumericalError("linear baseline fit (normal equations singular)")

    def forward(self, observation: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The baseline's values ``[m, T]`` (zero on padded steps)."""
        return baseline_features(observation, mask) @ self.weight.to(observation.dtype)


class LinearBaselineAdvantage(TrainerHookBase):
    """Writes ``state_value`` and ``advantage`` into a collected batch of complete episodes.

    Each call refits a :class:`LinearFeatureBaseline` to the batch's discounted returns, then
    computes GAE over it and, by default, standardises the advantage over the valid steps (the
    authors' ``weighted_normalize``).

    Args:
        obs_dim: the observation size (the baseline is built lazily from the first batch when
            ``None``).

    Keyword Args:
        gamma: the discount. Defaults to ``0.99``.
        lmbda: GAE's lambda. Defaults to ``1.0``.
        reg_coeff: the baseline's ridge coefficient. Defaults to ``1e-5``.
        normalize: standardise the advantage over the valid steps. Defaults to ``True``.
        observation_key, reward_key, mask_key, value_key, advantage_key: tensordict keys.
    """

    def __init__(
        self,
        obs_dim: int | None = None,
        *,
        gamma: float = 0.99,
        lmbda: float = 1.0,
        reg_coeff: float = 1e-5,
        normalize: bool = True,
        observation_key: NestedKey = "observation",
        reward_key: NestedKey = ("next", "reward"),
        mask_key: NestedKey = ("collector", "mask"),
        value_key: NestedKey = "state_value",
        advantage_key: NestedKey = "advantage",
    ) -> None:
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        if not 0.0 <= lmbda <= 1.0:
            raise ValueError(f"lmbda must be in [0, 1], got {lmbda}")
        self.gamma, self.lmbda, self.normalize = float(gamma), float(lmbda), bool(normalize)
        self.reg_coeff = float(reg_coeff)
        self.baseline = None if obs_dim is None else LinearFeatureBaseline(obs_dim, reg_coeff)
        self.keys = {
            "observation": observation_key,
            "reward": reward_key,
            "mask": mask_key,
            "value": value_key,
            "advantage": advantage_key,
        }

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        keys = self.keys
        require_keys(batch, [keys["observation"], keys["reward"]], "LinearBaselineAdvantage")
        padded = is_padded(batch, keys["mask"])
        episodes = as_episodes(batch, mask_key=keys["mask"], keep_index=not padded)
        value, advantage = self._advantage(episodes)
        if not padded:  # another layout: the values go back to the batch's own steps
            value, advantage = (scatter_back(v, episodes, batch) for v in (value, advantage))
        batch.set(keys["value"], value.unsqueeze(-1))
        batch.set(keys["advantage"], advantage.unsqueeze(-1))
        return batch

    def _advantage(self, episodes: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """``(value, advantage)``, ``[E, T]`` each, of a padded batch."""
        keys = self.keys
        obs = episodes.get(keys["observation"])
        mask = episodes.get(MASK_KEY)
        reward = episodes.get(keys["reward"]).squeeze(-1) * mask.to(obs.dtype)
        if self.baseline is None:
            self.baseline = LinearFeatureBaseline(obs.shape[-1], self.reg_coeff).to(obs.device)
        returns = discounted_reward_to_go(reward, self.gamma)
        self.baseline.fit(obs, mask, returns)
        value = self.baseline(obs, mask)
        advantage = generalized_advantage(reward, value, mask, self.gamma, self.lmbda)
        if self.normalize:
            valid = mask.to(obs.dtype)
            count = valid.sum().clamp(min=1.0)
            mean = (advantage * valid).sum() / count
            std = (((advantage - mean) * valid).pow(2).sum() / count).sqrt()
            advantage = (advantage - mean) / (std + 1e-8) * valid
        return value, advantage

    def register(self, trainer: Trainer, name: str = "linear_baseline_advantage") -> None:
        trainer.register_module(name, self)
        trainer.register_op("batch_process", self)

    def state_dict(self) -> dict[str, Any]:
        # Refitted from scratch on every batch: nothing to carry over.
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None


__all__ = [
    "LinearBaselineAdvantage",
    "LinearFeatureBaseline",
    "baseline_features",
    "generalized_advantage",
]
