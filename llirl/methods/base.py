"""The interface every lifelong method implements, and what a method may ask of its run.

The lifelong loop is the same for every method: the schedule sets the period's task, a collector
gathers ``m`` episodes per iteration, the learner updates the one active policy. What differs
between methods is what happens at the period boundaries, which policy the period starts from
and what is kept when it ends, and any pre-training before the run. A method expresses that
through the calls of :class:`LifelongMethod`; the :class:`~llirl.periods.hooks.PeriodClock` makes
them at the right moments.

A method sees its run only through :class:`RunContext`, defined here: the pieces (env, schedule,
actor, loss, optimiser, state, generators), a few plain settings (:class:`RunInfo`) and three
builders (an env of another batch size, an optimiser of the learner's kind, a pre-training loop).
It never reads the raw configuration and never imports the trainer, which implements the
protocol (:class:`~llirl.trainer.lifelong.LifelongRun`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.record.loggers import Logger
from torchrl.trainers import TrainerHookBase

from llirl.collectors.episodes import EpisodeCollector
from llirl.envs.batched import BatchedTaskEnv
from llirl.periods.state import LifelongState
from llirl.transforms.task_schedule import TaskSchedule


@dataclass(frozen=True)
class RunInfo:
    """The run's settings a method may read, as plain values.

    Attributes:
        seed: the run's seed (methods derive their own streams from it).
        episodes: ``m``, episodes per iteration.
        gamma: the learner's discount.
        max_grad_norm: the learner's gradient-norm clip, ``None`` for none.
        settings: the env, learner and policy settings as plain containers (for cache keys).
    """

    seed: int
    episodes: int
    gamma: float = 0.99
    max_grad_norm: float | None = None
    settings: dict[str, Any] = field(default_factory=dict)


class RunContext(Protocol):
    """What a method may use of the run it belongs to."""

    env: TransformedEnv
    schedule: TaskSchedule
    actor: Any
    loss: torch.nn.Module
    optimizer: torch.optim.Optimizer
    state: LifelongState
    generators: dict[str, torch.Generator]
    logger: Logger | None
    info: RunInfo

    @property
    def run_dir(self) -> Path: ...

    @property
    def base_env(self) -> BatchedTaskEnv: ...

    def make_env(self, batch_size: int, generator: torch.Generator) -> BatchedTaskEnv:
        """A fresh env of the run's kind with ``batch_size`` rows, its states from
        ``generator``."""
        ...

    def make_optimizer(self, params: Iterable[torch.nn.Parameter]) -> torch.optim.Optimizer:
        """An optimiser of the learner's kind and settings over ``params``."""
        ...

    def train_policy(
        self, collector: EpisodeCollector, optimizer: torch.optim.Optimizer, iterations: int
    ) -> int:
        """``iterations`` updates of the run's learner on ``collector``'s batches through the
        same update path as the lifelong loop (a torchrl ``Trainer``); returns the env steps."""
        ...

    def stop_if_asked(self) -> None:
        """Raises :class:`~llirl.errors.RunInterrupted` when the run was asked to stop (SIGINT,
        SIGTERM): a method's own long loop (pre-training) calls it between iterations."""
        ...

    def pretraining_progress(self, done: int, total: int) -> None:
        """A method's own pre-training loop reports ``done`` of ``total`` iterations (the
        command line shows them in a progress bar)."""
        ...


class LifelongMethod:
    """Base class of the methods; every call has a do-nothing default.

    A subclass overrides what it needs:

    - :meth:`make_actor`: the policy to train, when it is not the Gaussian MLP.
    - :meth:`setup`: once, after the run is built and before training; call
      ``super().setup(run)`` to keep :attr:`run`.
    - :meth:`on_period_start`: the period's task is set; load the policy the period starts from
      into ``run.actor`` (and reset or swap optimiser state).
    - :meth:`on_period_end`: the period's training is over; keep what the method keeps.
    - :meth:`hooks`: extra torchrl ``TrainerHookBase`` objects to register on the trainer.
    - :meth:`state_dict` / :meth:`load_state_dict`: everything it keeps between periods, so
      that a checkpoint taken after a period restores it exactly.
    - :meth:`summary`: the method's fields of ``summary.json``.
    - :meth:`period_note`: what the method did in a period, for the run's log.
    """

    #: The name used in ``summary.json`` and in ``method=`` on the command line.
    name: str = "base"

    def __init__(self) -> None:
        self._run: RunContext | None = None

    @property
    def run(self) -> RunContext:
        if self._run is None:
            raise RuntimeError(f"{type(self).__name__}.setup(run) has not been called")
        return self._run

    def setup(self, run: RunContext) -> None:
        self._run = run

    def on_period_start(self, period: int) -> None:
        return None

    def on_period_end(self, period: int) -> None:
        return None

    def make_actor(
        self, env: BatchedTaskEnv, generator: torch.Generator, *, init_std: float
    ) -> TensorDictModuleBase | None:
        """The policy this method trains (its initial action std ``init_std``, the
        ``policy.init_std`` setting); ``None`` for the Gaussian MLP of ``policy``."""
        return None

    def hooks(self) -> list[TrainerHookBase]:
        return []

    def evaluation_policy(
        self, env: EnvBase, generator: torch.Generator
    ) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """The policy this method would start a period on ``env`` with, and what answered, for
        :class:`~llirl.periods.evaluation.EvaluationHook`; must change nothing of the method.
        Default: the current policy (CA)."""
        return self.run.actor.state_dict(), {"policy": "current"}

    def state_dict(self) -> dict[str, Any]:
        """What the method keeps between periods, for checkpoints (nothing by default)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        return None

    def summary(self) -> dict[str, Any]:
        """``num_clusters`` and ``assignments``; ``None`` for methods without clusters."""
        return {"num_clusters": None, "assignments": None}

    def period_note(self, period: int) -> str:
        """What the method did in ``period`` (0-based), in words for the run's log line of
        that period (``lifelong.log``); empty for nothing to add."""
        return ""
