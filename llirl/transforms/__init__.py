"""torchrl transforms of the project."""

from llirl.transforms.task_schedule import TaskFromReset, TaskSchedule, TaskSetter

__all__ = ["TaskFromReset", "TaskSchedule", "TaskSetter"]
