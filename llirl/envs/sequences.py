"""Task sequences: which task each period of a lifelong run faces, and its ground-truth label.

The paper draws every period's task i.i.d. from the environment's task distribution; the
questions of continual learning (what is remembered when a task returns, how fast a new one is
learnt) need sequences with structure. Every generator draws its tasks from the environment's own
:class:`~llirl.envs.tasks.TaskSampler` and the run's ``tasks`` random stream, so a sequence follows
from the seed, for every environment family. The label of a period names its underlying task
(periods with the same label face the same task, up to ``jitter``); ``None`` where the sequence
has no recurring tasks to name (``drift``).

- ``iid``: ``T`` independent draws (the paper); label ``t``.
- ``recurring``: ``K`` tasks drawn once; each period one of them, ``order="random"`` (each of the
  ``K`` once in the first ``K`` periods, in random order, then uniformly at random) or ``"cyclic"``
  (``0, 1, ..., K-1, 0, ...``); plus Gaussian ``jitter`` (absolute, per coordinate), clipped to
  the task box.
- ``cyclic``: ``recurring`` with ``order="cyclic"``.
- ``blocks``: ``K`` tasks, each held for ``block`` consecutive periods, in turn.
- ``drift``: one draw, then a Gaussian step of std ``step`` per period (clipped to the box).
"""

from __future__ import annotations

import torch

from llirl.choices import SCHEDULE_KINDS, SCHEDULE_ORDERS, SequenceSpec
from llirl.envs.tasks import TaskSampler

#: The sequence kinds of ``schedule.kind`` (the config checks against the same list).
SCHEDULES: tuple[str, ...] = SCHEDULE_KINDS
#: The orders of a ``recurring`` sequence.
ORDERS: tuple[str, ...] = SCHEDULE_ORDERS


def _clip(tasks: torch.Tensor, sampler: TaskSampler) -> torch.Tensor:
    low, high = sampler.bounds()
    return torch.maximum(torch.minimum(tasks, high), low)


def _labels(spec: SequenceSpec, num_periods: int, generator: torch.Generator) -> torch.Tensor:
    k = spec.num_tasks
    if spec.kind == "blocks":
        return (torch.arange(num_periods) // spec.block) % k
    if spec.kind == "cyclic" or spec.order == "cyclic":
        return torch.arange(num_periods) % k
    first = torch.randperm(k, generator=generator)[:num_periods]
    rest = torch.randint(0, k, (max(num_periods - k, 0),), generator=generator)
    return torch.cat([first, rest])


def generate_tasks(
    spec: SequenceSpec, sampler: TaskSampler, num_periods: int, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``(tasks [T, task_dim], labels [T] or None)`` of the sequence ``spec``.

    ``iid`` draws exactly what the paper's protocol draws (``sampler.sample(T, generator)``).
    """
    if spec.kind not in SCHEDULES:
        raise ValueError(f"schedule kind must be one of {SCHEDULES}, got {spec.kind!r}")
    if spec.kind == "iid":
        return sampler.sample(num_periods, generator), torch.arange(num_periods)
    if spec.kind == "drift":
        steps = spec.step * torch.randn(num_periods - 1, sampler.task_dim, generator=generator)
        path = [sampler.sample(1, generator)[0]]
        for delta in steps:
            path.append(_clip(path[-1] + delta, sampler))
        return torch.stack(path), None
    base = sampler.sample(spec.num_tasks, generator)
    labels = _labels(spec, num_periods, generator)
    tasks = base[labels]
    if spec.jitter > 0:
        noise = spec.jitter * torch.randn(tasks.shape, generator=generator)
        tasks = _clip(tasks + noise, sampler)
    return tasks, labels


__all__ = ["ORDERS", "SCHEDULES", "SequenceSpec", "generate_tasks"]
