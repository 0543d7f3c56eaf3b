"""The lifelong run: its pieces, its period protocol, its state, its files.

:func:`llirl.trainer.build.build_run` assembles a :class:`LifelongRun` from a configuration; this
module says what the run does with it.

Data flow of one run: configuration -> batched environment wrapped in :class:`TaskSchedule` ->
(each period) the method picks the starting policy -> :class:`EpisodeCollector` gathers ``m``
complete episodes per iteration -> the learner's loss and optimiser step (the ``Trainer``'s own
optimisation loop) -> the iteration's return is recorded -> at the period's end the method keeps
what it keeps and the run files are rewritten. The periods come from
:class:`~llirl.periods.hooks.PeriodClock`, so every method runs through the same loop.

The period protocol, in one place: at every period boundary the clock calls its listeners by
phase, ``record`` (the :class:`~llirl.periods.IterationRecorder` writes the period's last row),
``method`` (the method and its hooks choose or write back policies), ``persist``
(:class:`RunPersister` checks the policy, writes the checkpoint and the run files). Each is
registered once, when the run is built.
"""

from __future__ import annotations

import gc
import logging
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig
from torchrl.envs import TransformedEnv
from torchrl.record.loggers import Logger
from torchrl.trainers import Trainer

from llirl.collectors.episodes import EpisodeCollector
from llirl.envs.batched import BatchedTaskEnv
from llirl.errors import NumericalError, RunInterrupted
from llirl.methods.base import LifelongMethod, RunInfo
from llirl.periods.hooks import IterationRecorder
from llirl.periods.state import LifelongState
from llirl.rundir import Status, Summary
from llirl.seeding import global_rng_state, set_global_rng_state
from llirl.trainer.pretraining import pretrain
from llirl.trainer.results import return_metrics
from llirl.trainer.store import RunStore
from llirl.transforms.task_schedule import TaskSchedule

