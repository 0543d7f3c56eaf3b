"""The report's tables, as Markdown for reading and CSV for further analysis.

``table.md`` is laid out like the paper's Tables 2 and 4 (methods as rows, environments as
columns, the published number beside each cell) followed by jumpstart / final return and
time-to-threshold tables; ``table.csv`` holds the same numbers in long form, one line per method,
environment and protocol, so that it loads into any data-frame library without reshaping.
``clusters.md`` / ``clusters.csv`` correspond to the paper's Table 3.

Every row says how its runs were made: the CSV files carry ``num_periods``, ``iterations``,
``episodes`` and ``n`` (seeds) on every line. In the Markdown tables a row holds the cells of one
protocol; when a table's rows differ in protocol, a ``protocol`` column names each row's (a
method run with one protocol on one environment and another elsewhere is two rows), else one
caption line names the protocol of every cell.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from llirl.report.metrics import EnvResults, GroupStats
from llirl.report.paper import (
    AUTHOR_OUTPUTS,
    PAPER_PROTOCOLS,
    env_title,
    method_sort_key,
    paper_num_clusters,
    paper_return,
    paper_table_name,
)
from llirl.report.protocol import PROTOCOL_COLUMNS, SHORT_MEANING, Protocol, protocol_cells
from llirl.report.stats import Estimate

CITATION = "Wang, Chen and Dong (2021)"


def _pm(estimate: Estimate, digits: int = 2) -> str:
    return f"{estimate.value:.{digits}f} ± {estimate.se:.{digits}f}"


def markdown(frame: pd.DataFrame, left: int = 1) -> str:
    """``frame`` as a Markdown table; the first ``left`` columns (names) align left, numbers
    right. Cells are written as they are, unpadded (``DataFrame.to_markdown`` pads every cell to
    its column's width, so one changed number would rewrite the lines of a whole column)."""
    align = ["---"] * left + ["---:"] * (frame.shape[1] - left)
    lines = [list(map(str, frame.columns)), align, *frame.astype(str).to_numpy().tolist()]
    return "\n".join("| " + " | ".join(cells) + " |" for cells in lines)


def _all_stats(results: Sequence[EnvResults]) -> list[GroupStats]:
    return [s for r in results for s in r.stats]


def _protocols(results: Sequence[EnvResults]) -> list[Protocol]:
    return sorted({s.group.protocol for s in _all_stats(results)}, key=Protocol.sort_key)


def _protocol_note(results: Sequence[EnvResults]) -> str:
    """The caption that says how the runs of the tables below it were made."""
    protocols = _protocols(results)
    if len(protocols) == 1:
        return f"Protocol of every cell: {protocols[0].text()} per iteration."
    return (
        f"The runs differ in protocol ({SHORT_MEANING}): the `protocol` column says which each "
        "row's cells were made with; runs of different protocols are never pooled, so a method "
        "run with several is a row per protocol."
    )


def _seed_note(results: Sequence[EnvResults]) -> str:
    """Which seeds the cells hold, and so what the ± is taken over."""
    seed_sets = {tuple(s.group.seeds) for s in _all_stats(results)}
    if len(seed_sets) == 1:
        (seeds,) = seed_sets
        if len(seeds) == 1:
            return (
                f"Every cell is one run (seed {seeds[0]}): ± is the standard error over the "
                "run's T per-period means (`se_return` of `summary.json`)."
            )
        return (
            f"Every cell is the mean over seeds {', '.join(map(str, seeds))} of each run's "
            "number; ± is the standard error over those seeds."
        )
    return (
        "A cell of one run gives ± as the standard error over its T per-period means "
        "(`se_return`); a cell of several seeds (marked with their number, `n=`) gives the mean "
        "over seeds and ± the standard error over seeds."
    )


def _cell(estimate: Estimate, mark_seeds: bool, digits: int = 2) -> str:
    text = _pm(estimate, digits)
    if mark_seeds and estimate.over == "seeds":
        text += f" (n={estimate.n})"
    return text


def _varied_seeds(results: Sequence[EnvResults]) -> bool:
    return len({tuple(s.group.seeds) for s in _all_stats(results)}) > 1


#: A cell of a methods x environments table: its text for a row on an environment.
Cell = Callable[[EnvResults, GroupStats], str]
#: What orders the rows of a wide table (the paper's method order, then label and protocol) and
#: names them: a row never mixes protocols across its environments.
_ROW_INDEX = ("rank", "method_name", "method", "T", "iterations", "episodes", "protocol")


def _row_index(stats: GroupStats) -> dict[str, Any]:
    g = stats.group
    order = (*method_sort_key(g.method), g.label, *g.protocol.sort_key(), g.protocol.short())
    return dict(zip(_ROW_INDEX, order, strict=True))


def _wide_table(results: Sequence[EnvResults], columns: Sequence[tuple[str, Cell]]) -> str:
    """A methods x environments table with ``columns`` (heading, cell) under each environment,
    blank where a row's method was not run on an environment with the row's protocol; ``{env}``
    in a heading stands for the environment's title. With more than one protocol a ``protocol``
    column names each row's."""
    cells = pd.DataFrame([
        {**_row_index(s), "env": r.env, "heading": heading, "text": cell(r, s)}
        for r in results for s in r.stats for heading, cell in columns
    ])  # fmt: skip
    wide = cells.pivot_table("text", index=list(_ROW_INDEX), columns=["env", "heading"],
                             aggfunc="first")  # fmt: skip
    order = [(r.env, heading) for r in results for heading, _ in columns]
    wide = wide.reindex(columns=pd.MultiIndex.from_tuples(order)).fillna("")
    names = ["method", *(["protocol"] if len(_protocols(results)) > 1 else [])]
    headings = [heading.format(env=env_title(env)) for env, heading in order]
    body = pd.DataFrame(wide.to_numpy(), columns=headings)
    return markdown(pd.concat([wide.index.to_frame(index=False)[names], body], axis=1), len(names))


def _mean_return_table(results: Sequence[EnvResults]) -> str:
    mark = _varied_seeds(results)

    def paper(r: EnvResults, s: GroupStats) -> str:
        value = paper_return(s.group.method, r.env)
        if value is None:
            return ""
        same = s.group.protocol.values() == PAPER_PROTOCOLS.get(r.env)
        return f"{value:.2f}" if same else f"({value:.2f})"

    return _wide_table(
        results, [("{env}", lambda r, s: _cell(s.mean_return, mark)), ("paper", paper)]
    )


def _jumpstart_final_table(results: Sequence[EnvResults]) -> str:
    mark = _varied_seeds(results)
    return _wide_table(results, [("{env} jumpstart", lambda r, s: _cell(s.jumpstart, mark)),
                                 ("{env} final", lambda r, s: _cell(s.final, mark))])  # fmt: skip


def _time_table(results: Sequence[EnvResults]) -> str:
    mark = _varied_seeds(results)

    def time(r: EnvResults, s: GroupStats) -> str:
        return _cell(r.time_to_threshold[s.group.label], mark, digits=1)

    return _wide_table(results, [("{env}", time)])


def _paper_note(results: Sequence[EnvResults]) -> str:
    tables = sorted({t for r in results if (t := paper_table_name(r.env)) is not None})
    envs = ", ".join(f"{env_title(r.env)} = `{r.env}`" for r in results)
    text = f"Columns: {envs}."
    if tables:
        text += (
            f" paper: {' and '.join(tables)} of {CITATION}, the average return over all "
            "iterations of one run of T = 50 periods; in brackets beside a row of another "
            "protocol than the paper's (T = 50, m = 16; 100 iterations on navigation, 200 on "
            "Hopper, 500 on HalfCheetah and Ant), where it is not comparable."
        )
    for env, outputs in AUTHOR_OUTPUTS.items():
        if any(r.env == env for r in results):
            shipped = ", ".join(f"{m} {v:.1f}" for m, v in outputs.items())
            text += f" The authors' repository ships outputs for `{env}`; averaged: {shipped}."
    return text


def _identical_note(results: Sequence[EnvResults]) -> str:
    """Names the rows of one environment whose runs gave identical returns, run for run: in a
    figure their lines lie one on the other, and in a table their numbers are equal, which a
    reader would otherwise take for a slip."""
    notes = [
        f"{a.group.label} and {b.group.label} on {env_title(r.env)}"
        for r in results
        for a, b in itertools.combinations(r.stats, 2)
        if len(a.group.runs) == len(b.group.runs)
        and all(np.array_equal(x.returns, y.returns, equal_nan=True)
                for x, y in zip(a.group.runs, b.group.runs, strict=True))
    ]  # fmt: skip
    if not notes:
        return ""
    return (
        f"Identical returns, run for run (`returns.npy` equal): {'; '.join(notes)}. The methods "
        "made the same choices in every period (a short run of LLIRL in which every period opens "
        "a cluster and starts from the policy trained last is CA), so their lines coincide."
    )


def _threshold_note(results: Sequence[EnvResults]) -> str:
    parts = [f"`{r.env}` {r.threshold.value:.2f} ({r.threshold.source})" for r in results]
    iterations = sorted({run.iterations for s in _all_stats(results) for run in s.group.runs})
    return (
        "Mean over periods of the first iteration whose return reaches the threshold; a period "
        f"that never reaches it counts as the run's number of iterations "
        f"({', '.join(map(str, iterations))}). Thresholds: {'; '.join(parts)}."
    )


_RETURN_NOTE = "Mean undiscounted episode return over all iterations and periods (`mean_return`)."
_JUMPSTART_NOTE = (
    "Jumpstart: mean over periods of the first iteration's return (`jumpstart_return`); final: "
    "of the last iteration's (`final_return`). ± as above; for one run it is taken over the "
    "periods' first (last) iterations in `returns.npy`."
)


def results_markdown(results: Sequence[EnvResults]) -> str:
    """``table.md``: mean return beside the paper's, jumpstart and final, time to threshold."""
    sections = [
        _protocol_note(results),
        "## Mean return",
        _mean_return_table(results),
        f"{_RETURN_NOTE} {_seed_note(results)} {_paper_note(results)} "
        f"{_identical_note(results)}".rstrip(),
        "## Jumpstart and final return",
        _jumpstart_final_table(results),
        _JUMPSTART_NOTE,
        "## Iterations to reach the threshold",
        _time_table(results),
        _threshold_note(results),
    ]
    return "\n\n".join(sections) + "\n"


def _row_names(result: EnvResults, stats: GroupStats) -> dict[str, Any]:
    """The columns that name a CSV row: method variant, method, env, protocol, ``n``, seeds."""
    g = stats.group
    return {"method": g.label, "method_name": g.method, "env": result.env,
            **protocol_cells(g.protocol, g.n), "seeds": ";".join(map(str, g.seeds))}  # fmt: skip


def results_rows(results: Sequence[EnvResults]) -> list[dict[str, Any]]:
    """``table.csv``: one row per method variant, environment and protocol."""
    return [
        {
            **_row_names(r, s),
            "se_over": s.mean_return.over,
            "mean_return": s.mean_return.value,
            "se_return": s.mean_return.se,
            "jumpstart_return": s.jumpstart.value,
            "se_jumpstart_return": s.jumpstart.se,
            "final_return": s.final.value,
            "se_final_return": s.final.se,
            "threshold": r.threshold.value,
            "time_to_threshold": r.time_to_threshold[s.group.label].value,
            "se_time_to_threshold": r.time_to_threshold[s.group.label].se,
            "paper_return": paper_return(s.group.method, r.env),
            "paper_table": paper_table_name(r.env),
            "runs": ";".join(str(run.path) for run in s.group.runs),
        }
        for r in results
        for s in r.stats
    ]


def _cluster_stats(results: Sequence[EnvResults]) -> list[tuple[EnvResults, GroupStats, float]]:
    """Rows of the cluster table: methods with clusters, and CA as the one-cluster case."""
    rows = []
    for r in results:
        env_rows = []
        for s in r.stats:
            if s.num_clusters is not None:
                env_rows.append((r, s, sum(s.num_clusters) / len(s.num_clusters)))
            elif s.group.method == "ca":
                env_rows.append((r, s, 1.0))
        rows += sorted(env_rows, key=lambda row: (row[2], row[1].group.label))
    return rows


def _clusters_text(stats: GroupStats) -> str:
    counts = stats.num_clusters or [1]
    if len(counts) == 1:
        return str(counts[0])
    return f"{sum(counts) / len(counts):g} ({', '.join(map(str, counts))})"


def clusters_markdown(results: Sequence[EnvResults]) -> str:
    """``clusters.md``: the number of clusters each run ended with, and its mean return."""
    rows = pd.DataFrame(
        [[s.group.label, env_title(r.env), s.group.protocol.short(), str(s.group.n),
          ", ".join(map(str, s.group.seeds)), _clusters_text(s), _pm(s.mean_return),
          str(paper_num_clusters(r.env) or "")]
         for r, s, _ in _cluster_stats(results)],
        columns=["method", "environment", "protocol", "n", "seeds", "clusters L", "mean return",
                 "paper L"],
    )  # fmt: skip
    if rows.empty:
        return "## Clusters\n\nNo run with clusters (LLIRL) or CA in the report.\n"
    note = (
        f"protocol: {SHORT_MEANING}; n: the seeds of the row. "
        "Clusters L: `num_clusters` of `summary.json` at the end of the run (mean over seeds, "
        "then each seed's). CA keeps one policy throughout: the paper's L = 1 row of Table 3. "
        f"Mean return ± as in `table.md`. paper L: the clusters LLIRL found in {CITATION} "
        "(captions of Tables 2 and 4; Table 3 finds 4 to 6 clusters suffice on navigation)."
    )
    return "\n\n".join(["## Clusters", markdown(rows, left=3), note]) + "\n"


#: The columns of ``clusters.csv`` (written even when no row has clusters).
CLUSTERS_COLUMNS: tuple[str, ...] = (
    "method", "method_name", "env", *PROTOCOL_COLUMNS, "seeds", "num_clusters",
    "num_clusters_per_seed", "mean_return", "se_return", "se_over", "paper_num_clusters",
)  # fmt: skip


def clusters_rows(results: Sequence[EnvResults]) -> list[dict[str, Any]]:
    """``clusters.csv``: one row per method variant with clusters and environment."""
    return [
        {
            **_row_names(r, s),
            "num_clusters": mean,
            "num_clusters_per_seed": ";".join(map(str, s.num_clusters or [1])),
            "mean_return": s.mean_return.value,
            "se_return": s.mean_return.se,
            "se_over": s.mean_return.over,
            "paper_num_clusters": paper_num_clusters(r.env),
        }
        for r, s, mean in _cluster_stats(results)
    ]


def csv_text(rows: Sequence[dict[str, Any]], columns: Sequence[str] | None = None) -> str:
    """Rows as CSV text with ``\\n`` line ends, floats written in full (``repr``), a missing or
    ``None`` value as an empty field. ``object`` columns keep integers integers beside blanks."""
    frame = pd.DataFrame(list(rows), columns=None if columns is None else list(columns),
                         dtype=object)  # fmt: skip
    return str(frame.to_csv(index=False, lineterminator="\n"))


def write_text(path: Path, text: str) -> Path:
    """Writes ``text`` to ``path`` (UTF-8, ``\\n`` line ends) and returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8", newline="\n")
    return path
