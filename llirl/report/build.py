"""From run directories to a report directory: tables, curve data and figures.

All runs are read and checked first; only then is anything written, so bad input leaves ``out``
as it was. Every random draw (the bootstrap) comes from generators seeded by the ``seed``
setting, so a report is the same, byte for byte, each time it is built from the same runs.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from llirl.report import multiseed
from llirl.report.figures import (
    CLUSTER_MAP_ENVS,
    cluster_map_figure,
    curves_figure,
    jumpstart_figure,
    method_colors,
    periods_figure,
    save_figure,
    time_to_threshold_figure,
)
from llirl.report.groups import RunGroup, group_runs, ordered_labels, run_names, slug
from llirl.report.metrics import EnvResults, env_results
from llirl.report.paper import env_title
from llirl.report.runs import Run, load_runs
from llirl.report.settings import ReportSettings
from llirl.report.stats import Band, bootstrap_band, generator, seed_band
from llirl.report.tables import (
    CLUSTERS_COLUMNS,
    clusters_markdown,
    clusters_rows,
    csv_text,
    markdown,
    results_markdown,
    results_rows,
    write_text,
)

log = logging.getLogger(__name__)

#: Decimals of the curve files: far below the width of any band, and a tenth of the size.
CSV_DIGITS = 4

#: The list of the files a report wrote, kept in its directory, so that the next report into
#: the same directory removes what it no longer writes (a row that is gone, a label that
#: changed) and nothing else.
MANIFEST = "report_files.txt"
MANIFEST_HEADER = (
    "# The files the last report wrote here (names relative to this directory). The next "
    "report into this\n# directory removes those of them it does not write again; files not "
    "listed are never touched.\n"
)


@dataclass(frozen=True)
class Report:
    """What :func:`build_report` wrote.

    Args:
        out: the report directory.
        files: every file written, in the order written.
        table: the text of ``table.md``.
        clusters: the text of ``clusters.md``.
        num_runs: how many runs it covers.
        removed: files an earlier report into ``out`` wrote and this one did not, removed.
    """

    out: Path
    files: list[Path]
    table: str
    clusters: str
    num_runs: int
    removed: tuple[Path, ...] = ()


def iteration_bands(result: EnvResults, settings: ReportSettings) -> dict[str, Band]:
    """Per row: the mean learning curve over periods (and seeds) with its bootstrap band."""
    return {
        s.group.label: bootstrap_band(
            [run.returns for run in s.group.runs],
            generator(settings.seed, result.env, s.group.label, "iterations"),
            resamples=settings.bootstrap,
            confidence=settings.confidence,
        )
        for s in result.stats
    }


def period_curves(
    result: EnvResults, settings: ReportSettings
) -> dict[str, tuple[np.ndarray, Band | None]]:
    """Per row: the mean return of each period (over seeds), banded over seeds when several."""
    curves: dict[str, tuple[np.ndarray, Band | None]] = {}
    for s in result.stats:
        per_seed = [run.returns.mean(axis=1) for run in s.group.runs]
        band = seed_band(
            per_seed,
            generator(settings.seed, result.env, s.group.label, "periods"),
            resamples=settings.bootstrap,
            confidence=settings.confidence,
        )
        width = min(p.shape[0] for p in per_seed)
        mean = band.mean if band is not None else np.mean([p[:width] for p in per_seed], axis=0)
        curves[s.group.label] = (mean, band)
    return curves


def curves_rows(bands: Mapping[str, Band]) -> list[dict[str, Any]]:
    """``curves_<env>.csv``: the plotted learning curves, one row per method and iteration."""
    return [
        {"method": label, "iteration": i + 1, "mean": round(float(band.mean[i]), CSV_DIGITS),
         "low": round(float(band.low[i]), CSV_DIGITS),
         "high": round(float(band.high[i]), CSV_DIGITS)}
        for label, band in bands.items()
        for i in range(band.mean.shape[0])
    ]  # fmt: skip


def _env_figures(
    out: Path, result: EnvResults, settings: ReportSettings, colors: Mapping[str, Any]
) -> list[Path]:
    name = slug(result.env)
    bands = iteration_bands(result, settings)
    files = [write_text(out / f"curves_{name}.csv", csv_text(curves_rows(bands)))]
    figures = {
        "curves": curves_figure(result.env, bands, colors, settings.confidence),
        "periods": periods_figure(
            result.env, period_curves(result, settings), colors, settings.confidence
        ),
        "jumpstart": jumpstart_figure(
            result.env, {s.group.label: s.jumpstart for s in result.stats}, colors
        ),
        "time_to_threshold": time_to_threshold_figure(
            result.env,
            result.time_to_threshold,
            colors,
            result.threshold.value,
            max(run.iterations for s in result.stats for run in s.group.runs),
        ),
    }
    for kind, fig in figures.items():
        files += save_figure(fig, out / f"{kind}_{name}", settings.formats)
    return files


def _cluster_data(run: Run) -> tuple[np.ndarray, np.ndarray] | None:
    """The goals and 1-based cluster ids of a run's finished periods, if it has clusters."""
    assignments, tasks = run.summary.get("assignments"), run.summary.get("tasks")
    if assignments is None or tasks is None:
        return None
    goals = np.asarray(tasks, dtype=np.float64)
    clusters = np.asarray(assignments, dtype=np.int64)
    if goals.ndim != 2 or goals.shape[1] != 2 or clusters.ndim != 1:
        log.warning("no cluster map for %s: tasks are not [T, 2] goals", run.path)
        return None
    periods = min(goals.shape[0], clusters.shape[0], run.num_periods)
    return (goals[:periods], clusters[:periods]) if periods else None


