"""The lifelong loop and the torchrl ``Trainer`` hooks it is made of."""

from llirl.trainer.hooks import IterationRecorder, PeriodClock, PeriodListener
from llirl.trainer.lifelong import LifelongRun, build_run
from llirl.trainer.state import LifelongState

__all__ = [
    "IterationRecorder",
    "LifelongRun",
    "LifelongState",
    "PeriodClock",
    "PeriodListener",
    "build_run",
]
