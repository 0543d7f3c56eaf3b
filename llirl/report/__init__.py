"""The report: tables and figures of the paper, built from run directories.

``python -m pipelines.report 'runs=[multirun/2026-12-12/10-00-00]' out=reports/nav`` reads every
run (``summary.json``, ``returns.npy``, ``config.yaml``) below the given directories and writes
``table.md``/``.csv`` (returns beside the paper's Tables 2 and 4), ``clusters.md``/``.csv``
(Table 3), learning curves with bootstrap bands, per-period returns, jumpstart and
time-to-threshold bars, and LLIRL's cluster maps. The same pieces work from Python:

    >>> from pathlib import Path
    >>> from llirl.report import ReportSettings, build_report
    >>> settings = ReportSettings(runs=(Path("multirun/x"),), out=Path("reports/x"))
    >>> settings.bootstrap
    1000

Modules: :mod:`~llirl.report.runs` (reading runs), :mod:`~llirl.report.protocol` (each run's
protocol: T, iterations, episodes; runs of different ones are never pooled),
:mod:`~llirl.report.groups` (rows and their labels), :mod:`~llirl.report.stats` (standard
errors, bootstrap), :mod:`~llirl.report.metrics` (per-row numbers), :mod:`~llirl.report.tables`,
:mod:`~llirl.report.figures`, :mod:`~llirl.report.paper` (the published numbers) and
:mod:`~llirl.report.build`.
"""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.report.build import Report, build_report
    from llirl.report.settings import FIGURE_FORMATS, ReportSettings

_EXPORTS = {
    "FIGURE_FORMATS": "llirl.report.settings",
    "Report": "llirl.report.build",
    "ReportSettings": "llirl.report.settings",
    "build_report": "llirl.report.build",
}
__all__ = [
    "FIGURE_FORMATS",
    "Report",
    "ReportSettings",
    "build_report",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
