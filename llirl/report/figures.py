"""The report's figures: learning curves, per-period returns, jumpstart, time to threshold and
LLIRL's cluster maps (the paper's Figs. 4, 6, 8 and 9).

Figures are drawn on a bare :class:`~matplotlib.figure.Figure` with the Agg canvas, never through
``pyplot``, so the report neither needs a display nor touches global plotting state. Files are
written so that the same data give the same bytes: no dates or version strings in the metadata
and a fixed salt for the ids SVG elements get, which keeps committed figures free of diff noise.
"""

from __future__ import annotations

import functools
import textwrap
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from llirl.report.paper import env_title
from llirl.report.stats import Band, Estimate

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

#: Metadata written into each format: everything that would change between invocations (the
#: date) or between installations (the matplotlib version) is left out.
METADATA: dict[str, dict[str, Any]] = {
    "png": {"Date": None, "Software": None},
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "Creator": None, "Producer": None},
}

#: Style settings for every figure; ``svg.hashsalt`` fixes the ids of SVG elements.
RC: dict[RcKeyType, Any] = {
    "svg.hashsalt": "llirl-report",
    "svg.fonttype": "path",
    "font.size": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "legend.fontsize": 8,
    "legend.frameon": False,
}

#: Environments whose task vector is a goal position ``[x, y]``: the cluster maps plot them.
CLUSTER_MAP_ENVS: tuple[str, ...] = ("navigation/goal",)

_MARKERS = ("o", "s", "^", "D", "v", "P")

#: Row labels longer than this (a sweep's settings, ``llirl (mixture.resolution=0.8,
#: mixture.resolution_clusters=0)``) are wrapped into lines of :data:`LABEL_WIDTH` characters
#: wherever a figure names a row, and bar charts lay such rows out horizontally, so that a
#: legend or the tick labels never squeeze the axes out of the figure. Shorter labels (the
#: methods' names) are drawn as they are.
SHORT_LABEL = 16
LABEL_WIDTH = 32

P = ParamSpec("P")


def new_figure(width: float = 6.5, height: float = 3.6) -> Figure:
    """A figure on an Agg canvas, sized in inches."""
    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, stem: Path, formats: Sequence[str]) -> list[Path]:
    """Writes ``fig`` as ``stem.<format>`` for each format; returns the paths written."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    with mpl.rc_context(RC):
        for fmt in formats:
            path = stem.with_name(f"{stem.name}.{fmt}")
            fig.savefig(path, format=fmt, metadata=METADATA.get(fmt, {}))
            paths.append(path)
    return paths


def wrapped(label: str, width: int = LABEL_WIDTH) -> str:
    """``label`` in lines of at most ``width`` characters, broken between words only (a
    setting ``key=value`` is never cut); a label that fits is returned as it is."""
    if len(label) <= width:
        return label
    return "\n".join(textwrap.wrap(label, width, break_long_words=False, break_on_hyphens=False))


def long_labels(labels: Iterable[str]) -> bool:
    """Whether any of ``labels`` is longer than :data:`SHORT_LABEL`."""
    return any(len(label) > SHORT_LABEL for label in labels)


def legend_height(names: Iterable[str], height: float = 3.6) -> float:
    """A figure height that holds a legend of ``names`` (as drawn, wrapped) beside its axes."""
    lines = sum(name.count("\n") + 1 for name in names)
    return max(height, 0.17 * lines + 0.6)


def _colors(name: str, n: int) -> list[Any]:
    """The ``n`` colours of a qualitative colormap, in order."""
    cmap = mpl.colormaps[name]
    return [cmap(i) for i in range(n)]


def method_colors(labels: Sequence[str]) -> dict[str, Any]:
    """One colour per row label, the same in every figure of a report."""
    palette = _colors("tab10", 10)
    return {label: palette[i % len(palette)] for i, label in enumerate(labels)}


def _styled(draw: Callable[P, Figure]) -> Callable[P, Figure]:
    """Draws under the report's style: artists take fonts and grids from it when created."""

    @functools.wraps(draw)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> Figure:
        with mpl.rc_context(RC):
            return draw(*args, **kwargs)

    return wrapper


@_styled
def curves_figure(
    env: str, bands: Mapping[str, Band], colors: Mapping[str, Any], confidence: float
) -> Figure:
    """Learning curves: return at each iteration of a period, mean over periods (and seeds)."""
    names = hidden_labels({label: band.mean for label, band in bands.items()})
    fig = new_figure(height=legend_height(names.values()))
    ax = fig.add_subplot()
    for label, band in bands.items():
        x = np.arange(1, band.mean.shape[0] + 1)
        ax.fill_between(x, band.low, band.high, color=colors[label], alpha=0.2, linewidth=0)
        ax.plot(x, band.mean, color=colors[label], label=names[label], linewidth=1.4)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))
    ax.set_xlabel("iteration within the period")
    ax.set_ylabel("return")
    ax.set_title(
        f"{env_title(env)}: mean over periods, {confidence:.0%} bootstrap band",
        fontsize=9,
        wrap=True,
    )
    fig.legend(loc="outside right upper")
    return fig


