"""Finding and reading run directories (the files of :mod:`llirl.rundir`).

A run directory holds ``summary.json`` and ``returns.npy``, and usually the composed
``config.yaml``; a multirun directory holds run directories at any depth. Everything is read and
checked before the report writes anything, so a bad directory stops it with an error that names
the ``runs`` setting and the file.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from llirl.errors import ConfigError
from llirl.rundir import (
    CONFIG_FILE,
    EVAL_FILE,
    EVAL_INFO_FILE,
    REQUIRED_KEYS,
    RETURNS_FILE,
    SUMMARY_FILE,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Run:
    """One run directory, read.

    Args:
        path: the directory.
        summary: ``summary.json``.
        returns: ``returns.npy`` restricted to its finished periods, ``[T_done, iterations]``.
        config: ``config.yaml`` as plain containers, ``None`` when the directory has none.
    """

    path: Path
    summary: dict[str, Any]
    returns: np.ndarray
    config: dict[str, Any] | None
    #: ``eval.npy`` ``[E, J]`` and ``eval.json``, when the run evaluated (``eval.every > 0``).
    evals: np.ndarray | None = None
    eval_info: dict[str, Any] | None = None

    @property
    def labels(self) -> list[int] | None:
        """The ground-truth task label of each period, when the sequence has them."""
        labels = self.summary.get("labels")
        return None if labels is None else [int(x) for x in labels]

    @property
    def method(self) -> str:
        return str(self.summary["method"])

    @property
    def env(self) -> str:
        return str(self.summary["env"])

    @property
    def seed(self) -> int:
        return int(self.summary["seed"])

    @property
    def iterations(self) -> int:
        return int(self.returns.shape[1])

    @property
    def num_periods(self) -> int:
        """Finished periods (all of them for a complete run)."""
        return int(self.returns.shape[0])

    @property
    def complete(self) -> bool:
        return self.summary["status"] == "complete"


def find_run_dirs(root: Path) -> list[Path]:
    """``root`` itself if it is a run, else every run directory below it, in path order."""
    if (root / SUMMARY_FILE).is_file():
        return [root]
    return sorted(p.parent for p in root.rglob(SUMMARY_FILE) if p.is_file())


def _fail(path: Path, message: str) -> ConfigError:
    return ConfigError("runs", f"{path}: {message}")


def _read_summary(run_dir: Path) -> dict[str, Any]:
    path = run_dir / SUMMARY_FILE
    try:
        summary = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise _fail(path, f"not readable as JSON ({exc})") from exc
    if not isinstance(summary, dict):
        raise _fail(path, "is not a JSON object")
    missing = [k for k in REQUIRED_KEYS if k not in summary]
    if missing:
        raise _fail(
            path,
            f"lacks {', '.join(missing)}, which every summary.json has "
            "(docs/configuration.md, the run directory)",
        )
    return summary


def _read_returns(run_dir: Path, iterations: int) -> np.ndarray:
    path = run_dir / RETURNS_FILE
    try:
        returns = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise _fail(path, f"not a readable .npy array ({exc})") from exc
    if returns.ndim != 2 or returns.shape[1] != iterations:
        raise _fail(
            path, f"shape {returns.shape}, expected [T, {iterations}] (summary.json iterations)"
        )
    # Unfinished periods of an interrupted run are rows of NaN; they are no data.
    return np.asarray(returns[np.isfinite(returns).all(axis=1)], dtype=np.float64)


def _read_config(run_dir: Path) -> dict[str, Any] | None:
    path = run_dir / CONFIG_FILE
    if not path.is_file():
        return None
    try:
        cfg = OmegaConf.load(path)
    except (OSError, OmegaConfBaseException) as exc:
        raise _fail(path, f"not readable as YAML ({exc})") from exc
    if not isinstance(cfg, DictConfig):
        raise _fail(path, "is not a mapping")
    try:
        plain = OmegaConf.to_container(cfg, resolve=True)
    except OmegaConfBaseException:
        # An interpolation that needs Hydra's resolvers: compare the settings as written.
        plain = OmegaConf.to_container(cfg, resolve=False)
    assert isinstance(plain, dict)
    return {str(k): v for k, v in plain.items()}


def load_run(run_dir: Path) -> Run:
    """Reads one run directory; raises :class:`ConfigError` (``runs``) on a malformed file."""
    summary = _read_summary(run_dir)
    returns = _read_returns(run_dir, int(summary["iterations"]))
    evals, info = _read_evals(run_dir)
    return Run(path=run_dir, summary=summary, returns=returns, config=_read_config(run_dir),
               evals=evals, eval_info=info)  # fmt: skip


def _read_evals(run_dir: Path) -> tuple[np.ndarray | None, dict[str, Any] | None]:
    path, info_path = run_dir / EVAL_FILE, run_dir / EVAL_INFO_FILE
    if not path.is_file() or not info_path.is_file():
        return None, None
    try:
        evals = np.load(path, allow_pickle=False)
        info = json.loads(info_path.read_text())
    except (OSError, ValueError) as exc:
        raise _fail(path, f"not readable with {EVAL_INFO_FILE} ({exc})") from exc
    if evals.ndim != 2 or not isinstance(info, dict):
        raise _fail(path, f"expected [E, J] with a JSON object beside, got {evals.shape}")
    return np.asarray(evals, dtype=np.float64), info


def _run_dirs(roots: Sequence[Path]) -> list[Path]:
    found: dict[Path, Path] = {}
    for root in roots:
        if not root.exists():
            raise ConfigError("runs", f"{root} does not exist")
        if not root.is_dir():
            raise ConfigError("runs", f"{root} is not a directory")
        dirs = find_run_dirs(root)
        if not dirs:
            raise ConfigError(
                "runs", f"no run directory (one holding {SUMMARY_FILE}) in or below {root}"
            )
        for d in dirs:
            found.setdefault(d.resolve(), d)
    return list(found.values())


def _keep(run: Run, include_incomplete: bool) -> bool:
    status = run.summary["status"]
    if not run.complete and not include_incomplete:
        log.warning("skipped %s: status %r (include_incomplete=true reports it)", run.path, status)
        return False
    if run.num_periods == 0:
        log.warning("skipped %s: status %r and no finished period", run.path, status)
        return False
    return True


def load_runs(roots: Iterable[Path], *, include_incomplete: bool = False) -> list[Run]:
    """Every run in or below ``roots``, read and checked.

    Runs whose status is not ``"complete"`` are skipped with a warning unless
    ``include_incomplete``; then their finished periods are used.

    Raises:
        ConfigError: a root is missing or holds no run, a run's files are malformed, or no run is
            left to report.
    """
    dirs = _run_dirs(list(roots))
    runs = [load_run(d) for d in dirs]
    kept = [r for r in runs if _keep(r, include_incomplete)]
    if not kept:
        raise ConfigError(
            "runs",
            f"none of the {len(runs)} runs found is complete; include_incomplete=true reports "
            "the finished periods of interrupted runs",
        )
    return kept
