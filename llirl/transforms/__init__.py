"""torchrl transforms of the project."""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.transforms.task_schedule import TaskFromReset, TaskSchedule, TaskSetter

_EXPORTS = {
    "TaskFromReset": "llirl.transforms.task_schedule",
    "TaskSchedule": "llirl.transforms.task_schedule",
    "TaskSetter": "llirl.transforms.task_schedule",
}
__all__ = [
    "TaskFromReset",
    "TaskSchedule",
    "TaskSetter",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