@_styled
def periods_figure(
    env: str,
    curves: Mapping[str, tuple[np.ndarray, Band | None]],
    colors: Mapping[str, Any],
    confidence: float,
) -> Figure:
    """Mean return of each period, in the order the periods came (band: over seeds, if any)."""
    names = hidden_labels({label: mean for label, (mean, _) in curves.items()})
    fig = new_figure(height=legend_height(names.values()))
    ax = fig.add_subplot()
    banded = False
    for label, (mean, band) in curves.items():
        x = np.arange(1, mean.shape[0] + 1)
        if band is not None:
            ax.fill_between(x, band.low, band.high, color=colors[label], alpha=0.2, linewidth=0)
            banded = True
        ax.plot(x, mean, color=colors[label], label=names[label], linewidth=1.2, marker=".",
                markersize=3)  # fmt: skip
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))
    ax.set_xlabel("period")
    ax.set_ylabel("mean return of the period")
    note = f", {confidence:.0%} bootstrap band over seeds" if banded else ""
    ax.set_title(f"{env_title(env)}: return per period{note}", fontsize=9, wrap=True)
    fig.legend(loc="outside right upper")
    return fig


def hidden_labels(lines: Mapping[str, np.ndarray]) -> dict[str, str]:
    """Legend labels that say when a line lies exactly under an earlier one (a short run in
    which two methods made the same choices draws one line where two are expected); long ones
    wrapped (:func:`wrapped`)."""
    names: dict[str, str] = {}
    for label, values in lines.items():
        same = [k for k in names if np.array_equal(lines[k], values, equal_nan=True)]
        names[label] = f"{label} (= {same[0]}, hidden under it)" if same else label
    return {label: wrapped(name) for label, name in names.items()}


