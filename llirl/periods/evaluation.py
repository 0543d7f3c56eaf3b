"""``EvaluationHook``: how would the learner *start* on each task it has seen, and on new ones?

Every ``every`` periods, at the period's end, the hook measures, without training and without
touching the run, the return the method's period-start choice gets on every task seen so far and
on a fixed probe set of tasks not in the sequence. What "the method's choice" is comes from a
callable (``choose(env, generator)``, see :meth:`llirl.methods.LifelongMethod.evaluation_policy`):
LLIRL infers the cluster from exploration on the task and answers with that cluster's policy; CA
with its current policy; Robust, Adaptive and MAML with their universal policy before
adaptation.

Nothing of the run moves: the episodes run on a separate env (its own random states), with a
scratch copy of the actor, their noise from the hook's own generator; the hook's state (its
generator, its rows) is part of the run's checkpoint. ``returns.npy`` is the same with the hook on
or off, and a resumed run evaluates exactly as an uninterrupted one.

Files (rewritten atomically after each evaluation): ``eval.npy`` ``[E, J]`` (return on task ``j``
after the ``e``-th evaluated period, NaN where task ``j`` was not seen yet; the probe tasks are
the last columns, always evaluated) and ``eval.json`` (the periods, the tasks and their labels,
what answered on each: a cluster, or ``"current"`` / ``"universal"``, and ``reference``: the
return of the actor's initial weights on each probe task, the from-scratch reference of forward
transfer; NaN on the sequence's tasks).
"""

from __future__ import annotations

import copy
import io
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.trainers import Trainer, TrainerHookBase

from llirl.collectors.episodes import EpisodeCollector, episode_returns
from llirl.periods.hooks import PeriodClock
from llirl.periods.state import LifelongState
from llirl.policies.exploration import sampling_from
from llirl.rundir import EVAL_FILE, EVAL_INFO_FILE, atomic_write_bytes, strict_json
from llirl.storage import from_json_tensor, json_tensor
from llirl.transforms.task_schedule import TaskSchedule

#: ``choose(env, generator) -> (policy weights, what answered)``: the method's start on ``env``.
Chooser = Callable[[EnvBase, torch.Generator], tuple[dict[str, torch.Tensor], dict[str, Any]]]


def distinct_tasks(
    tasks: torch.Tensor, labels: torch.Tensor | None
) -> tuple[torch.Tensor, list[int]]:
    """``(the distinct tasks [J, d], the column of each period)``: one per label (its first
    period's task), or every period its own when there are no labels."""
    if labels is None:
        return tasks.clone(), list(range(tasks.shape[0]))
    order = list(dict.fromkeys(int(x) for x in labels.tolist()))
    column = {label: j for j, label in enumerate(order)}
    first = [int(labels.tolist().index(label)) for label in order]
    return tasks[first].clone(), [column[int(x)] for x in labels.tolist()]


#: The seed of the tasks' sampling priorities (``max_tasks``): fixed, since the sample must not
#: depend on anything but the task order.
EVAL_SAMPLE_SEED = 20_211_031