def cluster_map_periods(requested: Sequence[int], num_periods: int) -> list[int]:
    """The panels of a cluster map: the requested periods, those beyond the run shown as its
    last period, each once."""
    return sorted({min(p, num_periods) for p in requested})


def _cluster_maps(out: Path, groups: Sequence[RunGroup], settings: ReportSettings) -> list[Path]:
    files: list[Path] = []
    for name, (group, run) in run_names(groups).items():
        data = _cluster_data(run) if run.env in CLUSTER_MAP_ENVS else None
        if data is None:
            continue
        goals, clusters = data
        fig = cluster_map_figure(
            f"{group.label} on {env_title(run.env)}, seed {run.seed}",
            goals,
            clusters,
            cluster_map_periods(settings.cluster_periods, goals.shape[0]),
        )
        files += save_figure(fig, out / f"clusters_map_{name}", settings.formats)
    return files


def _row_tables(
    out: Path, name: str, rows: Sequence[dict[str, Any]], stat_columns: Sequence[str]
) -> list[Path]:
    """``<name>.md`` and ``.csv`` of rows named by :func:`multiseed.row_names`: the Markdown
    with one ``protocol`` column, the CSV with the protocol's columns and ``n`` on every row."""
    md_columns = [*multiseed.ROW_MARKDOWN_COLUMNS, *stat_columns]
    csv_columns = [*multiseed.ROW_COLUMNS, *stat_columns]
    return [
        write_text(out / f"{name}.md", markdown(pd.DataFrame(rows, columns=md_columns), 3) + "\n"),
        write_text(out / f"{name}.csv", csv_text(rows, csv_columns)),
    ]


def _multiseed_files(
    out: Path, groups: Sequence[RunGroup], settings: ReportSettings, colors: dict[str, Any]
) -> list[Path]:
    """IQM and mean with intervals, P(LLIRL > baseline) and performance profiles of the rows
    with two or more seeds (or a note on what to install)."""
    if not multiseed.rliable_available():
        note = f"The multi-seed statistics need rliable: {multiseed.INSTALL_HINT}\n"
        return [write_text(out / "multiseed.md", note)]
    rows = multiseed.multiseed_rows(
        groups, reps=settings.bootstrap, seed=settings.seed, confidence=settings.confidence,
        reference="llirl",
    )  # fmt: skip
    named = {*multiseed.ROW_COLUMNS, *multiseed.ROW_MARKDOWN_COLUMNS}
    files = _row_tables(out, "multiseed", rows, [c for c in (rows[0] if rows else {})
                                                  if c not in named])  # fmt: skip
    for env in dict.fromkeys(g.env for g in groups):
        scores = {g.label: multiseed.score_matrix(g) for g in groups
                  if g.env == env and len(g.runs) >= 2}  # fmt: skip
        if scores:
            fig = multiseed.profile_figure(scores, colors, env)
            files += save_figure(fig, out / f"profiles_{slug(env)}", settings.formats)
    return files


