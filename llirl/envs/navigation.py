"""The 2-D point navigation problems of the paper (Types I, II and III), batched in pure torch.

The dynamics follow the authors' environments: the action (a velocity) is clipped to
``[-0.1, 0.1]`` per coordinate, the point moves by it unless the new position lies inside a
puddle (distance to a centre <= its radius), in which case it stays where it was; the reward is
``-||p - goal|| - 0.01 ||a||^2`` on the position after the step and the clipped action, with an
extra ``-0.1`` for a blocked step in Type III; an episode terminates when both coordinates are
within 0.01 of the goal.
"""

from __future__ import annotations

from typing import Literal

import torch

from llirl.envs.batched import BatchedTaskEnv
from llirl.envs.tasks import (
    PUDDLE_RADII,
    TASK_HIGH,
    TASK_LOW,
    BothTaskSampler,
    GoalTaskSampler,
    PuddleTaskSampler,
    TaskSampler,
)
from llirl.envs.traits import TaskTraits
from llirl.policies.waypoints import WaypointExplorer

Variant = Literal["goal", "puddle", "both"]

GOAL_TOLERANCE = 0.01
CONTROL_COST = 0.01
BLOCK_PENALTY = 0.1
MAX_SPEED = 0.1

#: Per variant: start position, task width, fixed goal (or None when the task holds it),
#: whether the task holds puddles, and the penalty of a blocked step.
#: What each variant's tasks change (see :class:`~llirl.envs.traits.TaskTraits`).
_TRAITS: dict[str, TaskTraits] = {
    "goal": TaskTraits("reward"),
    "puddle": TaskTraits("dynamics", local=True),
    "both": TaskTraits("both", local=True),
}
_VARIANTS: dict[str, dict] = {
    "goal": {"start": (0.0, 0.0), "task_dim": 2, "goal": None, "puddles": False, "penalty": 0.0},
    "puddle": {
        "start": (-0.5, -0.5),
        "task_dim": 6,
        "goal": (0.5, 0.5),
        "puddles": True,
        "penalty": 0.0,
    },
    "both": {
        "start": (0.0, 0.0),
        "task_dim": 8,
        "goal": None,
        "puddles": True,
        "penalty": BLOCK_PENALTY,
    },
}


def split_task(task: torch.Tensor, variant: Variant) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Splits tasks ``[..., task_dim]`` into goals ``[..., 2]`` and centres ``[..., 3, 2]``."""
    spec = _VARIANTS[variant]
    if variant == "goal":
        return task, None
    centres = task[..., :6].unflatten(-1, (3, 2))
    if spec["goal"] is not None:
        goal = torch.tensor(spec["goal"], dtype=task.dtype, device=task.device).expand(
            *task.shape[:-1], 2
        )
    else:
        goal = task[..., 6:8]
    return goal, centres


def navigation_step(
    position: torch.Tensor,
    action: torch.Tensor,
    goal: torch.Tensor,
    centres: torch.Tensor | None,
    block_penalty: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The navigation dynamics on tensors of any leading shape.

    Args:
        position: ``[..., 2]`` positions before the step.
        action: ``[..., 2]`` raw actions (clipped here).
        goal: ``[..., 2]`` goals.
        centres: ``[..., 3, 2]`` puddle centres, or ``None`` for no puddles.
        block_penalty: reward added (negated) for a step that a puddle blocks.

    Returns:
        ``(new_position, reward, terminated, blocked)``.
    """
    action = action.clamp(-MAX_SPEED, MAX_SPEED)
    proposal = position + action
    if centres is not None:
        radii = torch.tensor(PUDDLE_RADII, dtype=position.dtype, device=position.device)
        inside = ((proposal.unsqueeze(-2) - centres).norm(dim=-1) <= radii).any(dim=-1)
        new_position = torch.where(inside.unsqueeze(-1), position, proposal)
    else:
        inside = torch.zeros(position.shape[:-1], dtype=torch.bool, device=position.device)
        new_position = proposal
    delta = new_position - goal
    reward = -delta.norm(dim=-1) - CONTROL_COST * action.pow(2).sum(-1)
    if block_penalty:
        reward = reward - block_penalty * inside.to(reward.dtype)
    terminated = (delta.abs() < GOAL_TOLERANCE).all(dim=-1)
    return new_position, reward, terminated, inside


