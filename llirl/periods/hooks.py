"""torchrl ``Trainer`` hooks that turn a stream of batches into a lifelong run.

torchrl's :class:`~torchrl.trainers.Trainer` knows batches and optimisation steps, not periods.
:class:`PeriodClock` adds the periods: it counts iterations, moves the :class:`TaskSchedule` to the
next task when a period is over, and tells its listeners when a period starts and ends. Methods
plug in as listeners (``on_period_start`` chooses the starting policy, ``on_period_end`` writes
back), so the loop itself is the same for every method. :class:`IterationRecorder` turns each
batch into the per-iteration return, loss and timings, and writes them to a torchrl logger under
the names of :mod:`llirl.periods.metrics`.

All hooks here are :class:`~torchrl.trainers.TrainerHookBase` subclasses and register on any
torchrl ``Trainer``, ours or one built by hand.
"""

from __future__ import annotations

import contextlib
import math
import time
import weakref
from typing import Any, Literal, Protocol, runtime_checkable

import torch
from tensordict import TensorDictBase
from torchrl.record.loggers import Logger
from torchrl.trainers import Trainer, TrainerHookBase

from llirl.collectors.episodes import episode_returns
from llirl.collectors.layout import MASK_KEY, TRAJ_KEY, as_episodes, complete_episodes
from llirl.errors import NumericalError
from llirl.periods import metrics as names
from llirl.periods.state import LifelongState
from llirl.transforms.task_schedule import TaskSchedule


@runtime_checkable
class PeriodListener(Protocol):
    """Something that acts at period boundaries (a method, a results writer)."""

    def on_period_start(self, period: int) -> None: ...

    def on_period_end(self, period: int) -> None: ...


#: The phases of a period boundary, in the order their listeners are called. ``record``: the
#: iteration recorder (a period's last row is written before anything else happens); ``method``:
#: the method and its hooks (LLIRL's inference, its write-back; users' listeners by default);
#: ``persist``: what saves the run (its checkpoint must see the method's write-back).
PHASES: tuple[str, ...] = ("record", "method", "persist")
Phase = Literal["record", "method", "persist"]

#: The clock registered on each trainer (weakly: a trainer's clock goes with it).
_CLOCKS: weakref.WeakKeyDictionary[Trainer, PeriodClock] = weakref.WeakKeyDictionary()


class PeriodClock(TrainerHookBase):
    """Splits the trainer's batches into periods of ``state.iterations`` iterations.

    Registered at ``"setup"`` (start of the first unfinished period) and ``"post_steps"`` (after
    each iteration's update). At a period boundary it calls ``on_period_end`` on every listener,
    phase by phase (:data:`PHASES`: ``record``, ``method``, ``persist``; in the order they were
    added within a phase), moves the schedule to the next task, then calls ``on_period_start``
    in the same order; after the last period it asks the trainer to stop.

    Args:
        state: the run's state; the clock advances ``state.period`` and ``state.iteration``.
        schedule: the task schedule to drive, or ``None`` when the environment is set by hand.
    """

    def __init__(self, state: LifelongState, schedule: TaskSchedule | None = None) -> None:
        self.state = state
        self.schedule = schedule
        self._phases: dict[str, list[PeriodListener]] = {phase: [] for phase in PHASES}
        self._trainer: Trainer | None = None

    @classmethod
    def of(cls, trainer: Trainer) -> PeriodClock:
        """The clock registered on ``trainer``."""
        try:
            return _CLOCKS[trainer]
        except KeyError:
            raise LookupError(
                "no PeriodClock is registered on this trainer: register one first"
            ) from None

    @property
    def listeners(self) -> list[PeriodListener]:
        """Every listener, in the order they are called."""
        return [listener for phase in PHASES for listener in self._phases[phase]]

    def add_listener(self, listener: PeriodListener, phase: Phase = "method") -> None:
        """Calls ``listener`` at every period boundary, in ``phase`` (see :data:`PHASES`)."""
        if not isinstance(listener, PeriodListener):
            raise TypeError(f"{type(listener).__name__} has no on_period_start/on_period_end")
        if phase not in self._phases:
            raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
        self._phases[phase].append(listener)

    def register(self, trainer: Trainer, name: str = "period_clock") -> None:
        self._trainer = trainer
        _CLOCKS[trainer] = self
        trainer.register_module(name, self)
        trainer.register_op("setup", self.begin)
        trainer.register_op("post_steps", self.tick)

    def begin(self) -> None:
        """Starts the current period (the first one, or the one a resumed run stopped in)."""
        self._start(self.state.period)

    def tick(self) -> None:
        """Counts one finished iteration; closes and opens periods at the boundaries."""
        state = self.state
        state.iteration += 1
        if state.iteration < state.iterations:
            return
        period = state.period
        state.periods_done = period + 1
        for listener in self.listeners:
            listener.on_period_end(period)
        if period + 1 < state.num_periods:
            state.period, state.iteration = period + 1, 0
            self._start(state.period)
        elif self._trainer is not None:
            self._trainer.request_stop("all periods done")

    def _start(self, period: int) -> None:
        if self.schedule is not None:
            self.schedule.set_period(period)
        for listener in self.listeners:
            listener.on_period_start(period)

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None


