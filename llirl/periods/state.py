"""The state of a lifelong run that lives between periods."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class LifelongState:
    """Progress and results of a run, advanced by :class:`~llirl.periods.hooks.PeriodClock`.

    Attributes:
        num_periods: ``T``.
        iterations: policy iterations per period.
        period: the current period, 0-based.
        iteration: the current iteration within the period, 0-based.
        periods_done: how many periods are finished.
        env_steps: environment steps taken so far (policy iterations and exploration).
        returns: ``[T, iterations]`` mean episode return per iteration, NaN where not yet run.
    """

    num_periods: int
    iterations: int
    period: int = 0
    iteration: int = 0
    periods_done: int = 0
    env_steps: int = 0
    returns: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.returns = np.full((self.num_periods, self.iterations), np.nan)

    @property
    def complete(self) -> bool:
        return self.periods_done >= self.num_periods
