"""What an environment says of its tasks, so that a method can choose how to model them.

An environment describes facts about itself; it holds no method's settings. LLIRL reads three:
what its tasks change (:class:`TaskTraits`), what its reward is computed from (an env that
publishes ``("next", "reward_input")`` has ``reward_input_dim > 0``) and whether it has an
explorer of its own (``exploration_policy(generator)``). LLIRL's choices from them are in one
place, :func:`llirl.methods.env_fit.fit_to_env`.
"""

from __future__ import annotations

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