class IterationRecorder(TrainerHookBase):
    """Records each iteration's mean return and loss into the state and a torchrl logger.

    Registered at ``"setup"`` (starts the iteration clock), ``"pre_steps_log"`` (the batch, before
    the update: the return of the policy that collected it), ``"post_optim_complete_log"`` (the
    loss; the iteration's time stops here), ``"post_steps_log"`` (writes the iteration's metrics,
    ``train/return``, ``train/loss``, ``time/iteration_s``, ..., at the global iteration index)
    and ``"shutdown"`` (flushes the logger). With a :class:`PeriodClock` registered before it,
    it also listens to the periods and logs ``time/period_s`` once per period, at the step of the
    period's first iteration (see :mod:`llirl.periods.metrics`). A period's last iteration is
    written, and the logger flushed, when the period ends, before the run's checkpoint: a killed
    run's logs hold every iteration of every period its checkpoint holds.

    ``time/iteration_s`` covers collecting the iteration's episodes and the update, not the work
    done between periods (checkpoints, LLIRL's inference), which ``time/period_s`` includes: a
    period's time is that of its iterations plus its start.

    Any collector's layout is read (see :func:`~llirl.collectors.layout.as_episodes`): the
    project's ``[m, T]`` batches of whole episodes, or a stock torchrl collector's flat or
    ``[B, T]`` batches, whose episodes may start in one batch and end in the next. An
    iteration's return is the mean over the episodes that *end* in its batch, each counted
    whole: the part of an episode collected in earlier batches of the period is carried over by
    trajectory id. An episode still running when a period ends is dropped (its steps count in
    ``env_steps``, its return is not recorded: it ran on two tasks).

    Args:
        state: the run's state (``returns`` and ``env_steps`` are filled in).
        logger: a torchrl logger, or ``None``.
        on_record: called with the metrics dict of each iteration (e.g. a progress bar).

    Keyword Args:
        mask_key: where a padded batch keeps its mask of valid steps.
    """

    def __init__(
        self,
        state: LifelongState,
        logger: Logger | None = None,
        on_record: Any = None,
        *,
        mask_key: Any = MASK_KEY,
    ) -> None:
        self.state = state
        self.logger = logger
        self.on_record = on_record
        self.mask_key = mask_key
        #: Returns so far of the episodes a batch ended inside, by trajectory id.
        self._open: dict[int, float] = {}
        self._pending: dict[str, float] = {}
        self._step = 0
        now = time.perf_counter()
        self._iteration_start = now
        self._update_done: float | None = None
        self._period_start = now

    def register(self, trainer: Trainer, name: str = "iteration_recorder") -> None:
        trainer.register_module(name, self)
        # Without a clock there are no periods, only iterations. Listening before the method does
        # puts LLIRL's inference inside the period's time.
        with contextlib.suppress(LookupError):
            PeriodClock.of(trainer).add_listener(self, phase="record")
        trainer.register_op("setup", self.start_clock)
        trainer.register_op("pre_steps_log", self.record_batch)
        trainer.register_op("post_optim_complete_log", self.record_loss)
        trainer.register_op("post_steps_log", self.flush)
        trainer.register_op("shutdown", self.flush_logger)

    def start_clock(self) -> None:
        """Starts timing the first iteration (after the first period's start)."""
        self._iteration_start = time.perf_counter()
        self._update_done = None

    def on_period_start(self, period: int) -> None:
        self._period_start = time.perf_counter()
        self._open.clear()

    def on_period_end(self, period: int) -> None:
        # The period's last iteration is written now, before the checkpoint that ends the period
        # (listeners after this one): a run killed right after it has logged every row it saved.
        self._emit()
        if self.logger is None:
            return
        elapsed = time.perf_counter() - self._period_start
        step = names.period_step(period, self.state.iterations)
        self.logger.log_metrics({names.TIME_PERIOD: elapsed}, step=step)

    def flush_logger(self) -> None:
        """Pushes what the logger buffers to disk (TensorBoard writes every two minutes)."""
        if self.logger is not None:
            self.logger.flush()

    def _finished_returns(self, episodes: TensorDictBase) -> torch.Tensor:
        """The whole returns of the episodes that end in this batch; keeps the others open."""
        returns = episode_returns(episodes)
        ended = complete_episodes(episodes)
        if bool(ended.all()) and not self._open:
            return returns
        if TRAJ_KEY not in episodes.keys(include_nested=True):
            return returns[ended]  # without ids an episode cannot be followed across batches
        ids = episodes.get(TRAJ_KEY)[:, 0].tolist()
        total = returns.double()
        for row, traj in enumerate(ids):
            if traj in self._open:
                total[row] += self._open.pop(traj)
            if not bool(ended[row]):
                self._open[traj] = float(total[row])
        return total[ended].to(returns.dtype)

    def record_batch(self, batch: TensorDictBase) -> None:
        state = self.state
        episodes = as_episodes(batch, mask_key=self.mask_key)
        finished = self._finished_returns(episodes)
        steps = int(episodes.get(MASK_KEY).sum())
        if finished.numel() == 0:
            raise ValueError(
                f"no episode ended in the batch of period {state.period + 1}, iteration "
                f"{state.iteration + 1}: an iteration's return is that of the episodes it "
                "ends; collect at least one whole episode per batch (frames_per_batch of at "
                "least the horizon, or trajs_per_batch)"
            )
        mean_return = float(finished.mean())
        if not math.isfinite(mean_return):
            raise NumericalError(names.TRAIN_RETURN, state.period + 1, state.iteration + 1)
        state.returns[state.period, state.iteration] = mean_return
        state.env_steps += steps
        self._step = names.iteration_step(state.period, state.iteration, state.iterations)
        self._pending = {
            names.TRAIN_RETURN: mean_return,
            names.TRAIN_EPISODE_LENGTH: steps / episodes.shape[0],
            names.LIFELONG_PERIOD: float(state.period),
        }

    def record_loss(self, optim_steps: int, average_losses: TensorDictBase | None) -> None:
        self._update_done = time.perf_counter()
        if average_losses is None:
            return
        loss = sum(v for k, v in average_losses.items() if str(k).startswith("loss"))
        if isinstance(loss, torch.Tensor):
            value = float(loss.detach())
            if not math.isfinite(value):
                state = self.state
                raise NumericalError(names.TRAIN_LOSS, state.period + 1, state.iteration + 1)
            self._pending[names.TRAIN_LOSS] = value
        if "grad_norm" in average_losses:
            self._pending[names.TRAIN_GRAD_NORM] = float(average_losses.get("grad_norm").detach())

    def _emit(self) -> None:
        """Writes the current iteration's metrics, once."""
        if not self._pending:
            return
        end = self._update_done if self._update_done is not None else time.perf_counter()
        self._pending[names.TIME_ITERATION] = end - self._iteration_start
        metrics, self._pending = self._pending, {}
        if self.logger is not None:
            self.logger.log_metrics(metrics, step=self._step)
            if (self._step + 1) % self.state.iterations == 0:  # the period's last iteration
                self.logger.flush()
        if self.on_record is not None:
            self.on_record(metrics)

    def flush(self, batch: TensorDictBase) -> None:
        self._emit()
        # The next iteration starts now: the period boundary (run in "post_steps") is behind us.
        self._iteration_start = time.perf_counter()
        self._update_done = None

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None