log = logging.getLogger(__name__)


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Keeps the objects alive on entry (the imported libraries, the run itself: about 420,000
    in a navigation run) out of the garbage collector's full collections until exit.

    A full collection walks every tracked object; with torch, torchrl and Hydra loaded that took
    about 200 ms, now and then in the middle of a period's inference or a policy iteration
    (the bench's slowest period was one). Frozen, it walks only what the run made since.
    Nothing is computed differently. On exit the objects are unfrozen, so a process that runs
    many runs (a Hydra multirun on the basic launcher, a test session) still collects each
    one's garbage. A process that froze its heap itself, or turned the collector off, is left
    as it is.
    """
    if gc.get_freeze_count() or not gc.isenabled():
        yield
        return
    gc.freeze()  # no collection first: what is garbage now is collected after the run
    try:
        yield
    finally:
        gc.unfreeze()


@dataclass(frozen=True)
class RunFactories:
    """How the run makes more of its own pieces (for methods, through :class:`RunContext`).

    Attributes:
        env: ``env(batch_size, generator)``: a fresh env of the run's kind.
        optimizer: ``optimizer(params)``: an optimiser of the learner's kind and settings.
        trainer: ``trainer(collector, optimizer)``: a torchrl ``Trainer`` running the run's
            learner (loss, advantage, epochs, gradient clip) on ``collector``'s batches.
    """

    env: Callable[[int, torch.Generator], BatchedTaskEnv]
    optimizer: Callable[[Iterable[torch.nn.Parameter]], torch.optim.Optimizer]
    trainer: Callable[[EpisodeCollector, torch.optim.Optimizer], Trainer]


@dataclass
class LifelongRun:
    """Everything a lifelong run is made of, built by :func:`~llirl.trainer.build.build_run`.

    It implements :class:`~llirl.methods.base.RunContext`, the methods' view of the run: the
    environment and its schedule, the active actor and its optimiser, the state, the run's
    random generators, its plain settings (:attr:`info`) and the factories of more pieces.
    """

    cfg: DictConfig
    #: The run directory: its lock, checkpoints and run files.
    store: RunStore
    env: TransformedEnv
    schedule: TaskSchedule
    actor: Any
    loss: torch.nn.Module
    optimizer: torch.optim.Optimizer
    collector: EpisodeCollector
    trainer: Trainer
    state: LifelongState
    method: LifelongMethod
    logger: Logger | None
    generators: dict[str, torch.Generator]
    env_name: str
    info: RunInfo
    recorder: IterationRecorder
    factories: RunFactories
    #: The ground-truth task label of each period (``None``: the sequence has none).
    labels: torch.Tensor | None = None
    #: The periodic evaluation (``eval.every > 0``), an ``EvaluationHook``.
    evaluation: Any = None
    wall_time_s: float = 0.0
    #: Called with ``(done, total)`` after each pre-training iteration (a progress bar).
    on_pretrain: Callable[[int, int], None] | None = None
    _stop_requested: bool = False
    _started_at: float = field(default=0.0, repr=False)

    @property
    def run_dir(self) -> Path:
        return self.store.path

    @property
    def resume_command(self) -> str | None:
        """The command that resumes this run, written into unfinished summaries."""
        return self.store.resume_command

    @resume_command.setter
    def resume_command(self, command: str | None) -> None:
        self.store.resume_command = command

    @property
    def base_env(self) -> BatchedTaskEnv:
        base = self.env.base_env
        assert isinstance(base, BatchedTaskEnv)
        return base

    # ------------------------------------------------------------------ RunContext builders
    def make_env(self, batch_size: int, generator: torch.Generator) -> BatchedTaskEnv:
        return self.factories.env(batch_size, generator)

    def make_optimizer(self, params: Iterable[torch.nn.Parameter]) -> torch.optim.Optimizer:
        return self.factories.optimizer(params)

    def train_policy(
        self, collector: EpisodeCollector, optimizer: torch.optim.Optimizer, iterations: int
    ) -> int:
        """Pre-training (:func:`~llirl.trainer.pretraining.pretrain`): ``iterations`` batches
        through a torchrl ``Trainer`` with the run's learner; returns the env steps taken."""
        return pretrain(self.factories.trainer, collector, optimizer, iterations,
                        progress=self.pretraining_progress,
                        stop_if_asked=self.stop_if_asked)  # fmt: skip

    # --------------------------------------------------------------------------- results
    def summary(self, status: Status, error: str | None = None) -> Summary:
        """The contents of ``summary.json`` for the run as it stands."""
        summary: dict[str, Any] = {
            "method": self.method.name,
            "env": self.env_name,
            "seed": self.info.seed,
            "num_periods": self.state.num_periods,
            "iterations": self.state.iterations,
            "episodes": self.info.episodes,
            **return_metrics(self.state.returns),
            **self.method.summary(),
            "tasks": self.schedule.tasks.tolist(),
            "labels": None if self.labels is None else self.labels.tolist(),
            "env_steps": int(self.state.env_steps),
            "wall_time_s": round(self.wall_time_s, 3),
            "periods_done": self.state.periods_done,
            "status": status,
        }
        if error is not None:
            summary["error"] = error
        if status != "complete" and self.resume_command:
            summary["resume_command"] = self.resume_command
        return summary  # type: ignore[return-value]

    def write_files(self, status: Status, error: str | None = None) -> Summary:
        summary = self.summary(status, error)
        self.store.write(summary, self.state.returns)
        return summary

    def write_last_files(self, status: Status, error: str | None = None) -> None:
        """:meth:`write_files` on the way out of a stopped run: when even that fails (the disk
        that stopped it is full) the error that stopped the run is the one to report, and the
        summary on disk, never ``complete``, stays as it was."""
        try:
            self.write_files(status, error)
        except OSError as exc:
            log.error("could not write %s's summary (%s); it keeps its last state", self.run_dir,
                      exc)  # fmt: skip

    # ---------------------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        """Everything the run needs to continue after the last finished period: its progress,
        the schedule, the random streams, and the trainer's state tree (collector, loss module,
        optimiser, and every hook registered on it, each returning its own state), the
        method's included."""
        st = self.state
        return {
            "progress": {
                "periods_done": st.periods_done,
                "env_steps": st.env_steps,
                "returns": torch.from_numpy(st.returns.copy()),
                "wall_time_s": self.wall_time_s,
            },
            "schedule": self.schedule.state_dict(),
            "generators": {name: g.get_state() for name, g in self.generators.items()},
            "global_rng": global_rng_state(),
            "trainer": self.trainer.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        progress = state["progress"]
        st = self.state
        st.periods_done = int(progress["periods_done"])
        st.period, st.iteration = min(st.periods_done, st.num_periods - 1), 0
        st.env_steps = int(progress["env_steps"])
        st.returns[...] = progress["returns"].numpy()
        self.wall_time_s = float(progress["wall_time_s"])
        self.schedule.load_state_dict(state["schedule"])
        self.trainer.load_state_dict(state["trainer"])
        for name, g in self.generators.items():
            g.set_state(state["generators"][name])
        set_global_rng_state(state["global_rng"])

    def resume(self) -> bool:
        """Restores the newest intact checkpoint of ``run_dir``; ``False`` when there is none yet.

        A newer checkpoint that is torn or altered is passed over, with a warning naming it, and
        renamed to ``<name>.damaged``; the run goes on from the one before, redoing the periods
        after it. The first unfinished period is run again from its start, so its log rows (and
        those of any period redone) are dropped first (CSV files are cut; TensorBoard is told to
        purge every event from that step on).

        With nothing to resume, what an earlier run left is removed as :meth:`start_over` does,
        the pre-training's progress (MAML's meta-training) kept, which :meth:`train` continues.

        Raises:
            NoIntactCheckpointError: there are checkpoints, but none can be read.
        """
        with self.store.hold():
            found = self.store.newest()
            if found is None:
                self.start_over(keep_pretraining=True)
                return False
            self.load_state_dict(found.state)
            st = self.state
            moved = self.store.resumed(found, self.logger, st.periods_done * st.iterations)
            if found.skipped:
                log.warning(
                    "resuming from %s (after period %d) instead; set aside: %s",
                    found.path,
                    st.periods_done,
                    ", ".join(map(str, moved)) or "none",
                )
        return True

    def start_over(self, *, keep_pretraining: bool = False) -> None:
        """Starts the run from its first period in a directory an earlier run may have used:
        that run's checkpoints, run files and logged steps are removed
        (:func:`~llirl.trainer.checkpoint.clear_run_dir`), so that a later ``resume()`` cannot
        continue the run this one replaces, and no file mixes the two.

        Keyword Args:
            keep_pretraining: keep the pre-training's progress (MAML's meta-training), which a
                resumed run with no finished period continues.
        """
        self.store.clear(self.logger, keep_pretraining=keep_pretraining)

    def pretraining_progress(self, done: int, total: int) -> None:
        """Called after each pre-training iteration (Robust's, Adaptive's, MAML's): hands the
        count to :attr:`on_pretrain` (a progress bar), if one is set."""
        if self.on_pretrain is not None:
            self.on_pretrain(done, total)

    def request_stop(self) -> None:
        """Asks the run to stop after the current iteration (what SIGINT and SIGTERM do)."""
        self._stop_requested = True

    def stop_if_asked(self) -> None:
        """Registered at the trainer's ``post_steps``: honours :meth:`request_stop`."""
        if self._stop_requested:
            raise RunInterrupted("stopped on request")

    def elapsed(self) -> float:
        """Wall time of the run so far, earlier sessions of a resumed run included."""
        return time.perf_counter() - self._started_at

    # -------------------------------------------------------------------------- training
    def train(self, on_iteration: Callable[[dict[str, float]], None] | None = None) -> Summary:
        """Runs the remaining periods and returns the final summary (also written to ``run_dir``).

        The loop is torchrl's ``Trainer.train()``; the periods are cut out of its iterations by
        the :class:`~llirl.periods.hooks.PeriodClock` (docs/architecture.md, "The path of one
        period")::

            for t in remaining periods:                  # PeriodClock
                schedule.set_period(t)                   # task t on every row
                on_period_start(t)  # phases: record, method (LLIRL: explore, infer, load policy)
                for i in range(train.iterations):        # Trainer.train
                    batch = collector.next()             # m complete episodes
                    record the return; loss; optimiser step
                on_period_end(t)    # record, method (LLIRL: write back), persist (checkpoint)

        After every period the run files and a checkpoint are written atomically (the
        ``persist`` phase, :class:`RunPersister`), so a run killed at any
        moment can be resumed (:meth:`resume`) from its last finished period. The run
        directory's lock is held throughout (:func:`~llirl.rundir.hold_run_dir`): one writer at a
        time. A run neither
        resumed nor started over (:meth:`start_over`) starts over first, so that what an earlier
        run left in ``run_dir`` never mixes with its files.

        Args:
            on_iteration: called with each iteration's metrics (a progress bar, say).

        Raises:
            RunInterrupted: :meth:`request_stop` was called; ``summary.json`` says
                ``"interrupted"``.
            RunDirInUse: another process is writing ``run_dir``; nothing was written.
            CheckpointWriteError: a checkpoint could not be written (a full disk); the ones on
                disk are unchanged and ``summary.json`` says ``"failed"``.
            Whatever else stops the run; ``summary.json`` then says ``"failed"``.
        """
        with self.store.hold(), frozen_heap():
            return self._train(on_iteration)

    def _train(self, on_iteration: Callable[[dict[str, float]], None] | None) -> Summary:
        if self.state.complete:
            return self.write_files("complete")
        if not self.store.ready and self.state.periods_done == 0:
            # neither resumed nor started over: a fresh run, which continues the pre-training's
            # progress if it is this run's (it is keyed by the settings; another's is ignored)
            self.start_over(keep_pretraining=True)
        self.recorder.on_record = on_iteration
        self._started_at = time.perf_counter() - self.wall_time_s
        self._stop_requested = False
        self.store.write_tasks(self.schedule.tasks, self.labels)
        self.write_files("running")
        try:
            self.trainer.train()
        except (KeyboardInterrupt, RunInterrupted):
            self.wall_time_s = self.elapsed()
            self.write_last_files("interrupted")
            raise
        except BaseException as exc:
            self.wall_time_s = self.elapsed()
            self.write_last_files("failed", error=f"{type(exc).__name__}: {exc}")
            raise
        self.wall_time_s = self.elapsed()
        return self.write_files("complete" if self.state.complete else "incomplete")


class RunPersister:
    """The ``persist`` phase: at a period's end, after the recorder and the method, checks the
    policy, then writes the checkpoint and the run files (atomically)."""

    def __init__(self, run: LifelongRun) -> None:
        self.run = run

    def on_period_start(self, period: int) -> None:
        return None

    def on_period_end(self, period: int) -> None:
        run = self.run
        for name, p in run.actor.named_parameters():
            if not bool(torch.isfinite(p).all()):
                raise NumericalError(f"policy parameter {name}", period + 1)
        run.wall_time_s = run.elapsed()
        run.store.save(run.state_dict(), period)
        summary = run.write_files("running")
        try:  # the period is saved: a method's note that fails must not fail the run
            log.info(period_line(run, period))
            resolved = summary.get("resolved")
            if period == 0 and isinstance(resolved, dict):  # what "auto" became, once a run
                words = ", ".join(f"{k} {_plain(v)}" for k, v in resolved.items())
                log.info("settings on this env: %s", words)
        except Exception as exc:  # reported, and the run goes on
            log.warning("period %d's log line failed: %s: %s", period + 1, type(exc).__name__, exc)


def period_line(run: LifelongRun, period: int) -> str:
    """The run log's line for a finished ``period`` (0-based): its task, the mean return over
    its iterations and that of its first and last, what the method did, and the run's wall
    time so far."""
    st = run.state
    returns = st.returns[period]
    task = _plain(run.schedule.tasks[period].tolist())
    line = (
        f"period {period + 1} of {st.num_periods} (task {task}): return "
        f"{float(np.mean(returns)):.2f} over its iterations (first {float(returns[0]):.2f}, "
        f"last {float(returns[-1]):.2f})"
    )
    note = run.method.period_note(period)
    return f"{line}{'; ' + note if note else ''}; {run.wall_time_s:.1f} s into the run"


def _plain(value: Any) -> str:
    """A setting's value for a log line, in the configuration's words: floats to four
    significant digits, ``None`` as ``null``, booleans as ``true`` / ``false``, lists alike."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_plain(v) for v in value) + "]"
    return "null" if value is None else str(value)
