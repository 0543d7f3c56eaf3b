"""Continual-learning metrics of a run: what it remembers, what it transfers, how it clusters.

Inputs are a run's files: ``returns.npy`` ``R[t, i]`` (the mean return of iteration ``i`` of
period ``t``), ``labels.npy`` ``y[t]`` (the task label of each period), and the evaluation's
``eval.npy`` ``E[e, j]`` (the return of the method's period-start choice on task ``j`` after the
``e``-th evaluated period; NaN before task ``j`` was seen) with ``eval.json`` (which columns are
probe tasks, and ``reference``: the return of the initial, untrained weights on every column).
Every metric is in return units, and every formula is in docs/evaluation.md:

- **forgetting** (Continual World's, on returns): for each seen task evaluated at least twice,
  the best earlier evaluation minus the last one, ``max_{e < E} E[e, j] - E[E, j]``; averaged
  over tasks. Positive: forgotten; ``0`` or below when the last evaluation is the best.
- **backward transfer**: ``E[E, j] - E[first(j), j]``, the last evaluation minus the first one
  after task ``j`` was seen; averaged. Negative is forgetting, positive is later learning helping.
- **forward transfer** (zero-shot, on the probe tasks, which the run never trains on): the last
  evaluation minus the from-scratch reference, ``E[E, p] - ref[p]``, averaged over probes.
- **revisit gain**: the first-iteration return on periods whose label was seen before minus that
  on first visits, ``mean_{t revisit} R[t, 0] - mean_{t first} R[t, 0]``.
- **cluster quality** (LLIRL, with labels): adjusted Rand index and normalised mutual information
  (scikit-learn's), purity (the fraction of periods in their cluster's majority label), and the
  number of clusters against the number of true tasks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score
from sklearn.metrics.cluster import contingency_matrix


def _in_last(evals: np.ndarray, columns: Sequence[int]) -> list[int]:
    """The columns the last evaluation measured: all seen tasks, or (``eval.tasks``) the sample
    of them it evaluated; a task that left the sample has no last value to compare."""
    return [j for j in columns if evals.shape[0] and np.isfinite(evals[-1, j])]


def _over_tasks(
    evals: np.ndarray, columns: Sequence[int], change: Callable[[np.ndarray], float]
) -> float | None:
    """Mean over ``columns`` evaluated at least twice, the last time by the last evaluation, of
    ``change`` of a column's evaluations in order; ``None`` if no column qualifies."""
    seen = [evals[np.isfinite(evals[:, j]), j] for j in _in_last(evals, columns)]
    values = [float(change(e)) for e in seen if e.size >= 2]
    return float(np.mean(values)) if values else None


def forgetting(evals: np.ndarray, columns: Sequence[int]) -> float | None:
    """``max earlier - last`` over the columns of :func:`_over_tasks`."""
    return _over_tasks(evals, columns, lambda e: e[:-1].max() - e[-1])


def backward_transfer(evals: np.ndarray, columns: Sequence[int]) -> float | None:
    """``last - first`` over the columns of :func:`_over_tasks`."""
    return _over_tasks(evals, columns, lambda e: e[-1] - e[0])


def forward_transfer(
    evals: np.ndarray, probe_columns: Sequence[int], reference: Sequence[float]
) -> float | None:
    """Mean over the probe columns of ``last evaluation - reference``."""
    if not len(probe_columns) or evals.shape[0] == 0:
        return None
    last = evals[-1, list(probe_columns)]
    ref = np.asarray(reference, dtype=np.float64)[list(probe_columns)]
    return float(np.mean(last - ref))


def revisit_gain(returns: np.ndarray, labels: Sequence[int]) -> float | None:
    """First-iteration return on revisits minus on first visits (finished periods only)."""
    done = int(np.isfinite(returns).all(axis=1).sum())
    revisit = pd.Series(list(labels)[:done], dtype=object).duplicated().to_numpy(dtype=bool)
    jumpstart = returns[: revisit.size, 0]
    if not revisit.any():  # (the first period is never a revisit)
        return None
    return float(np.mean(jumpstart[revisit]) - np.mean(jumpstart[~revisit]))


@dataclass(frozen=True)
class ClusterQuality:
    """How LLIRL's clusters match the true task labels."""

    ari: float
    nmi: float
    purity: float
    num_clusters: int
    num_tasks: int


def cluster_quality(assignments: Sequence[int], labels: Sequence[int]) -> ClusterQuality:
    """ARI, NMI, purity and the cluster count of ``assignments`` against ``labels``."""
    a, y = list(assignments), list(labels)[: len(assignments)]
    return ClusterQuality(
        ari=float(adjusted_rand_score(y, a)),
        nmi=float(normalized_mutual_info_score(y, a)),
        # each cluster's (column's) majority label: the largest count of its contingency column
        purity=float(contingency_matrix(y, a).max(axis=0).sum() / len(a)),
        num_clusters=len(set(a)),
        num_tasks=len(set(y)),
    )


@dataclass(frozen=True)
class ContinualMetrics:
    """The continual metrics of one run (``None`` where its files do not allow one)."""

    forgetting: float | None
    backward_transfer: float | None
    forward_transfer: float | None
    revisit_gain: float | None
    clusters: ClusterQuality | None


def continual_metrics(
    returns: np.ndarray,
    *,
    labels: Sequence[int] | None = None,
    assignments: Sequence[int] | None = None,
    evals: np.ndarray | None = None,
    probe_columns: Sequence[int] = (),
    reference: Sequence[float] | None = None,
) -> ContinualMetrics:
    """Every metric the inputs allow (see the module's docstring)."""
    seen_columns: list[int] = []
    forget = backward = forward = None
    if evals is not None and evals.shape[0] > 0:
        probes = set(probe_columns)
        seen_columns = [j for j in range(evals.shape[1]) if j not in probes]
        forget = forgetting(evals, seen_columns)
        backward = backward_transfer(evals, seen_columns)
        if reference is not None:
            forward = forward_transfer(evals, probe_columns, reference)
    clusters = None
    if labels is not None and assignments:
        clusters = cluster_quality(assignments, labels)
    return ContinualMetrics(
        forgetting=forget,
        backward_transfer=backward,
        forward_transfer=forward,
        revisit_gain=None if labels is None else revisit_gain(returns, labels),
        clusters=clusters,
    )


__all__ = [
    "ClusterQuality",
    "ContinualMetrics",
    "backward_transfer",
    "cluster_quality",
    "continual_metrics",
    "forgetting",
    "forward_transfer",
    "revisit_gain",
]
