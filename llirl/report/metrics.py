"""Per-row numbers of the report: returns, jumpstart, final return, clusters, time to threshold.

The returns are the ones each run recorded in ``summary.json`` (the paper's metrics), averaged
over seeds; the standard errors follow :mod:`llirl.report.stats`. ``returns.npy`` supplies what a
summary does not hold: the per-period spread of the first and last iterations, and the
iteration at which a period first reaches a threshold.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from llirl.errors import ConfigError
from llirl.report.groups import RunGroup
from llirl.report.stats import Estimate, across_seeds, iterations_to_threshold, standard_error

#: The method whose final return is the default threshold: where plain continual adaptation
#: ends a period is the level a lifelong method should reach sooner.
THRESHOLD_METHOD = "ca"


@dataclass(frozen=True)
class GroupStats:
    """The numbers of one row on one environment.

    Args:
        group: the runs.
        mean_return: mean over all iterations and periods.
        jumpstart: return of the first iteration of a period.
        final: return of the last iteration of a period.
        num_clusters: LLIRL's clusters at the end, per seed; ``None`` for a method without any.
    """

    group: RunGroup
    mean_return: Estimate
    jumpstart: Estimate
    final: Estimate
    num_clusters: list[int] | None


def _per_seed(group: RunGroup, key: str) -> list[float]:
    return [float(r.summary[key]) for r in group.runs]


def group_stats(group: RunGroup) -> GroupStats:
    """Aggregates one group's runs over seeds."""
    first = group.runs[0]
    counts = [r.summary.get("num_clusters") for r in group.runs]
    clusters = [int(c) for c in counts if c is not None]
    return GroupStats(
        group=group,
        mean_return=across_seeds(_per_seed(group, "mean_return"), first.summary["se_return"]),
        jumpstart=across_seeds(
            _per_seed(group, "jumpstart_return"), standard_error(first.returns[:, 0])
        ),
        final=across_seeds(_per_seed(group, "final_return"), standard_error(first.returns[:, -1])),
        num_clusters=clusters if len(clusters) == len(counts) else None,
    )


@dataclass(frozen=True)
class Threshold:
    """The return a period has to reach, and where the value comes from."""

    value: float
    source: str


def default_threshold(stats: Sequence[GroupStats]) -> Threshold:
    """The threshold of one environment when none is set.

    CA's final return (mean over its periods of the last iteration) when CA was run on the
    environment; otherwise the lowest final return of the methods reported, the level every
    method reaches by the end of a period on average.
    """
    ca = [s for s in stats if s.group.method == THRESHOLD_METHOD]
    if ca:
        best = next((s for s in ca if s.group.label == THRESHOLD_METHOD), ca[0])
        return Threshold(best.final.value, f"final return of {best.group.label}")
    lowest = min(stats, key=lambda s: s.final.value)
    return Threshold(lowest.final.value, f"lowest final return ({lowest.group.label})")


def resolve_threshold(
    setting: float | Mapping[str, float] | None, env: str, stats: Sequence[GroupStats]
) -> Threshold:
    """The threshold for ``env``: the setting's value (one for all, or this env's), else the
    default of :func:`default_threshold`."""
    if isinstance(setting, Mapping):
        if env in setting:
            return Threshold(float(setting[env]), "threshold setting")
        return default_threshold(stats)
    if setting is None:
        return default_threshold(stats)
    return Threshold(float(setting), "threshold setting")


def time_to_threshold(group: RunGroup, threshold: float) -> Estimate:
    """Mean over periods (and seeds) of the iterations until a period first reaches
    ``threshold``, a period that never does counting as the run's ``iterations``."""
    per_run = [iterations_to_threshold(r.returns, threshold).astype(np.float64) for r in group.runs]
    return across_seeds([float(p.mean()) for p in per_run], standard_error(per_run[0]))


@dataclass(frozen=True)
class EnvResults:
    """Everything the tables and figures show for one environment.

    Args:
        env: the environment's name.
        stats: one entry per row (method variant), in the paper's order.
        threshold: the time-to-threshold return used.
        time_to_threshold: iterations to reach it, by row label.
    """

    env: str
    stats: tuple[GroupStats, ...]
    threshold: Threshold
    time_to_threshold: dict[str, Estimate]

    def row(self, label: str) -> GroupStats | None:
        """The row named ``label``, or ``None`` if that method was not run here."""
        return next((s for s in self.stats if s.group.label == label), None)


def env_results(
    groups: Sequence[RunGroup], threshold: float | Mapping[str, float] | None
) -> list[EnvResults]:
    """The results of every environment, in the order the groups come in.

    Raises:
        ConfigError: ``threshold`` names an environment that no run has (a typo would
            otherwise fall back to the default unnoticed).
    """
    envs = list(dict.fromkeys(g.env for g in groups))
    if isinstance(threshold, Mapping):
        unknown = sorted(set(threshold) - set(envs))
        if unknown:
            raise ConfigError(
                "threshold",
                f"names {', '.join(unknown)}, which no run has; environments: {', '.join(envs)}",
            )
    results = []
    for env in envs:
        stats = tuple(group_stats(g) for g in groups if g.env == env)
        chosen = resolve_threshold(threshold, env, stats)
        times = {s.group.label: time_to_threshold(s.group, chosen.value) for s in stats}
        results.append(EnvResults(env, stats, chosen, times))
    return results