def text_outside(fig: Figure) -> list[str]:
    """What of ``fig`` reaches beyond its edges, as a reader would see it cut: each axes (its
    title, labels and the tick labels it draws), legend and the figure's title that does, named
    by its text. Draws the figure to measure them."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    fig.draw(renderer)
    box = fig.bbox.padded(1)
    parts: list[tuple[str, Any]] = [(ax.get_title() or "an axes", ax) for ax in fig.axes]
    parts += [("legend", legend) for legend in fig.legends]
    parts += [(text.get_text(), text) for text in fig.texts]  # the suptitle among them
    cut = []
    for name, artist in parts:
        extent = artist.get_tightbbox(renderer) if hasattr(artist, "get_tightbbox") else None
        extent = extent if extent is not None else artist.get_window_extent(renderer)
        if extent.x0 < box.x0 or extent.x1 > box.x1 or extent.y0 < box.y0 or extent.y1 > box.y1:
            cut.append(name)
    return cut


def _bar_figure(labels: Sequence[str]) -> Figure:
    """A figure sized for one bar per label: columns for short labels, rows for long ones."""
    if long_labels(labels):
        lines = sum(wrapped(label).count("\n") + 1 for label in labels)
        return new_figure(width=6.5, height=max(2.4, 0.2 * lines + 0.25 * len(labels) + 1.0))
    return new_figure(width=max(3.5, 0.8 * len(labels) + 1.5))


def _bars(
    ax: Axes,
    values: Mapping[str, Estimate],
    colors: Mapping[str, Any],
    quantity: str,
    ceiling: float | None = None,
) -> None:
    """One bar per row, ± its standard error, on the axis named ``quantity``; a dotted line at
    ``ceiling`` (the axis then ends just past it). Rows with long labels (:data:`SHORT_LABEL`)
    become horizontal bars, their labels wrapped, first row on top."""
    labels = list(values)
    at = np.arange(len(labels))
    heights = [values[k].value for k in labels]
    errors = [values[k].se for k in labels]
    color = [colors[k] for k in labels]
    horizontal = long_labels(labels)
    if horizontal:
        ax.barh(at, heights, xerr=errors, color=color, capsize=3, height=0.6)
        ax.set_yticks(at, [wrapped(k) for k in labels])
        ax.invert_yaxis()
    else:
        ax.bar(at, heights, yerr=errors, color=color, capsize=3, width=0.6)
        ax.set_xticks(at, labels, rotation=20, ha="right")
    # the axis of the values: x for horizontal bars, y for upright ones
    ax.grid(axis="y" if horizontal else "x", visible=False)
    (ax.set_xlabel if horizontal else ax.set_ylabel)(quantity)
    if ceiling is not None:
        (ax.set_xlim if horizontal else ax.set_ylim)(0, ceiling * 1.05)
        (ax.axvline if horizontal else ax.axhline)(ceiling, color="0.5", linestyle=":", linewidth=1)
        values_axis = ax.xaxis if horizontal else ax.yaxis
        values_axis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))


@_styled
def jumpstart_figure(
    env: str, jumpstart: Mapping[str, Estimate], colors: Mapping[str, Any]
) -> Figure:
    """Jumpstart (return of a period's first iteration) per method, ± one standard error."""
    fig = _bar_figure(list(jumpstart))
    ax = fig.add_subplot()
    _bars(ax, jumpstart, colors, "return of the first iteration")
    ax.set_title(f"{env_title(env)}:\njumpstart (± s.e.)", fontsize=9)
    return fig


@_styled
def time_to_threshold_figure(
    env: str,
    times: Mapping[str, Estimate],
    colors: Mapping[str, Any],
    threshold: float,
    iterations: int,
) -> Figure:
    """Iterations until a period's return first reaches ``threshold``, ± one standard error."""
    fig = _bar_figure(list(times))
    ax = fig.add_subplot()
    _bars(ax, times, colors, "iterations to reach the threshold", ceiling=iterations)
    ax.set_title(
        f"{env_title(env)}: iterations to a return of {threshold:.2f}\n"
        f"(dotted: never reached, counted as {iterations})",
        fontsize=9,
    )
    return fig


def _cluster_style(cluster: int) -> tuple[Any, str]:
    """Colour and marker of a 1-based cluster id: 20 colours, then the next marker.

    tab20 comes in pairs of one hue; the first ten clusters take one of each pair so that
    they all differ in hue.
    """
    tab20 = _colors("tab20", 20)
    palette = tab20[0::2] + tab20[1::2]
    index = cluster - 1
    return palette[index % len(palette)], _MARKERS[(index // len(palette)) % len(_MARKERS)]


def _cluster_panel(ax: Axes, goals: np.ndarray, clusters: np.ndarray, period: int) -> None:
    seen = goals[:period], clusters[:period]
    for cluster in np.unique(seen[1]):
        color, marker = _cluster_style(int(cluster))
        at = seen[1] == cluster
        ax.scatter(seen[0][at, 0], seen[0][at, 1], color=color, marker=marker, s=18,
                   edgecolors="black", linewidths=0.3)  # fmt: skip
    ax.scatter([goals[period - 1, 0]], [goals[period - 1, 1]], s=90, facecolors="none",
               edgecolors="black", linewidths=0.8)  # fmt: skip
    ax.plot([0.0], [0.0], marker="+", color="black", markersize=8)
    ax.set_xlim(-0.55, 0.55)
    ax.set_ylim(-0.55, 0.55)
    ax.set_aspect("equal")
    ax.set_xlabel("goal x")
    ax.set_ylabel("goal y")
    ax.set_title(f"periods 1-{period}: L = {len(np.unique(seen[1]))}", fontsize=9)


@_styled
def cluster_map_figure(
    title: str, goals: np.ndarray, clusters: np.ndarray, periods: Sequence[int]
) -> Figure:
    """Goals of the periods seen so far, coloured by the cluster each period was assigned to.

    Args:
        title: what the figure shows (the run).
        goals: ``[T, 2]`` goal positions, one per period.
        clusters: ``[T]`` 1-based cluster ids.
        periods: draw one panel per period ``p``, with periods ``1..p``.
    """
    width = 2.6 * len(periods) + 1.4
    fig = new_figure(width=width, height=3.0)
    axes = fig.subplots(1, len(periods), squeeze=False)[0]
    for ax, period in zip(axes, periods, strict=True):
        _cluster_panel(ax, goals, clusters, period)
    handles = [
        Line2D([], [], linestyle="", marker=_cluster_style(c)[1], color=_cluster_style(c)[0],
               markeredgecolor="black", markeredgewidth=0.3, label=str(c))
        for c in sorted({int(c) for c in clusters[: max(periods)]})
    ]  # fmt: skip
    handles.append(Line2D([], [], linestyle="", marker="+", color="black", label="start"))
    fig.legend(handles=handles, loc="outside right center", title="cluster",
               ncols=1 + len(handles) // 12)  # fmt: skip
    # wrapped by hand: constrained layout places a suptitle by its unwrapped extent
    heading = f"{title}: goals coloured by cluster (circle: the panel's latest period)"
    fig.suptitle(wrapped(heading, int(width * 15)), fontsize=9)
    return fig