class EvaluationHook(TrainerHookBase):
    """Periodic evaluation of the method's period start on seen and probe tasks.

    Args:
        state: the run's state (which periods are done).
        make_env: a fresh env of the run's kind, ``make_env(generator)``; the hook wraps it in a
            :class:`TaskSchedule` of its own.
        actor: the live actor; a scratch copy runs the evaluated weights.
        choose: the method's choice on a task (see :data:`Chooser`).
        tasks: the run's task sequence ``[T, d]``.

    Keyword Args:
        labels: the sequence's task labels ``[T]`` (periods with one label share a column).
        probe: the probe tasks ``[P, d]`` (not in the sequence).
        every: evaluate after every ``every``-th period (and after the last one).
        max_tasks: evaluate at most this many of the tasks seen (``None``: all of them): a
            uniform sample of the tasks seen so far, the same one from evaluation to evaluation
            (each task has a fixed random priority; the ``max_tasks`` seen tasks of lowest
            priority are evaluated, a reservoir sample), so that an evaluation's cost stays
            bounded however long the run; the probes are always evaluated.
        episodes: episodes per evaluated task (``None``: one batch of the env's rows).
        generator: the hook's random stream (exploration and action noise).
        env_generator: the evaluation env's random initial states (``make_env``'s argument;
            defaults to ``generator``, which suits a CPU run).
        run_dir: where ``eval.npy`` and ``eval.json`` go (``None``: keep them in memory only).
    """

    def __init__(
        self,
        state: LifelongState,
        make_env: Callable[[torch.Generator], EnvBase],
        actor: torch.nn.Module,
        choose: Chooser,
        tasks: torch.Tensor,
        *,
        labels: torch.Tensor | None = None,
        probe: torch.Tensor | None = None,
        every: int = 10,
        max_tasks: int | None = None,
        episodes: int | None = None,
        generator: torch.Generator | None = None,
        env_generator: torch.Generator | None = None,
        run_dir: Path | None = None,
    ) -> None:
        if int(every) < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        if max_tasks is not None and int(max_tasks) < 1:
            raise ValueError(f"max_tasks must be >= 1 or None, got {max_tasks}")
        self.state, self.actor, self.choose = state, actor, choose
        self.seen_tasks, self.columns = distinct_tasks(tasks, labels)
        self.labels = None if labels is None else labels.tolist()
        self.probe = probe if probe is not None else tasks.new_zeros(0, tasks.shape[1])
        self.every, self.episodes, self.run_dir = int(every), episodes, run_dir
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.max_tasks = None if max_tasks is None else int(max_tasks)
        #: each seen task's fixed priority in the sample (drawn from a stream of its own, so
        #: the hook's generator, and every evaluated number, is the same with or without one)
        self.priority = torch.rand(
            self.seen_tasks.shape[0], generator=torch.Generator().manual_seed(EVAL_SAMPLE_SEED)
        ).tolist()
        all_tasks = torch.cat([self.seen_tasks, self.probe])
        self.schedule = TaskSchedule(all_tasks)
        self.env_generator = env_generator if env_generator is not None else self.generator
        self.env = TransformedEnv(make_env(self.env_generator), self.schedule)
        self.scratch = copy.deepcopy(actor)
        #: The actor's weights before any training: the from-scratch reference.
        self.initial = {k: v.detach().clone() for k, v in actor.state_dict().items()}
        self.collector = EpisodeCollector(self.env, self.scratch)
        #: The initial weights' return on the probe columns (NaN elsewhere), at the first
        #: evaluation.
        self.reference: list[float] | None = None
        self.rows: list[list[float]] = []
        self.records: list[dict[str, Any]] = []
        #: Wall time spent evaluating and the task evaluations made (this session; not state).
        self.seconds, self.task_evaluations = 0.0, 0

    # ---------------------------------------------------------------------------- hooks
    def register(self, trainer: Trainer, name: str = "evaluation") -> None:
        trainer.register_module(name, self)
        PeriodClock.of(trainer).add_listener(self, phase="persist")

    def on_period_start(self, period: int) -> None:
        return None

    def on_period_end(self, period: int) -> None:
        last = period + 1 == self.state.num_periods
        if (period + 1) % self.every == 0 or last:
            self.evaluate(period)

    # ------------------------------------------------------------------------ evaluation
    @property
    def num_columns(self) -> int:
        return int(self.seen_tasks.shape[0] + self.probe.shape[0])

    def _return_on(self, column: int, initial: bool = False) -> tuple[float, dict[str, Any]]:
        self.schedule.set_period(column)
        if initial:
            weights, answer = self.initial, {"policy": "initial"}
        else:
            weights, answer = self.choose(self.env, self.generator)
        self.scratch.load_state_dict(weights)
        rows = int(self.env.batch_size[0]) if self.env.batch_size else 1
        batches = max(1, math.ceil((self.episodes or rows) / rows))
        returns = []
        with sampling_from(self.scratch, self.generator):
            for _ in range(batches):
                returns.append(episode_returns(self.collector.rollout()).double())
        return float(torch.cat(returns).mean()), answer

    @torch.no_grad()
    def evaluate(self, period: int) -> list[float]:
        """Evaluates after ``period`` (0-based): every column seen by then, and the probes."""
        start = time.perf_counter()
        seen = set(self.columns[: period + 1])
        first_probe = int(self.seen_tasks.shape[0])
        if self.reference is None:  # the probes' from-scratch reference, once
            self.task_evaluations += self.num_columns - first_probe
            self.reference = [math.nan] * first_probe + [
                self._return_on(j, initial=True)[0] for j in range(first_probe, self.num_columns)
            ]
        row = [math.nan] * self.num_columns
        answers: dict[str, Any] = {}
        chosen = self.sample(seen)
        for column in range(self.num_columns):
            if column < first_probe and column not in chosen:
                continue
            row[column], answers[str(column)] = self._return_on(column)
        self.rows.append(row)
        self.records.append({"period": period + 1, "answers": answers})
        self.write()
        self.seconds += time.perf_counter() - start
        self.task_evaluations += len(answers)
        return row

    def sample(self, seen: set[int]) -> set[int]:
        """The seen columns evaluated: all of them, or the ``max_tasks`` of lowest priority."""
        if self.max_tasks is None or len(seen) <= self.max_tasks:
            return seen
        return set(sorted(seen, key=lambda j: self.priority[j])[: self.max_tasks])

    # ----------------------------------------------------------------------------- files
    def info(self) -> dict[str, Any]:
        seen = int(self.seen_tasks.shape[0])
        return {
            "periods": [r["period"] for r in self.records],
            "tasks": self.seen_tasks.tolist() + self.probe.tolist(),
            "probe_columns": list(range(seen, self.num_columns)),
            "max_tasks": self.max_tasks,
            "period_columns": self.columns,
            "labels": self.labels,
            "answers": [r["answers"] for r in self.records],
            "reference": self.reference,
        }

    def write(self) -> None:
        if self.run_dir is None:
            return
        buf = io.BytesIO()
        np.save(buf, np.asarray(self.rows, dtype=np.float64).reshape(-1, self.num_columns))
        atomic_write_bytes(self.run_dir / EVAL_FILE, buf.getvalue())
        text = strict_json(self.info(), indent=1) + "\n"
        atomic_write_bytes(self.run_dir / EVAL_INFO_FILE, text.encode())

    # ----------------------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        # rows and records as tensors: each is one chunk of the checkpoints' pack, written once
        # (llirl.trainer.packs), however many evaluations the run has made
        return {
            "rows": [torch.tensor(r, dtype=torch.float64) for r in self.rows],
            "reference": self.reference,
            "records": [json_tensor(r) for r in self.records],
            "generator": self.generator.get_state(),
            "env_generator": self.env_generator.get_state(),
            "collector": self.collector.state_dict(),
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        # a checkpoint of the previous format holds lists and dicts
        self.rows = [r.tolist() if isinstance(r, torch.Tensor) else list(r)
                     for r in state_dict["rows"]]  # fmt: skip
        self.reference = state_dict["reference"]
        self.records = [from_json_tensor(r) if isinstance(r, torch.Tensor) else copy.deepcopy(r)
                        for r in state_dict["records"]]  # fmt: skip
        self.generator.set_state(state_dict["generator"])
        self.env_generator.set_state(state_dict["env_generator"])
        self.collector.load_state_dict(state_dict["collector"])
        self.write()


__all__ = ["Chooser", "EvaluationHook", "distinct_tasks"]
