"""The target-velocity task shared by the MuJoCo and dm_control locomotion environments.

A row's task is ``[v_goal]``; its reward is ``alive_bonus - velocity_coef |v_x - v_goal|``. Rows
that have finished (terminated or at the time limit) are frozen until their reset, so the
physics of a row is never stepped past its episode's end.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from llirl.envs.batched import BatchedTaskEnv
from llirl.envs.tasks import TaskSampler, UniformTaskSampler
from llirl.envs.traits import TaskTraits


def check_velocity_range(velocity_range: tuple[float, float] | list[float]) -> tuple[float, float]:
    """``(low, high)`` as floats; raises unless both are finite and ``high > low``."""
    low, high = velocity_range
    if not (math.isfinite(low) and math.isfinite(high) and high > low):
        raise ValueError(f"velocity_range must be finite with high > low, got {[low, high]}")
    return float(low), float(high)


class VelocityTaskEnv(BatchedTaskEnv):
    """Base of the batched locomotion environments: target-velocity task, reward, frozen rows.

    Subclasses step their physics for :meth:`running_rows` and finish a control step with
    :meth:`finish_step`; their ``_reset_state`` calls :meth:`start_rows`.

    Args:
        batch_size: the number of rows ``m``.
        horizon: the time limit in control steps.
        velocity_range: the target-velocity interval ``[low, high]`` of the task distribution.
        alive_bonus: the constant reward per step.
        velocity_coef: ``c`` in ``alive - c |v_x - v_goal|``.

    Keyword Args:
        device: where the returned tensors live (the physics runs on the CPU).
    """

    task_dim = 1
    #: The reward is ``alive - c |v_x - v_goal|``: ``v_x`` is what it depends on.
    reward_input_dim = 1
    #: A target velocity changes the reward, for every state.
    task_traits = TaskTraits("reward")

    def __init__(
        self,
        batch_size: int,
        horizon: int,
        velocity_range: tuple[float, float] | list[float],
        alive_bonus: float,
        velocity_coef: float,
        *,
        device: str | torch.device = "cpu",
    ) -> None:
        self.velocity_range = check_velocity_range(velocity_range)
        self.alive_bonus, self.velocity_coef = float(alive_bonus), float(velocity_coef)
        super().__init__(batch_size, horizon, action_low=-1.0, action_high=1.0, device=device)
        m = self.num_rows
        self._finished = np.zeros(m, dtype=bool)
        self._elapsed = np.zeros(m, dtype=np.int64)
        self._velocity = np.zeros(m, dtype=np.float32)

    @property
    def task_reward_spread(self) -> float:
        """How far apart two tasks' rewards lie at one step, on average: ``c E|v_goal -
        v_goal'|`` for two targets uniform in :attr:`velocity_range`, ``c (high - low) / 3``
        (exact at a velocity outside both targets, an upper bound between them)."""
        low, high = self.velocity_range
        return self.velocity_coef * (high - low) / 3.0

    def reward_input(self) -> torch.Tensor:
        """Every row's ``v_x`` of the last control step, ``[m, 1]`` (0 for a finished row)."""
        return torch.from_numpy(self._velocity.copy()).unsqueeze(-1).to(self.device)

    def default_task(self) -> torch.Tensor:
        low, high = self.velocity_range
        return torch.tensor([0.5 * (low + high)])

    def task_sampler(self) -> TaskSampler:
        """Target velocities uniform in :attr:`velocity_range`."""
        low, high = self.velocity_range
        return UniformTaskSampler([low], [high])

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.generator = torch.Generator().manual_seed(int(seed))

    def start_rows(self, index: list[int]) -> None:
        """Marks the rows ``index`` as running again (called by ``_reset_state``)."""
        self._finished[index] = False
        self._elapsed[index] = 0
        self._velocity[index] = 0.0

    def running_rows(self) -> list[int]:
        """The rows whose episode has not finished."""
        return np.flatnonzero(~self._finished).tolist()

    def finish_step(self, velocity: np.ndarray, healthy: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """Reward and termination of a control step from every row's ``v_x`` and health.

        Rows that had finished before the step get reward 0 and do not terminate again (the
        collector masks them); rows that terminate or reach the time limit are frozen.
        """
        goal = self.task[:, 0].detach().to("cpu", torch.float64).numpy()
        reward = self.alive_bonus - self.velocity_coef * np.abs(velocity - goal)
        finished, elapsed = self._finished, self._elapsed  # in place: no module __setattr__
        terminated = ~(healthy | finished)
        reward[finished] = 0.0
        self._velocity[:] = np.where(finished, 0.0, velocity)
        elapsed += 1
        finished |= terminated | (elapsed >= self.horizon)
        return (
            torch.from_numpy(reward.astype(np.float32)).to(self.device),
            torch.from_numpy(terminated).to(self.device),
        )


__all__ = ["VelocityTaskEnv", "check_velocity_range"]
