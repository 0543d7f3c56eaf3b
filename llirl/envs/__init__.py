"""Batched torchrl environments: navigation (pure torch), MuJoCo locomotion, task distributions."""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.envs.batched import BatchedTaskEnv
    from llirl.envs.dmc import DMControlVelocityEnv
    from llirl.envs.locomotion import LocomotionEnv
    from llirl.envs.navigation import NavigationEnv, navigation_step, split_task
    from llirl.envs.tasks import (
        BothTaskSampler,
        GoalTaskSampler,
        PuddleTaskSampler,
        TaskSampler,
        UniformTaskSampler,
        load_tasks_file,
    )

_EXPORTS = {
    "BatchedTaskEnv": "llirl.envs.batched",
    "BothTaskSampler": "llirl.envs.tasks",
    "DMControlVelocityEnv": "llirl.envs.dmc",
    "GoalTaskSampler": "llirl.envs.tasks",
    "LocomotionEnv": "llirl.envs.locomotion",
    "NavigationEnv": "llirl.envs.navigation",
    "PuddleTaskSampler": "llirl.envs.tasks",
    "TaskSampler": "llirl.envs.tasks",
    "UniformTaskSampler": "llirl.envs.tasks",
    "load_tasks_file": "llirl.envs.tasks",
    "navigation_step": "llirl.envs.navigation",
    "split_task": "llirl.envs.navigation",
}
__all__ = [
    "BatchedTaskEnv",
    "BothTaskSampler",
    "DMControlVelocityEnv",
    "GoalTaskSampler",
    "LocomotionEnv",
    "NavigationEnv",
    "PuddleTaskSampler",
    "TaskSampler",
    "UniformTaskSampler",
    "load_tasks_file",
    "navigation_step",
    "split_task",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
