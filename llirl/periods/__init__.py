"""Periods on top of torchrl's ``Trainer``: the clock, the per-iteration recorder, the run's state.

torchrl's ``Trainer`` knows batches and optimisation steps; this package adds the lifelong
protocol's periods as ``TrainerHookBase`` hooks that register on any torchrl ``Trainer``, and the
metric names every logger receives. It depends on the environment-side packages only (never on
``llirl.methods`` or ``llirl.trainer``), so that methods and users' scripts can build on it.
"""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.periods.hooks import IterationRecorder, PeriodClock, PeriodListener
    from llirl.periods.state import LifelongState

_EXPORTS = {
    "IterationRecorder": "llirl.periods.hooks",
    "LifelongState": "llirl.periods.state",
    "PeriodClock": "llirl.periods.hooks",
    "PeriodListener": "llirl.periods.hooks",
}
__all__ = [
    "IterationRecorder",
    "LifelongState",
    "PeriodClock",
    "PeriodListener",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
