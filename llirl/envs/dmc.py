"""dm_control suite bodies with the target-velocity reward of the locomotion tasks, batched.

For users who work in dm_control: the cheetah, hopper and quadruped of the suite, built through
torchrl's ``DMControlEnv``, with the paper's reward form ``alive - c |v_x - v_g|`` (``v_x`` from the
torso's x position over one control step) in place of the suite's own reward, and the suite's
observations flattened in their key order. The suite's tasks never terminate, so episodes end at
the time limit (or on a non-finite state).

The ``m`` rows are ``m`` suite environments; each control step calls their dm_control ``step``
(control, physics sub-steps, observation) directly rather than torchrl's per-environment
``step``, which would build a tensordict per row. Initial states come from the suite's own
initialisation, reseeded from this environment's generator at every reset, so a run's resets
follow from its seed and survive a checkpoint.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from llirl.envs.velocity import VelocityTaskEnv, check_velocity_range

#: The suite task each body is built with (its physics and observations; the reward is ours).
DOMAINS: dict[str, str] = {"cheetah": "run", "hopper": "hop", "quadruped": "run"}


def make_suite_env(domain: str) -> Any:
    """One suite environment through torchrl's ``DMControlEnv`` (its dm_control ``Environment``)."""
    from torchrl.envs.libs.dm_control import DMControlEnv

    return DMControlEnv(domain, DOMAINS[domain])


class DMControlVelocityEnv(VelocityTaskEnv):
    """A dm_control body rewarded for running at a target velocity, ``m`` rows.

    Args:
        domain: ``"cheetah"`` (observation 17, 6 actuators), ``"hopper"`` (15, 4) or
            ``"quadruped"`` (78, 12).
        batch_size: the number of rows. Defaults to ``16``.
        horizon: the time limit in control steps. Defaults to ``100``.
        velocity_range: the target-velocity interval ``[low, high]``. Defaults to ``[0, 2]``.
        alive_bonus: the constant reward per step. Defaults to ``0``.
        velocity_coef: ``c`` in ``alive - c |v_x - v_g|``. Defaults to ``1``.

    Keyword Args:
        device: where the returned tensors live (the physics runs on the CPU).
    """

    def __init__(
        self,
        domain: str = "cheetah",
        batch_size: int = 16,
        horizon: int = 100,
        velocity_range: tuple[float, float] | list[float] = (0.0, 2.0),
        alive_bonus: float = 0.0,
        velocity_coef: float = 1.0,
        *,
        device: str | torch.device = "cpu",
    ) -> None:
        if domain not in DOMAINS:
            raise ValueError(f"unknown dm_control domain {domain!r}; valid: {sorted(DOMAINS)}")
        check_velocity_range(velocity_range)  # before building m suite environments
        self.domain = domain
        m = int(batch_size)
        rows = [make_suite_env(domain) for _ in range(max(m, 1))]
        first = rows[0]
        self._obs_keys = list(first.observation_spec.keys())
        self.obs_dim = int(sum(first.observation_spec[k].shape.numel() for k in self._obs_keys))
        self.act_dim = int(first.action_spec.shape[-1])
        super().__init__(m, horizon, velocity_range, alive_bonus, velocity_coef, device=device)
        #: The torchrl environments, one per row, and their dm_control environments.
        self.rows = rows
        self._suite = [row._env for row in rows]
        limit = getattr(self._suite[0], "_step_limit", math.inf)
        if self.horizon > limit:
            raise ValueError(f"horizon {self.horizon} exceeds the suite's time limit of {limit}")
        physics = self._suite[0].physics
        self.dt = float(self._suite[0].control_timestep())
        self._torso = physics.model.name2id("torso", "body")
        self._obs = np.zeros((m, self.obs_dim))
        self._x = np.zeros(m)

    def _store(self, i: int, observation: dict[str, np.ndarray]) -> None:
        flat = [np.asarray(observation[k], dtype=np.float64).ravel() for k in self._obs_keys]
        self._obs[i] = np.concatenate(flat)
        self._x[i] = self._suite[i].physics.data.xpos[self._torso, 0]

    def _reset_state(self, rows: torch.Tensor) -> None:
        index = torch.as_tensor(rows, device="cpu").nonzero().flatten().tolist()
        seeds = torch.randint(0, 2**31 - 1, (len(index),), generator=self.generator).tolist()
        for i, seed in zip(index, seeds, strict=True):
            env = self._suite[i]
            env.task.random.seed(int(seed))
            self._store(i, env.reset().observation)
        self.start_rows(index)

    def _observe(self) -> torch.Tensor:
        return torch.from_numpy(self._obs.astype(np.float32)).to(self.device)

    def _transition(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        ctrl = action.detach().to("cpu", torch.float64).clamp(-1.0, 1.0).numpy()
        x_before = self._x.copy()
        for i in self.running_rows():
            self._store(i, self._suite[i].step(ctrl[i]).observation)
        velocity = (self._x - x_before) / self.dt
        return self.finish_step(velocity, np.isfinite(self._obs).all(1))


__all__ = ["DOMAINS", "DMControlVelocityEnv", "make_suite_env"]