class NavigationEnv(BatchedTaskEnv):
    """Point navigation in the unit square, one episode per row, each row with its own task.

    Args:
        variant: ``"goal"`` (Type I), ``"puddle"`` (Type II) or ``"both"`` (Type III).
        batch_size: the number of rows. Defaults to ``16``.
        horizon: the time limit. Defaults to ``100``.
        device: where the state lives. Defaults to ``"cpu"``.

    Examples:
        >>> env = NavigationEnv("goal", batch_size=4)
        >>> env.set_task(torch.tensor([0.3, -0.2]))
        >>> td = env.rollout(5)
        >>> td.shape
        torch.Size([4, 5])
    """

    obs_dim = 2
    act_dim = 2

    @property
    def task_traits(self) -> TaskTraits:
        """Type I's goals change the reward everywhere; Type II's puddles change the motion
        where they lie, which uniform actions from the start reach on 0.1-2% of their steps;
        Type III changes both."""
        return _TRAITS[self.variant]

    def __init__(
        self,
        variant: Variant = "goal",
        batch_size: int = 16,
        horizon: int = 100,
        *,
        device: str | torch.device = "cpu",
    ) -> None:
        if variant not in _VARIANTS:
            raise ValueError(f"unknown navigation variant {variant!r}; valid: {sorted(_VARIANTS)}")
        self.variant: Variant = variant
        spec = _VARIANTS[variant]
        self.task_dim = spec["task_dim"]
        self._block_penalty = float(spec["penalty"])
        self._start = torch.tensor(spec["start"], dtype=torch.float32)
        super().__init__(
            batch_size, horizon, action_low=-MAX_SPEED, action_high=MAX_SPEED, device=device
        )
        self._start = self._start.to(self.device)
        self._position = self._start.expand(self.num_rows, 2).clone()

    def default_task(self) -> torch.Tensor:
        if self.variant == "goal":
            return torch.tensor([0.25, 0.25])
        # Puddles far outside the square until a task is set: no blocking.
        parked = torch.full((6,), 10.0)
        return parked if self.variant == "puddle" else torch.cat([parked, torch.tensor([0.5, 0.5])])

    def exploration_policy(self, generator: torch.Generator | None = None) -> WaypointExplorer:
        """LLIRL's explorer when ``explore: env``: waypoints uniform in the square the goals and
        puddle centres are drawn from, approached at full speed with uniform noise, so that the
        exploration sees the whole region where the tasks can differ, the same way each period
        (see :mod:`llirl.policies.waypoints`)."""
        return WaypointExplorer(
            -MAX_SPEED, MAX_SPEED, (TASK_LOW, TASK_LOW), (TASK_HIGH, TASK_HIGH), generator=generator
        )

    def task_sampler(self) -> TaskSampler:
        """The paper's task distribution for this variant."""
        if self.variant == "goal":
            return GoalTaskSampler()
        if self.variant == "puddle":
            return PuddleTaskSampler(start=tuple(self._start.tolist()))
        return BothTaskSampler(start=tuple(self._start.tolist()))

    @property
    def position(self) -> torch.Tensor:
        """The current positions ``[m, 2]`` (a copy)."""
        return self._position.clone()

    def _reset_state(self, rows: torch.Tensor) -> None:
        self._position[rows] = self._start

    def _observe(self) -> torch.Tensor:
        return self._position.clone()

    def _transition(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        goal, centres = split_task(self.task, self.variant)
        position, reward, terminated, _ = navigation_step(
            self._position, action, goal, centres, self._block_penalty
        )
        # in place: assigning an attribute of an EnvBase goes through its __setattr__ (several
        # microseconds, a few percent of a step)
        self._position.copy_(position)
        return reward, terminated
