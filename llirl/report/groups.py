"""Grouping runs into table rows: one method (or variant of it) on one environment, over seeds.

Runs of one method that differ in a setting (``method.zeta``, ``train.iterations``, ...) are
different experiments, not seeds of one, so they get different rows, each labelled by the
settings in which it differs (``llirl (zeta=0.5)``). The settings come from each run's
``config.yaml``, plus the sizes ``summary.json`` records, so that runs without a saved
configuration still separate by T and iterations. A row is keyed by its protocol too
(:mod:`llirl.report.protocol`), and a group refuses, when it is made, runs of different
protocols: no statistic of the report can pool them.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from llirl.report.paper import env_sort_key, method_sort_key
from llirl.report.protocol import PROTOCOL_SETTINGS, Protocol, pooled_protocol, run_protocol
from llirl.report.runs import Run
from llirl.rundir import (
    ADDED_SETTINGS,
    RESUME_FREE_KEYS,
    added_value,
    canonical_setting,
    flat_settings,
    moved_settings,
    predates,
)

log = logging.getLogger(__name__)

#: Settings that do not change what a run computes (those a run may change on resume, and the
#: rest below), or that name the method or the environment, which the row and column already
#: say; a key matches itself and everything below it.
IGNORED_SETTINGS: tuple[str, ...] = (
    *RESUME_FREE_KEYS, "seed", "device", "threads", "logger", "env", "hydra", "method.name",
    "method._target_", "method.pretrain_cache", "method.pretrain_cache_dir",
)  # fmt: skip

#: Sizes taken from ``summary.json``, which records what the run did even when ``config.yaml``
#: says ``null`` (T from a tasks file) or is absent: the protocol's.
SUMMARY_SETTINGS: dict[str, str] = PROTOCOL_SETTINGS

#: How the protocol's settings read in a row's label (``ca (T=10, iterations=10)``): short, so
#: that labels fit a figure's legend, and T as the paper writes it.
PROTOCOL_LABELS: dict[str, str] = {
    "schedule.num_periods": "T",
    "train.iterations": "iterations",
    "train.episodes": "episodes",
}


@dataclass(frozen=True)
class RunGroup:
    """The runs of one row and column: one method variant on one environment and protocol,
    sorted by seed.

    Args:
        label: the row's name (the method, plus the settings it differs in).
        method: ``method.name`` of the runs.
        env: the environment's name.
        runs: the runs, one per seed.

    Raises:
        ProtocolMismatch: the runs were made with different protocols (every statistic of the
            report pools a group's runs, so a group is the place to refuse them).
    """

    label: str
    method: str
    env: str
    runs: tuple[Run, ...]
    #: the protocol all the runs share
    protocol: Protocol = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "protocol", pooled_protocol(self.runs))

    @property
    def seeds(self) -> list[int]:
        return [r.seed for r in self.runs]

    @property
    def n(self) -> int:
        """The number of runs (seeds) the row pools."""
        return len(self.runs)


def _ignored(key: str) -> bool:
    return any(key == k or key.startswith(k + ".") for k in IGNORED_SETTINGS)


#: ``method.mixture.resolution_clusters``'s default (conf/method/mixture/conjugate.yaml; a test
#: holds the two equal): past it a run's resolution grows, so a run of at most this many clusters
#: made before the setting existed computed as the default does.
RESOLUTION_CLUSTERS = 3

#: ``method.mixture.distance``'s default (the same config; a test holds the two equal).
DISTANCE = "shared"

#: ``method.mixture.target_spread``'s default (the same config; a test holds the two equal).
TARGET_SPREAD = "auto"

#: Settings a run without a resolution (``method.mixture.resolution: 0``, the exact evidence)
#: never reads: such runs compute alike whatever their values, and pool as the default's.
IDLE_WITHOUT_RESOLUTION: dict[str, Any] = {
    "method.mixture.distance": DISTANCE,
    "method.mixture.resolution_clusters": RESOLUTION_CLUSTERS,
    "method.mixture.target_spread": TARGET_SPREAD,
}


def _at_most(limit: int, count: int | None, beyond: Any) -> Any:
    return limit if count is not None and count <= limit else beyond


#: Settings added after runs were made, with the value such a run computed as: the new
#: setting's default where the run stayed within it (a run of at most 64 clusters judged every
#: cluster exactly, as ``candidates: 64`` does; one of at most 50 periods evaluated every task, as
#: ``eval.tasks: 50`` does), else the value of the earlier behaviour. A run without the key then
#: pools with this release's runs of the same settings instead of making a row of its own.
BACKFILLED_SETTINGS: dict[str, Callable[[Run], Any]] = {
    "method.start_margin": lambda run: ADDED_SETTINGS["method.start_margin"],
    "method.start_cluster_margin": lambda run: ADDED_SETTINGS["method.start_cluster_margin"],
    "method.mixture.candidates": lambda run: _at_most(
        64, run.summary.get("num_clusters"), ADDED_SETTINGS["method.mixture.candidates"]
    ),
    "eval.tasks": lambda run: _at_most(
        50, run.summary.get("num_periods"), ADDED_SETTINGS["eval.tasks"]
    ),
    # the resolution grows only past the default's clusters: a run with no more computed alike
    "method.mixture.resolution_clusters": lambda run: _at_most(
        RESOLUTION_CLUSTERS,
        run.summary.get("num_clusters"),
        ADDED_SETTINGS["method.mixture.resolution_clusters"],
    ),
    # (without a resolution no distance is read: IDLE_WITHOUT_RESOLUTION then pools the run)
    "method.mixture.distance": lambda run: ADDED_SETTINGS["method.mixture.distance"],
    # navigation says nothing of how far apart its tasks lie: there "auto" is null
    "method.mixture.target_spread": lambda run: added_value(
        "method.mixture.target_spread", flat_settings(run.config or {})
    ),
}


def run_settings(run: Run) -> dict[str, Any]:
    """The settings that make a run the experiment it is, as dotted keys."""
    flat = moved_settings(flat_settings(run.config or {}))
    for key, value in BACKFILLED_SETTINGS.items():
        if predates(flat, key):
            flat[key] = value(run)
    if flat.get("method.mixture.resolution") == 0:
        flat.update({k: v for k, v in IDLE_WITHOUT_RESOLUTION.items() if k in flat})
    settings = {k: canonical_setting(k, v, flat) for k, v in flat.items() if not _ignored(k)}
    for key, summary_key in SUMMARY_SETTINGS.items():
        if summary_key in run.summary:
            settings[key] = run.summary[summary_key]
    return settings


def _hashable(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def _varying_keys(runs: Sequence[Run]) -> list[str]:
    """Keys whose value differs between runs of one method on one same environment.

    A key that is constant within every environment (a longer schedule on locomotion than on
    navigation) names no variant, so it does not split rows. A key a run lacks reads as ``null``.
    """
    settings = pd.DataFrame(
        [{k: _hashable(v) for k, v in run_settings(run).items()} for run in runs], dtype=object
    ).fillna(_hashable(None))
    varying = settings.groupby([run.env for run in runs]).nunique().gt(1).any()
    return sorted(varying.index[varying], key=_label_order)


def _label_order(key: str) -> tuple[int, str]:
    """The method's settings first (alphabetically), then the protocol's, in its own order."""
    protocol = list(PROTOCOL_LABELS)
    return (1 + protocol.index(key), "") if key in protocol else (0, key)


def _format_value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return "[" + ",".join(_format_value(v) for v in value) + "]"
    return "null" if value is None else str(value)


def _short_key(key: str) -> str:
    return PROTOCOL_LABELS.get(key, key.removeprefix("method."))


def config_name(run: Run) -> str:
    """The name of the method config a run was made with (``method.name`` of its
    ``config.yaml``: ``llirl_trunk``, a variant of ``llirl``), else its method's."""
    method = (run.config or {}).get("method")
    name = method.get("name") if isinstance(method, dict) else None
    return str(name) if name else run.method


def variant_label(run: Run, keys: Sequence[str]) -> str:
    """``config (key=value, ...)`` over ``keys``, or the config's name when there are none: a
    method's variant config (``method=llirl_trunk``) is a row named after it, not after the
    dozen settings in which it differs from the method's defaults."""
    name = config_name(run)
    if not keys:
        return name
    settings = run_settings(run)
    parts = [f"{_short_key(k)}={_format_value(settings.get(k))}" for k in keys]
    return f"{name} ({', '.join(parts)})"


def group_runs(runs: Iterable[Run]) -> list[RunGroup]:
    """Groups runs into rows (method variants) and columns (environments).

    Returns:
        The groups, ordered by environment then method as the paper's tables are.
    """
    by_method: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for run in runs:
        by_method[(run.method, config_name(run))].append(run)
    # The protocol is part of the key: runs of different protocols are never one row. (Within
    # an environment they differ in a setting, so their labels differ too.)
    cells: dict[tuple[str, str, str, Protocol], list[Run]] = defaultdict(list)
    for (method, _), method_runs in by_method.items():
        keys = _varying_keys(method_runs)
        for run in method_runs:
            cells[(run.env, method, variant_label(run, keys), run_protocol(run))].append(run)
    groups = []
    for (env, method, label, _), cell in cells.items():
        cell.sort(key=lambda r: (r.seed, str(r.path)))
        seeds = [r.seed for r in cell]
        if len(set(seeds)) < len(seeds):
            log.warning("%s on %s has several runs with the same seed: %s", label, env, seeds)
        groups.append(RunGroup(label=label, method=method, env=env, runs=tuple(cell)))
    groups.sort(key=lambda g: (env_sort_key(g.env), method_sort_key(g.method), g.label,
                               g.protocol.sort_key()))  # fmt: skip
    return groups


def ordered_labels(groups: Iterable[RunGroup]) -> list[str]:
    """Row labels in the paper's method order, each once."""
    seen: dict[str, tuple[tuple[int, str], str]] = {}
    for g in groups:
        seen.setdefault(g.label, (method_sort_key(g.method), g.label))
    return sorted(seen, key=lambda label: seen[label])


#: The longest :func:`slug`: file names stay well under the 255 bytes file systems allow,
#: with a prefix and a suffix around it.
MAX_SLUG = 96


def slug(text: str) -> str:
    """A file-name-safe form of a label or an environment name (letters, digits, ``.``, ``-``
    and ``_``: ``llirl (zeta=0.5)`` is ``llirl_zeta-0.5``, no ``=`` or ``,`` that a shell or a
    LaTeX include would trip on); a long one (a row that differs in many settings) is cut and
    ends in a hash of the whole text, so it stays unique."""
    out = re.sub(r"[^A-Za-z0-9.-]+", "_", text.replace("=", "-")).strip("_")
    if len(out) <= MAX_SLUG:
        return out
    digest = hashlib.sha1(text.encode()).hexdigest()[:10]
    return f"{out[: MAX_SLUG - 11].rstrip('_')}_{digest}"


def run_names(groups: Iterable[RunGroup]) -> dict[str, tuple[RunGroup, Run]]:
    """A unique, readable file-name stem for every run, ``<label>_<env leaf>_s<seed>``, with
    the run and its group."""
    names: dict[str, tuple[RunGroup, Run]] = {}
    for group in groups:
        for run in group.runs:
            base = slug(f"{group.label}_{group.env.rsplit('/', 1)[-1]}_s{run.seed}")
            name, n = base, 2
            while name in names:
                name, n = f"{base}_{n}", n + 1
            names[name] = (group, run)
    return names
