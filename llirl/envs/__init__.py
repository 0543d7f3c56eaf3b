"""Batched torchrl environments: navigation (pure torch), MuJoCo locomotion, task distributions."""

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
