"""The files a run writes into its directory: ``summary.json`` and ``returns.npy``.

Both are written atomically (a temporary file in the same directory, flushed, then renamed), after
every period and at the end, so an interrupted run keeps every finished period and never shows
``status: "complete"``.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

SUMMARY_FILE = "summary.json"
RETURNS_FILE = "returns.npy"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` so that readers see the old file or the new one, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_returns(run_dir: Path, returns: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, np.asarray(returns, dtype=np.float64))
    atomic_write_bytes(run_dir / RETURNS_FILE, buf.getvalue())


def write_summary(run_dir: Path, summary: dict[str, Any]) -> None:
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
    """The summary statistics of DESIGN.md over the finished periods of a ``[T, I]`` array.

    Periods not yet finished (rows holding NaN) are left out, so a partial summary describes
    what was done.

    Returns:
        ``mean_return`` (over all periods and iterations), ``se_return`` (standard error over the
        per-period means, ``0`` for one period), ``jumpstart_return`` (mean of the first
        iteration), ``final_return`` (mean of the last iteration); ``None`` when nothing is done.
    """
    done = returns[np.isfinite(returns).all(axis=1)]
    if done.shape[0] == 0:
        return dict.fromkeys(("mean_return", "se_return", "jumpstart_return", "final_return"))
    per_period = done.mean(axis=1)
    n = per_period.shape[0]
    se = float(per_period.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0
    return {
        "mean_return": _finite_or_none(done.mean()),
        "se_return": _finite_or_none(se),
        "jumpstart_return": _finite_or_none(done[:, 0].mean()),
        "final_return": _finite_or_none(done[:, -1].mean()),
    }
