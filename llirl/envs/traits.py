"""What an environment says of its tasks, so that a method can choose how to model them.

An environment describes facts about itself; it holds no method's settings. LLIRL reads four:
what its tasks change (:class:`TaskTraits`), what its reward is computed from (an env that
publishes ``("next", "reward_input")`` has ``reward_input_dim > 0``), how far apart its tasks'
rewards lie (``task_reward_spread``, :func:`task_reward_spread`) and whether it has an explorer
of its own (``exploration_policy(generator)``). LLIRL's choices from them are in one place,
:func:`llirl.methods.env_fit.fit_to_env`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

#: What a task sets: the reward function, the dynamics, or both.
TaskChange = Literal["reward", "dynamics", "both"]
TASK_CHANGES: tuple[str, ...] = ("reward", "dynamics", "both")


@dataclass(frozen=True)
class TaskTraits:
    """What an environment's tasks change.

    Attributes:
        changes: ``"reward"`` (a goal, a target velocity), ``"dynamics"`` (obstacles, masses,
            gravity) or ``"both"``.
        local: the tasks' differences lie in a few places of the state space (navigation's
            puddles), met by few of a period's steps: those steps are the evidence, not
            outliers, and a behaviour policy that never goes there cannot tell the tasks apart.
    """

    changes: TaskChange = "reward"
    local: bool = False

    def __post_init__(self) -> None:
        if self.changes not in TASK_CHANGES:
            raise ValueError(f"changes must be one of {TASK_CHANGES}, got {self.changes!r}")


def task_traits(env: Any) -> TaskTraits:
    """``env.task_traits`` (the unwrapped env's, through torchrl transforms); an env that says
    nothing is taken to change the reward everywhere, as a goal does."""
    base = getattr(env, "base_env", env)
    traits = getattr(base, "task_traits", None)
    if traits is None:
        return TaskTraits()
    if not isinstance(traits, TaskTraits):
        raise TypeError(
            f"{type(base).__name__}.task_traits must be a TaskTraits, got {type(traits).__name__}"
        )
    return traits


def task_reward_spread(env: Any) -> float | None:
    """``env.task_reward_spread`` (the unwrapped env's): how much two of its tasks drawn by its
    sampler differ in reward at one step, on average, in reward units (a velocity env's
    ``c |v_goal - v_goal'|``: ``c (high - low) / 3`` for targets uniform in ``[low, high]``).
    ``None`` where the env says nothing of it.

    Raises:
        ValueError: the env gives something that is not a finite number above 0.
    """
    base = getattr(env, "base_env", env)
    spread = getattr(base, "task_reward_spread", None)
    if spread is None or isinstance(spread, property):  # a class, not an env: it says nothing
        return None
    value = float(spread)
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(
            f"{type(base).__name__}.task_reward_spread must be finite and > 0 (or None), "
            f"got {spread!r}"
        )
    return value
