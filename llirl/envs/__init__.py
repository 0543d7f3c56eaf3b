"""Batched torchrl environments: navigation (pure torch) and the task distributions."""

from llirl.envs.batched import BatchedTaskEnv
from llirl.envs.navigation import NavigationEnv, navigation_step, split_task
from llirl.envs.tasks import (
    BothTaskSampler,
    GoalTaskSampler,
    PuddleTaskSampler,
    TaskSampler,
    load_tasks_file,
)

__all__ = [
    "BatchedTaskEnv",
    "BothTaskSampler",
    "GoalTaskSampler",
    "NavigationEnv",
    "PuddleTaskSampler",
    "TaskSampler",
    "load_tasks_file",
    "navigation_step",
    "split_task",
]
