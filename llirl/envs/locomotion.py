"""MuJoCo locomotion with a changing target velocity: Hopper, HalfCheetah and Ant, batched.

The tasks of the paper's locomotion experiments: the robot should run forward at the target velocity
``v_g`` (the task vector ``[v_g]``), rewarded by ``alive - c |v_x - v_g|`` with ``v_x`` the change
of the root's x position over one control step divided by the control step's duration. Actions are
clipped to ``[-1, 1]``; observations, termination rules and initial-state noise are those of the
environments the paper's numbers come from, on the ``hopper.xml``, ``half_cheetah.xml`` and
``ant.xml`` models that gymnasium ships (loaded with the ``mujoco`` bindings; gymnasium itself is
not used).

One :class:`LocomotionEnv` holds ``m`` ``MjData`` of one ``MjModel``: a control step sets every
row's control and advances its physics by ``frame_skip`` MuJoCo steps in one ``mj_step`` call, then
the positions and velocities are copied into preallocated arrays from which observation, reward
and termination are computed for all rows at once. Rows that have finished are not stepped again
until they are reset (their physics would only waste time, and a fallen hopper may diverge).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from llirl.envs.velocity import VelocityTaskEnv

Robot = Literal["hopper", "halfcheetah", "ant"]


@dataclass(frozen=True)
class RobotSpec:
    """What differs between the three tasks.

    Attributes:
        model_file: the gymnasium model file.
        frame_skip: MuJoCo steps per control step.
        velocity_range: the target-velocity interval of the task distribution.
        alive_bonus: the constant reward per step.
        velocity_coef: ``c`` in ``alive - c |v_x - v_g|``.
        x_from_body: read x from the ``torso`` body's position (Ant) instead of ``qpos[0]``.
        qpos_start: observed ``qpos`` entries start here (the root's x, and for Ant y, are not
            observed).
        qvel_clip: clip of the observed velocities (Hopper), ``None`` for none.
        torso_com: append the torso's position (HalfCheetah).
        contact_forces: append the clipped external contact forces of every body (Ant).
        qpos_noise: half-width of the uniform noise added to the initial ``qpos``.
        qvel_noise: scale of the initial ``qvel`` noise; ``qvel_gaussian`` says whether it is
            Gaussian (std) or uniform (half-width).
    """

    model_file: str
    frame_skip: int
    velocity_range: tuple[float, float]
    alive_bonus: float
    velocity_coef: float
    x_from_body: bool
    qpos_start: int
    qvel_clip: float | None
    torso_com: bool
    contact_forces: bool
    qpos_noise: float
    qvel_noise: float
    qvel_gaussian: bool


ROBOTS: dict[str, RobotSpec] = {
    "hopper": RobotSpec(
        model_file="hopper.xml",
        frame_skip=4,
        velocity_range=(0.0, 1.0),
        alive_bonus=1.0,
        velocity_coef=4.0,
        x_from_body=False,
        qpos_start=1,
        qvel_clip=10.0,
        torso_com=False,
        contact_forces=False,
        qpos_noise=0.005,
        qvel_noise=0.005,
        qvel_gaussian=False,
    ),
    "halfcheetah": RobotSpec(
        model_file="half_cheetah.xml",
        frame_skip=5,
        velocity_range=(0.0, 2.0),
        alive_bonus=0.0,
        velocity_coef=1.0,
        x_from_body=False,
        qpos_start=1,
        qvel_clip=None,
        torso_com=True,
        contact_forces=False,
        qpos_noise=0.1,
        qvel_noise=0.1,
        qvel_gaussian=True,
    ),
    "ant": RobotSpec(
        model_file="ant.xml",
        frame_skip=5,
        velocity_range=(0.0, 0.5),
        alive_bonus=1.0,
        velocity_coef=3.0,
        x_from_body=True,
        qpos_start=2,
        qvel_clip=None,
        torso_com=False,
        contact_forces=True,
        qpos_noise=0.1,
        qvel_noise=0.1,
        qvel_gaussian=True,
    ),
}

#: Hopper: healthy while the torso is above this height ...
HOPPER_MIN_HEIGHT = 0.7
#: ... its angle below this in absolute value ...
HOPPER_MAX_ANGLE = 0.2
#: ... and every state entry after the first two below this in absolute value.
HOPPER_MAX_STATE = 100.0
#: Ant: healthy while the torso's height lies in this interval.
ANT_HEIGHT_RANGE = (0.2, 1.0)


def gymnasium_model_path(file_name: str) -> Path:
    """The path of one of the MuJoCo models shipped with gymnasium."""
    try:
        import gymnasium
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError(
            "the locomotion tasks use the MuJoCo models shipped with gymnasium: "
            'pip install "llirl[mujoco]"'
        ) from exc
    path = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / file_name
    if not path.is_file():
        raise FileNotFoundError(f"MuJoCo model {file_name} not found at {path}")
    return path


def load_model(file_name: str) -> Any:
    """Compiles one of gymnasium's models into an ``MjModel``.

    ``half_cheetah.xml`` scales its masses with the compiler attribute ``settotalmass``, which
    MuJoCo deprecates with a warning on every load; the attribute is taken out and applied to the
    compiled model instead, as MuJoCo advises (``mj_setTotalmass`` then ``mj_setConst``), which
    gives the same masses and inertias.
    """
    import mujoco

    xml = gymnasium_model_path(file_name).read_text()
    total = re.search(r'\ssettotalmass="([^"]+)"', xml)
    model = mujoco.MjModel.from_xml_string(re.sub(r'\ssettotalmass="[^"]+"', "", xml))
    if total is not None:
        mujoco.mj_setTotalmass(model, float(total.group(1)))
        mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


class LocomotionEnv(VelocityTaskEnv):
    """Hopper, HalfCheetah or Ant rewarded for running at a target velocity, ``m`` rows.

    Args:
        robot: ``"hopper"`` (observation 11, 3 actuators), ``"halfcheetah"`` (20, 6) or
            ``"ant"`` (111, 8).
        batch_size: the number of rows. Defaults to ``16``.
        horizon: the time limit. Defaults to ``100``.
        velocity_range: overrides the robot's target-velocity interval ``[low, high]``.

    Keyword Args:
        device: where the returned tensors live (the physics runs on the CPU).
        generator: the generator of the initial-state noise; set it with
            :meth:`set_generator` or :meth:`set_seed` otherwise.

    Examples:
        >>> env = LocomotionEnv("halfcheetah", batch_size=4)
        >>> env.set_task(torch.tensor([1.5]))
        >>> env.rollout(10).shape
        torch.Size([4, 10])
    """

    def __init__(
        self,
        robot: Robot = "hopper",
        batch_size: int = 16,
        horizon: int = 100,
        velocity_range: tuple[float, float] | list[float] | None = None,
        *,
        device: str | torch.device = "cpu",
        generator: torch.Generator | None = None,
    ) -> None:
        import mujoco

        if robot not in ROBOTS:
            raise ValueError(f"unknown robot {robot!r}; valid: {sorted(ROBOTS)}")
        self.robot = robot
        self.spec = spec = ROBOTS[robot]
        self.model = load_model(spec.model_file)
        model = self.model
        self.dt = float(model.opt.timestep) * spec.frame_skip
        self._torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self.obs_dim = (
            model.nq
            - spec.qpos_start
            + model.nv
            + (3 if spec.torso_com else 0)
            + (6 * model.nbody if spec.contact_forces else 0)
        )
        self.act_dim = int(model.nu)
        super().__init__(
            batch_size,
            horizon,
            spec.velocity_range if velocity_range is None else velocity_range,
            spec.alive_bonus,
            spec.velocity_coef,
            device=device,
        )
        m = self.num_rows
        self.datas = [mujoco.MjData(model) for _ in range(m)]
        self._init_qpos = self.datas[0].qpos.copy()
        self._init_qvel = self.datas[0].qvel.copy()
        self._qpos = np.zeros((m, model.nq))
        self._qvel = np.zeros((m, model.nv))
        self._xpos = np.zeros((m, 3))
        self._cfrc = np.zeros((m, model.nbody, 6)) if spec.contact_forces else None
        # Views of each row's MjData buffers, taken once: attribute access on MjData builds a new
        # array wrapper every time, which costs as much as the copy itself at these sizes.
        self._views = [
            (d, d.ctrl, d.qpos, d.qvel, d.xpos[self._torso], d.cfrc_ext) for d in self.datas
        ]
        self.generator = generator
        self._mj_step = mujoco.mj_step
        self._mj_forward = mujoco.mj_forward
        self._mj_post = mujoco.mj_rnePostConstraint

    # ----------------------------------------------------------------------------- physics
    def _read(self, i: int) -> None:
        """Copies row ``i``'s state into the batch arrays."""
        _, _, qpos, qvel, xpos, cfrc = self._views[i]
        self._qpos[i] = qpos
        self._qvel[i] = qvel
        self._xpos[i] = xpos
        if self._cfrc is not None:
            self._cfrc[i] = cfrc

    def _reset_state(self, rows: torch.Tensor) -> None:
        spec, model = self.spec, self.model
        index = torch.as_tensor(rows, device="cpu").nonzero().flatten().tolist()
        if not index:
            return
        k = len(index)
        qpos_noise = (2 * torch.rand(k, model.nq, generator=self.generator) - 1) * spec.qpos_noise
        if spec.qvel_gaussian:
            qvel_noise = torch.randn(k, model.nv, generator=self.generator) * spec.qvel_noise
        else:
            qvel_noise = (2 * torch.rand(k, model.nv, generator=self.generator) - 1) * (
                spec.qvel_noise
            )
        qpos = self._init_qpos + qpos_noise.double().numpy()
        qvel = self._init_qvel + qvel_noise.double().numpy()
        for j, i in enumerate(index):
            data = self.datas[i]
            data.time = 0.0
            data.qpos[:] = qpos[j]
            data.qvel[:] = qvel[j]
            data.act[:] = 0.0
            data.ctrl[:] = 0.0
            data.qacc_warmstart[:] = 0.0
            self._mj_forward(model, data)
            if self._cfrc is not None:
                self._mj_post(model, data)
            self._read(i)
        self.start_rows(index)

    def _observe(self) -> torch.Tensor:
        spec = self.spec
        clip = spec.qvel_clip
        qvel = self._qvel if clip is None else np.clip(self._qvel, -clip, clip)
        parts = [self._qpos[:, spec.qpos_start :], qvel]
        if spec.torso_com:
            parts.append(self._xpos)
        if self._cfrc is not None:
            parts.append(np.clip(self._cfrc, -1.0, 1.0).reshape(self.num_rows, -1))
        obs = torch.from_numpy(np.concatenate(parts, axis=1).astype(np.float32))
        return obs.to(self.device)

    def _x(self) -> np.ndarray:
        return (self._xpos[:, 0] if self.spec.x_from_body else self._qpos[:, 0]).copy()

    def _healthy(self) -> Any:
        qpos, qvel = self._qpos, self._qvel
        finite = np.isfinite(qpos).all(1) & np.isfinite(qvel).all(1)
        if self.robot == "hopper":
            state = np.concatenate([qpos, qvel], axis=1)[:, 2:]
            return (
                finite
                & (np.abs(state) < HOPPER_MAX_STATE).all(1)
                & (qpos[:, 1] > HOPPER_MIN_HEIGHT)
                & (np.abs(qpos[:, 2]) < HOPPER_MAX_ANGLE)
            )
        if self.robot == "ant":
            low, high = ANT_HEIGHT_RANGE
            return finite & (qpos[:, 2] >= low) & (qpos[:, 2] <= high)
        return finite

    def _transition(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        spec, model = self.spec, self.model
        ctrl = action.detach().to("cpu", torch.float64).clamp(-1.0, 1.0).numpy()
        x_before = self._x()
        step, post, frame_skip = self._mj_step, self._mj_post, spec.frame_skip
        qpos_all, qvel_all, xpos_all, cfrc_all = self._qpos, self._qvel, self._xpos, self._cfrc
        for i in self.running_rows():
            data, ctrl_view, qpos, qvel, xpos, cfrc = self._views[i]
            ctrl_view[:] = ctrl[i]
            step(model, data, frame_skip)
            qpos_all[i] = qpos
            qvel_all[i] = qvel
            xpos_all[i] = xpos
            if cfrc_all is not None:
                post(model, data)
                cfrc_all[i] = cfrc
        return self.finish_step((self._x() - x_before) / self.dt, self._healthy())


__all__ = ["ROBOTS", "LocomotionEnv", "RobotSpec", "gymnasium_model_path", "load_model"]
