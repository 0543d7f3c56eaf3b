"""torchrl transforms of the project."""

from llirl.transforms.task_schedule import TaskSchedule

__all__ = ["TaskSchedule"]