def _multiseed(
    out: Path, groups: Sequence[RunGroup], settings: ReportSettings, colors: dict[str, Any]
) -> list[Path]:
    """Across seeds (rows with two or more): :func:`_multiseed_files`; and the continual
    metrics and evaluation heatmaps of every row with evaluations or task labels."""
    files: list[Path] = []
    if any(len(g.runs) >= 2 for g in groups):
        files += _multiseed_files(out, groups, settings, colors)
    continual = [g for g in groups if any(r.evals is not None or r.labels for r in g.runs)]
    if continual:
        rows = [multiseed.continual_row(g) for g in continual]
        files += _row_tables(out, "continual", rows, multiseed.CONTINUAL_COLUMNS)
        for g in continual:
            fig = multiseed.eval_heatmap(g)
            if fig is not None:
                stem = out / f"eval_{slug(g.env)}_{slug(g.label)}"
                files += save_figure(fig, stem, settings.formats)
    return files


def build_report(settings: ReportSettings) -> Report:
    """Reads the runs of ``settings.runs`` and writes the report into ``settings.out``.

    Raises:
        ConfigError: bad input (a missing directory, no run found, a malformed run file),
            raised before anything is written.
    """
    runs = load_runs(settings.runs, include_incomplete=settings.include_incomplete)
    groups = group_runs(runs)
    results = env_results(groups, settings.threshold)
    colors = method_colors(ordered_labels(groups))
    out = settings.out
    table, clusters = results_markdown(results), clusters_markdown(results)
    files = [
        write_text(out / "table.md", table),
        write_text(out / "table.csv", csv_text(results_rows(results))),
        write_text(out / "clusters.md", clusters),
        write_text(out / "clusters.csv", csv_text(clusters_rows(results), CLUSTERS_COLUMNS)),
    ]
    for result in results:
        files += _env_figures(out, result, settings, colors)
    files += _cluster_maps(out, groups, settings)
    files += _multiseed(out, groups, settings, colors)
    removed = _replace_manifest(out, files)
    files.append(out / MANIFEST)
    return Report(out=out, files=files, table=table, clusters=clusters, num_runs=len(runs),
                  removed=removed)  # fmt: skip


def _listed(out: Path) -> list[Path]:
    """The files the manifest in ``out`` names, those that lie inside ``out`` only (a hand-edited
    or planted line such as ``../x`` or an absolute path names nothing)."""
    try:
        lines = (out / MANIFEST).read_text(encoding="utf-8").splitlines()
    except (FileNotFoundError, UnicodeDecodeError):
        return []
    root = out.resolve()
    listed = []
    for line in lines:
        name = line.strip()
        if not name or name.startswith("#"):
            continue
        path = (out / name).resolve()
        if path.is_relative_to(root) and path != root and path.name != MANIFEST:
            listed.append(path)
    return listed


def _replace_manifest(out: Path, files: Sequence[Path]) -> tuple[Path, ...]:
    """Removes the files the previous report into ``out`` wrote and this one did not, then
    writes this report's manifest; returns the paths removed."""
    written = {path.resolve() for path in files}
    removed = []
    for path in _listed(out):
        if path not in written and path.is_file():
            path.unlink()
            removed.append(path)
    names = sorted(path.resolve().relative_to(out.resolve()).as_posix() for path in files)
    write_text(out / MANIFEST, MANIFEST_HEADER + "".join(f"{name}\n" for name in names))
    return tuple(removed)
