"""Per-period checkpoints: everything a run needs to continue exactly where a period ended.

A checkpoint is one ``torch.save`` of the run's ``state_dict`` (see
:meth:`~llirl.trainer.lifelong.LifelongRun.state_dict`), written atomically into the run
directory after every period. Restoring it and training on gives, bit for bit, the returns an
uninterrupted run gives: every generator the run draws from, the global RNGs, the policies, the
optimisers, the method's state (LLIRL: mixture, CRP counts, library) and the schedule are in it.
"""

from __future__ import annotations

import io
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torchrl.record.loggers.tensorboard import TensorboardLogger

from llirl.rundir import CHECKPOINT_FILE, LOGS_DIR, atomic_write_bytes

#: Bumped when the layout changes, so that an old checkpoint is refused rather than misread.
CHECKPOINT_FORMAT = 1


def global_rng_state() -> dict[str, Any]:
    """The states of Python's, NumPy's and torch's global generators."""
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
    }


def set_global_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])


def save_checkpoint(run_dir: Path, state: dict[str, Any]) -> Path:
    """Writes ``state`` to ``run_dir/checkpoint.pt`` atomically; returns the path."""
    buf = io.BytesIO()
    torch.save({"format": CHECKPOINT_FORMAT, **state}, buf)
    path = Path(run_dir) / CHECKPOINT_FILE
    atomic_write_bytes(path, buf.getvalue())
    return path


def load_checkpoint(run_dir: Path) -> dict[str, Any] | None:
    """The checkpoint of ``run_dir``, or ``None`` when there is none yet."""
    path = Path(run_dir) / CHECKPOINT_FILE
    if not path.is_file():
        return None
    state = torch.load(path, map_location="cpu", weights_only=False)
    if state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(
            f"{path} has checkpoint format {state.get('format')}, this version reads "
            f"{CHECKPOINT_FORMAT}"
        )
    return state


def rewind_logs(logger: Any, run_dir: Path, first_unfinished_step: int) -> None:
    """Hides every logged step at or after ``first_unfinished_step`` (a resumed run redoes it).

    CSV files are cut (:func:`trim_csv_scalars`); a TensorBoard logger gets a new writer whose
    event file starts with a purge marker at that step, so TensorBoard drops the old events from
    there on. W&B cannot take back what it received.
    """
    trim_csv_scalars(run_dir / LOGS_DIR / "scalars", first_unfinished_step)
    if isinstance(logger, TensorboardLogger):
        from torch.utils.tensorboard import SummaryWriter

        old = logger.experiment
        logger.experiment = SummaryWriter(log_dir=old.log_dir, purge_step=first_unfinished_step)
        old.close()


def trim_csv_scalars(scalars_dir: Path, first_unfinished_step: int) -> None:
    """Drops the rows of torchrl CSV scalar logs at or after ``first_unfinished_step``.

    A resumed run redoes the period it was interrupted in; without this its rows would appear
    twice in the logs.
    """
    if not scalars_dir.is_dir():
        return
    for path in scalars_dir.rglob("*.csv"):
        lines = path.read_text().splitlines()
        kept = [ln for ln in lines if ln and float(ln.split(",", 1)[0]) < first_unfinished_step]
        if len(kept) != len(lines):
            atomic_write_bytes(path, "".join(f"{ln}\n" for ln in kept).encode())
