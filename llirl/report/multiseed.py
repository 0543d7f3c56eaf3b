"""Across seeds: interquartile means, bootstrap intervals, probabilities of improvement, profiles.

The statistics are the `rliable` package's (Agarwal et al., "Deep RL at the edge of the
statistical precipice"), called, not rewritten: the score matrix of a row is ``[runs, periods]``
(each period a task, its score the period's mean return), aggregated by the interquartile mean
and the mean with stratified bootstrap confidence intervals (runs resampled within each period),
the probability that LLIRL's score beats a baseline's, and performance profiles (the fraction of
``(run, period)`` scores above each threshold). ``rliable`` is an extra
(``pip install -e '.[stats]'``, in ``dev``): without it the single-seed report stays complete and
this section says what to install.

The continual-metrics table averages each run's :mod:`llirl.report.continual` metrics over
seeds (mean and standard error).

A row is a :class:`~llirl.report.groups.RunGroup`, whose runs share one protocol (it refuses
others); every row names it (``num_periods``, ``iterations``, ``episodes``) with its number of
seeds ``n``, and LLIRL is compared only with rows of its own protocol.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.ticker import MaxNLocator

from llirl.report.continual import ContinualMetrics, continual_metrics
from llirl.report.groups import RunGroup
from llirl.report.paper import env_title, paper_return
from llirl.report.protocol import PROTOCOL_COLUMNS, protocol_cells
from llirl.report.runs import Run
from llirl.report.stats import standard_error

INSTALL_HINT = "pip install -e '.[stats]'"


@contextlib.contextmanager
def seeded(seed: int) -> Iterator[np.random.RandomState]:
    """A ``RandomState`` for rliable's ``random_state``, with NumPy's global generator seeded
    alike for the duration (rliable's stratified bootstrap draws its resampling indices from
    the global one) and restored afterwards."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch's notice that random_state will change name
            warnings.simplefilter("ignore", FutureWarning)
            yield np.random.RandomState(seed)
    finally:
        np.random.set_state(saved)


def rliable_available() -> bool:
    try:
        import rliable  # noqa: F401
    except ImportError:
        return False
    return True


def score_matrix(group: RunGroup) -> np.ndarray:
    """``[runs, periods]``: each run's per-period mean return over the periods all runs finished
    (runs of one protocol: the group has refused others)."""
    periods = min(run.num_periods for run in group.runs)
    return np.stack([run.returns[:periods].mean(axis=1) for run in group.runs])


