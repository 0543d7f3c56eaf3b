"""The report's settings (``conf/report.yaml``), checked before any run is read.

Every problem raises :class:`~llirl.errors.ConfigError` naming the key as it is typed on the
command line, so ``python -m pipelines.report`` can stop with one line and write nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from llirl.errors import ConfigError

#: Figure formats the report can write byte for byte the same on every invocation.
FIGURE_FORMATS: tuple[str, ...] = ("png", "svg", "pdf")

#: Threshold: ``None`` (per environment, see :func:`llirl.report.stats.default_threshold`), one
#: return for every environment, or one per environment name.
Threshold = float | Mapping[str, float] | None


@dataclass(frozen=True)
class ReportSettings:
    """What to report and how.

    Args:
        runs: run directories (holding ``summary.json``) or folders searched for them.
        out: the directory the tables and figures are written to.

    Keyword Args:
        seed: seeds the bootstrap's random generator. Defaults to ``0``.
        bootstrap: bootstrap resamples per confidence band. Defaults to ``1000``.
        confidence: coverage of the bands. Defaults to ``0.95``.
        threshold: the return of the time-to-threshold figure. Defaults to ``None``.
        cluster_periods: periods whose cluster maps are drawn. Defaults to ``(10, 25, 50)``.
        formats: figure formats. Defaults to ``("png", "svg")``.
        include_incomplete: report runs whose status is not ``"complete"`` (their finished
            periods) instead of skipping them. Defaults to ``False``.
    """

    runs: tuple[Path, ...]
    out: Path
    seed: int = 0
    bootstrap: int = 1000
    confidence: float = 0.95
    threshold: Threshold = None
    cluster_periods: tuple[int, ...] = (10, 25, 50)
    formats: tuple[str, ...] = ("png", "svg")
    include_incomplete: bool = False

    def __post_init__(self) -> None:
        if not self.runs:
            raise ConfigError(
                "runs", "no directory given; e.g. runs=[multirun/2026-12-12/10-00-00]"
            )
        if not str(self.out):
            raise ConfigError("out", "must be a directory path")
        _check_int("seed", self.seed, 0)
        _check_int("bootstrap", self.bootstrap, 1)
        if not _is_number(self.confidence) or not 0 < self.confidence < 1:
            raise ConfigError("confidence", f"must be in (0, 1), got {self.confidence!r}")
        _check_threshold(self.threshold)
        if not self.cluster_periods:
            raise ConfigError("cluster_periods", "must list at least one period (>= 1)")
        for period in self.cluster_periods:
            _check_int("cluster_periods", period, 1)
        if not self.formats:
            raise ConfigError("formats", f"must list at least one of {', '.join(FIGURE_FORMATS)}")
        for fmt in self.formats:
            if fmt not in FIGURE_FORMATS:
                raise ConfigError(
                    "formats", f"unknown format {fmt!r}; allowed: {', '.join(FIGURE_FORMATS)}"
                )
        if not isinstance(self.include_incomplete, bool):
            raise ConfigError(
                "include_incomplete", f"must be true or false, got {self.include_incomplete!r}"
            )

    @classmethod
    def from_config(cls, cfg: DictConfig) -> ReportSettings:
        """Reads a composed ``conf/report.yaml``; ``runs`` may be one path or a list."""
        if OmegaConf.is_missing(cfg, "runs"):
            raise ConfigError(
                "runs", "missing; e.g. 'runs=[multirun/2026-12-12/10-00-00,outputs/x]'"
            )
        plain = OmegaConf.to_container(cfg, resolve=True)
        assert isinstance(plain, dict)
        return cls(
            runs=tuple(Path(p) for p in _str_list("runs", plain.get("runs"), "a path")),
            out=Path(_string("out", plain.get("out"))),
            seed=plain.get("seed", 0),
            bootstrap=plain.get("bootstrap", 1000),
            confidence=plain.get("confidence", 0.95),
            threshold=plain.get("threshold"),
            cluster_periods=tuple(_list(plain.get("cluster_periods"))),
            formats=tuple(_str_list("formats", plain.get("formats"), "a format")),
            include_incomplete=plain.get("include_incomplete", False),
        )


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _check_int(key: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(key, f"must be an integer >= {minimum}, got {value!r}")


def _check_threshold(value: Any) -> None:
    if value is None or _is_number(value):
        return
    if isinstance(value, Mapping) and all(
        isinstance(k, str) and _is_number(v) for k, v in value.items()
    ):
        return
    raise ConfigError(
        "threshold",
        f"must be null (per environment), a return, or {{env: return}}; got {value!r}",
    )


def _string(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(key, f"must be a path, got {value!r}")
    return value


def _list(value: Any) -> list[Any]:
    """``value`` as a list: the command line gives one item without brackets."""
    if isinstance(value, Sequence) and not isinstance(value, str):
        return list(value)
    if value is None:
        return []
    return [value]


def _str_list(key: str, value: Any, what: str) -> list[str]:
    items = _list(value)
    for item in items:
        if not isinstance(item, str) or not item:
            raise ConfigError(key, f"must be {what} or a list of them, got {value!r}")
    return items
