"""The files a run writes into its directory: ``summary.json`` and ``returns.npy``.

Both are written atomically (a temporary file in the same directory, flushed, then renamed), after
every period and at the end, so an interrupted run keeps every finished period and never shows
``status: "complete"``.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from llirl.rundir import (
    LABELS_FILE,
    RETURN_KEYS,
    RETURNS_FILE,
    SUMMARY_FILE,
    TASKS_FILE,
    Summary,
    atomic_write_bytes,
)


def write_returns(run_dir: Path, returns: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, np.asarray(returns, dtype=np.float64))
    atomic_write_bytes(run_dir / RETURNS_FILE, buf.getvalue())


def write_tasks(run_dir: Path, tasks: torch.Tensor, labels: torch.Tensor | None) -> None:
    """``tasks.npy`` ``[T, task_dim]`` and, when the sequence has them, ``labels.npy`` ``[T]``."""
    for name, value in ((TASKS_FILE, tasks), (LABELS_FILE, labels)):
        if value is None:
            continue
        buf = io.BytesIO()
        np.save(buf, value.detach().cpu().numpy())
        atomic_write_bytes(run_dir / name, buf.getvalue())


def write_summary(run_dir: Path, summary: Summary | dict[str, Any]) -> None:
    text = json.dumps(summary, indent=2, allow_nan=False, default=_jsonable)
    atomic_write_bytes(run_dir / SUMMARY_FILE, (text + "\n").encode())


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def return_metrics(returns: np.ndarray) -> dict[str, float | None]:
    """The return statistics of ``summary.json`` over the finished periods of a ``[T, I]`` array.

    Periods not yet finished (rows holding NaN) are left out, so a partial summary describes
    what was done.

    Returns:
        ``mean_return`` (over all periods and iterations), ``se_return`` (standard error over the
        per-period means, ``0`` for one period), ``jumpstart_return`` (mean of the first
        iteration), ``final_return`` (mean of the last iteration); ``None`` when nothing is done.
    """
    done = returns[np.isfinite(returns).all(axis=1)]
    if done.shape[0] == 0:
        return dict.fromkeys(RETURN_KEYS)
    per_period = done.mean(axis=1)
    n = per_period.shape[0]
    se = float(per_period.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0
    return {
        "mean_return": _finite_or_none(done.mean()),
        "se_return": _finite_or_none(se),
        "jumpstart_return": _finite_or_none(done[:, 0].mean()),
        "final_return": _finite_or_none(done[:, -1].mean()),
    }