@dataclass(frozen=True)
class Interval:
    point: float
    low: float
    high: float

    def text(self, digits: int = 2) -> str:
        return f"{self.point:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def aggregates(
    scores: dict[str, np.ndarray], *, reps: int, seed: int, confidence: float = 0.95
) -> dict[str, dict[str, Interval]]:
    """``{row: {"iqm": ..., "mean": ...}}`` with stratified bootstrap intervals (rliable)."""
    from rliable import library as rly
    from rliable import metrics

    def both(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    with seeded(seed) as random_state:
        points, intervals = rly.get_interval_estimates(
            scores, both, reps=reps, confidence_interval_size=confidence,
            random_state=random_state,
        )  # fmt: skip
    return {
        row: {
            name: Interval(
                float(points[row][i]), float(intervals[row][0, i]), float(intervals[row][1, i])
            )
            for i, name in enumerate(("iqm", "mean"))
        }
        for row in scores
    }


def improvement(
    x: np.ndarray, y: np.ndarray, *, reps: int, seed: int, confidence: float = 0.95
) -> Interval:
    """P(X > Y): the probability that a run of ``x`` beats one of ``y`` on a period (rliable's
    ``probability_of_improvement``, with its bootstrap interval)."""
    from rliable import library as rly
    from rliable import metrics

    periods = min(x.shape[1], y.shape[1])
    pair = {"pair": (x[:, :periods], y[:, :periods])}
    with seeded(seed) as random_state:
        points, intervals = rly.get_interval_estimates(
            pair, metrics.probability_of_improvement, reps=reps,
            confidence_interval_size=confidence, random_state=random_state,
        )  # fmt: skip
    low, high = np.asarray(intervals["pair"], dtype=np.float64).reshape(2)
    return Interval(float(np.asarray(points["pair"]).reshape(())), float(low), float(high))


def profiles(scores: dict[str, np.ndarray], taus: np.ndarray) -> dict[str, np.ndarray]:
    """``{row: fraction of (run, period) scores > tau, for each tau}`` (rliable)."""
    from rliable import library as rly

    result, _ = rly.create_performance_profile(scores, taus)
    return {row: np.asarray(values) for row, values in result.items()}


def run_metrics(run: Run) -> ContinualMetrics:
    """The continual metrics of one run from its files."""
    info = run.eval_info or {}
    return continual_metrics(
        run.returns,
        labels=run.labels,
        assignments=run.summary.get("assignments"),
        evals=run.evals,
        probe_columns=info.get("probe_columns", ()),
        reference=info.get("reference"),
    )


def _mean_se(values: Sequence[float | None]) -> str:
    kept = [v for v in values if v is not None and math.isfinite(v)]
    if not kept:
        return "—"
    if len(kept) == 1:
        return f"{kept[0]:.2f}"
    return f"{np.mean(kept):.2f} ± {standard_error(np.asarray(kept)):.2f}"


CONTINUAL_COLUMNS = ("forgetting", "backward", "forward", "revisit gain", "ARI", "NMI", "purity",
                     "clusters / tasks")  # fmt: skip
#: The columns that name a row of ``multiseed`` and ``continual``: in the CSV files the
#: protocol's own columns, in the Markdown tables one ``protocol`` column.
ROW_COLUMNS: tuple[str, ...] = ("env", "method", *PROTOCOL_COLUMNS, "seeds")
ROW_MARKDOWN_COLUMNS: tuple[str, ...] = ("env", "method", "protocol", "n")


def row_names(group: RunGroup) -> dict[str, Any]:
    """What names a row: env, method label, protocol (its columns and its short form), ``n``
    and the seeds."""
    return {
        "env": group.env,
        "method": group.label,
        **protocol_cells(group.protocol, group.n),
        "protocol": group.protocol.short(),
        "seeds": ";".join(map(str, group.seeds)),
    }


def continual_row(group: RunGroup) -> dict[str, Any]:
    """The continual metrics of a row: mean ± standard error over its seeds."""
    metrics = [run_metrics(run) for run in group.runs]
    clusters = [m.clusters for m in metrics if m.clusters is not None]
    return {
        **row_names(group),
        "forgetting": _mean_se([m.forgetting for m in metrics]),
        "backward": _mean_se([m.backward_transfer for m in metrics]),
        "forward": _mean_se([m.forward_transfer for m in metrics]),
        "revisit gain": _mean_se([m.revisit_gain for m in metrics]),
        "ARI": _mean_se([c.ari for c in clusters]),
        "NMI": _mean_se([c.nmi for c in clusters]),
        "purity": _mean_se([c.purity for c in clusters]),
        "clusters / tasks": " ".join(f"{c.num_clusters}/{c.num_tasks}" for c in clusters) or "—",
    }


def _suffix(group: RunGroup) -> str:
    """The settings part of a row's label (``" (x=1)"`` of ``"ca (x=1)"``)."""
    return group.label[len(group.method) :] if group.label.startswith(group.method) else ""


def _reference_row(group: RunGroup, rows: Sequence[RunGroup], reference: str) -> str | None:
    """The label of the reference row to compare ``group`` with: the same other settings
    (``"llirl (x=1)"`` for ``"ca (x=1)"``) and the same protocol, or ``None``."""
    label = reference + _suffix(group)
    match = [g for g in rows if g.label == label and g.protocol == group.protocol]
    return label if match and label != group.label else None


def multiseed_rows(
    groups: Sequence[RunGroup], *, reps: int, seed: int, confidence: float, reference: str
) -> list[dict[str, Any]]:
    """One row per method, env and protocol with at least two seeds: IQM and mean with
    intervals, ``P(reference > row)`` against the reference row with the same other settings
    and protocol, and the paper's number (rows that differ from the defaults in other settings
    have none)."""
    rows: list[dict[str, Any]] = []
    for env in dict.fromkeys(g.env for g in groups):
        multi = [g for g in groups if g.env == env and len(g.runs) >= 2]
        if not multi:
            continue
        scores = {g.label: score_matrix(g) for g in multi}
        stats = aggregates(scores, reps=reps, seed=seed, confidence=confidence)
        for g in multi:
            ref = _reference_row(g, multi, reference)
            p_better = "—"
            if ref is not None:
                p = improvement(scores[ref], scores[g.label], reps=reps, seed=seed,
                                confidence=confidence)  # fmt: skip
                p_better = p.text()
            paper = None if _suffix(g) else paper_return(g.method, env)  # rows of other settings
            rows.append({
                **row_names(g),
                "IQM [95% CI]": stats[g.label]["iqm"].text(),
                "mean [95% CI]": stats[g.label]["mean"].text(),
                f"P({reference} > row)": p_better,
                "paper": "—" if paper is None else f"{paper:.2f}",
            })  # fmt: skip
    return rows


__all__ = [
    "CONTINUAL_COLUMNS",
    "INSTALL_HINT",
    "ROW_COLUMNS",
    "ROW_MARKDOWN_COLUMNS",
    "Interval",
    "aggregates",
    "continual_row",
    "improvement",
    "multiseed_rows",
    "profiles",
    "rliable_available",
    "row_names",
    "run_metrics",
    "score_matrix",
]


def profile_figure(scores: dict[str, np.ndarray], colors: dict[str, Any], env: str) -> Any:
    """Performance profiles of one env's rows: fraction of (run, period) scores above tau."""
    from llirl.report.figures import legend_height, long_labels, new_figure, wrapped

    values = np.concatenate([s.ravel() for s in scores.values()])
    taus = np.linspace(values.min(), values.max(), 101)
    fractions = profiles(scores, taus)
    # the methods' names fit inside the axes; a sweep's long labels go beside them, wrapped
    outside = long_labels(fractions)
    names = {row: wrapped(row) for row in fractions}
    fig = new_figure(height=legend_height(names.values()) if outside else 3.6)
    ax = fig.add_subplot()
    for row, frac in fractions.items():
        ax.plot(taus, frac, label=names[row], color=colors.get(row))
    ax.set_xlabel("return of a period (mean over its iterations)")
    ax.set_ylabel("fraction of (run, period) pairs above")
    ax.set_title(f"{env_title(env)}: performance profiles", fontsize=9, wrap=outside)
    if outside:
        fig.legend(loc="outside right upper")
    else:
        ax.legend()
    return fig


def eval_heatmap(group: RunGroup) -> Any | None:
    """``eval.npy`` averaged over the row's seeds: return on task j (columns) after evaluated
    period i (rows); probe tasks right of the dashed line."""
    from llirl.report.figures import new_figure

    evals = [r.evals for r in group.runs if r.evals is not None and r.evals.size]
    if not evals:
        return None
    shape = min(e.shape[0] for e in evals), min(e.shape[1] for e in evals)
    stack = np.stack([e[: shape[0], : shape[1]] for e in evals])
    finite = np.isfinite(stack)
    mean = np.where(finite.any(0), np.nansum(stack, 0) / np.maximum(finite.sum(0), 1), np.nan)
    info = next(r.eval_info for r in group.runs if r.evals is not None) or {}
    fig = new_figure(width=6.5, height=3.0)
    ax = fig.add_subplot()
    # tasks and periods both counted from 1, as the run files count them
    extent = (0.5, shape[1] + 0.5, shape[0] - 0.5, -0.5)
    image = ax.imshow(mean, aspect="auto", interpolation="nearest", cmap="viridis", extent=extent)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))
    probes = [c for c in info.get("probe_columns", []) if c < shape[1]]
    if probes:
        ax.axvline(min(probes) + 0.5, color="white", linestyle="--")
    periods = info.get("periods", list(range(1, shape[0] + 1)))[: shape[0]]
    ax.set_yticks(range(shape[0]), [str(p) for p in periods])
    ax.set_xlabel("task (order of first visit; probe tasks after the dashed line)")
    ax.set_ylabel("after period")
    ax.set_title(
        f"{env_title(group.env)}, {group.label}\nstart-of-period return, mean of {len(evals)} "
        f"seed{'s' if len(evals) > 1 else ''}",
        fontsize=9,
        wrap=True,
    )
    fig.colorbar(image, ax=ax, label="return")
    return fig
