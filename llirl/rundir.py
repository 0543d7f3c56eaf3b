"""The run directory's contract: the files a run writes and the keys of ``summary.json``.

One home for the names that the trainer writes and the report (and users' scripts) read. This
module imports nothing but the standard library, so that reading runs never loads the training
stack. The contract is documented in docs/configuration.md ("The run directory").
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Literal, TypedDict

#: The run's summary, rewritten atomically after every period.
SUMMARY_FILE = "summary.json"
#: ``[T, iterations]`` float64: the mean undiscounted episode return of each iteration (NaN rows:
#: periods not finished yet).
RETURNS_FILE = "returns.npy"
#: The composed configuration of the run.
CONFIG_FILE = "config.yaml"
#: What a resumed run continues from (the state after the last finished period).
CHECKPOINT_FILE = "checkpoint.pt"
#: LLIRL: one JSON record per period (the inference's prior, likelihoods, posterior, cluster).
CLUSTERS_FILE = "clusters.jsonl"
#: ``[T, task_dim]``: the task of each period.
TASKS_FILE = "tasks.npy"
#: ``[T]`` integers: the ground-truth task label of each period, where the sequence has them.
LABELS_FILE = "labels.npy"
#: ``[E, J]``: the evaluation's returns, on task ``j`` after the ``e``-th evaluated period (NaN:
#: not seen yet); see docs/evaluation.md.
EVAL_FILE = "eval.npy"
#: Which periods were evaluated, on which tasks, and which policy or cluster answered.
EVAL_INFO_FILE = "eval.json"
#: The loggers' directory (CSV scalars, TensorBoard events) inside the run directory.
LOGS_DIR = "logs"

#: ``summary.json``'s ``status``: only ``"complete"`` means every period is finished.
Status = Literal["running", "complete", "incomplete", "interrupted", "failed"]
STATUSES: tuple[str, ...] = ("running", "complete", "incomplete", "interrupted", "failed")


class Summary(TypedDict, total=False):
    """``summary.json``. Keys every run writes, then keys some methods or states add."""

    method: str
    env: str
    seed: int
    num_periods: int
    iterations: int
    episodes: int
    #: mean over all finished periods and iterations
    mean_return: float | None
    #: standard error over the per-period means
    se_return: float | None
    #: mean over periods of the first iteration
    jumpstart_return: float | None
    #: mean over periods of the last iteration
    final_return: float | None
    #: int, or ``None`` for methods without clusters
    num_clusters: int | None
    #: 1-based cluster id per period, or ``None``
    assignments: list[int] | None
    tasks: list[list[float]]
    #: the ground-truth task label of each period, or ``None``
    labels: list[int] | None
    env_steps: int
    wall_time_s: float
    periods_done: int
    status: Status
    #: set when the run failed
    error: str
    #: set while the run is not complete: the command that continues it
    resume_command: str
    #: methods with a pre-trained universal policy (Robust, MAML): its cost, and whether it
    #: came from the cache
    pretrain_env_steps: int | None
    pretrain_wall_time_s: float | None
    pretrain_cached: bool


#: The keys a summary always has (the report refuses a file that lacks one of them).
REQUIRED_KEYS: tuple[str, ...] = (
    "method", "env", "seed", "iterations", "mean_return", "se_return", "jumpstart_return",
    "final_return", "status",
)  # fmt: skip
#: The return statistics of a summary, as :func:`llirl.trainer.results.return_metrics` fills them.
RETURN_KEYS: tuple[str, ...] = ("mean_return", "se_return", "jumpstart_return", "final_return")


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


__all__ = [
    "CHECKPOINT_FILE",
    "CLUSTERS_FILE",
    "CONFIG_FILE",
    "EVAL_FILE",
    "EVAL_INFO_FILE",
    "LABELS_FILE",
    "LOGS_DIR",
    "REQUIRED_KEYS",
    "RETURNS_FILE",
    "RETURN_KEYS",
    "STATUSES",
    "SUMMARY_FILE",
    "TASKS_FILE",
    "Status",
    "Summary",
    "atomic_write_bytes",
]
