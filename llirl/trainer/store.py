"""What a run keeps on disk: its directory's lock, its checkpoint ring and its run files.

:class:`RunStore` is the run directory as the run sees it (docs/reliability.md says what it
promises): one writer at a time, a checkpoint written atomically after every period (its tensors
in chunk packs, :mod:`llirl.trainer.packs`), the newest intact one found on resume, and the run
files (``summary.json``, ``returns.npy``, the task sequence) rewritten with it.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torchrl.record.loggers import Logger

from llirl.errors import CheckpointWriteError
from llirl.rundir import CHECKPOINT_FILE, Summary, hold_run_dir
from llirl.trainer.checkpoint import (
    DEFAULT_KEEP,
    Restored,
    clear_run_dir,
    find_checkpoint,
    rewind_logs,
    save_checkpoint,
    set_aside,
)
from llirl.trainer.packs import PackWriter
from llirl.trainer.results import write_returns, write_summary, write_tasks


@dataclass
class RunStore:
    """A run's directory and what the run has written there.

    Attributes:
        path: the run directory.
        keep: checkpoints kept (``checkpoint.keep``): the newest and the ``keep - 1`` before it.
        resume_command: the command that resumes this run, written into unfinished summaries.
        ready: whether ``path`` holds this run's state only (it was resumed or cleared); a run
            that is neither starts over first.
    """

    path: Path
    keep: int = DEFAULT_KEEP
    resume_command: str | None = None
    ready: bool = field(default=False, repr=False)
    #: Writes the checkpoints' chunks; a new one after a resume or a start over, which begins a
    #: new pack.
    _packs: PackWriter | None = field(default=None, repr=False)

    @contextmanager
    def hold(self) -> Iterator[None]:
        """The directory's lock (:func:`~llirl.rundir.hold_run_dir`): one writer at a time."""
        with hold_run_dir(self.path):
            yield

    def newest(self) -> Restored | None:
        """The newest intact checkpoint, ``None`` when there is none yet (the newer ones that
        are torn or altered are named in its ``skipped``).

        Raises:
            NoIntactCheckpointError: there are checkpoints, but none can be read.
        """
        return find_checkpoint(self.path)

    def resumed(self, found: Restored, logger: Logger | None, step: int) -> list[Path]:
        """After ``found`` was loaded: the checkpoints it passed over are set aside (renamed
        ``<name>.damaged``; returned), the log rows from ``step`` on (the first unfinished
        period's, and those of any period redone) are dropped, and the next save begins a new
        pack."""
        moved = set_aside([path for path, _ in found.skipped]) if found.skipped else []
        rewind_logs(logger, self.path, step)
        self.ready, self._packs = True, None
        return moved

    def clear(self, logger: Logger | None, *, keep_pretraining: bool) -> None:
        """Removes what an earlier run left (:func:`~llirl.trainer.checkpoint.clear_run_dir`)."""
        with self.hold():
            clear_run_dir(self.path, logger, keep_pretraining=keep_pretraining)
        self.ready, self._packs = True, None

    def save(self, state: dict[str, Any], period: int) -> None:
        """Writes the checkpoint of ``state`` (taken after ``period``) atomically.

        Raises:
            CheckpointWriteError: it could not be written (a full disk, a quota); the
                checkpoints on disk are unchanged.
        """
        try:
            if self._packs is None:
                self._packs = PackWriter(self.path)
            save_checkpoint(self.path, state, keep=self.keep, packs=self._packs)
        except OSError as exc:  # stop while the last checkpoint is whole
            raise CheckpointWriteError(self.path / CHECKPOINT_FILE, exc, period) from exc

    def write(self, summary: Summary, returns: np.ndarray) -> None:
        """``returns.npy`` and ``summary.json``, each atomically."""
        write_returns(self.path, returns)
        write_summary(self.path, summary)

    def write_tasks(self, tasks: torch.Tensor, labels: torch.Tensor | None) -> None:
        write_tasks(self.path, tasks, labels)


__all__ = ["RunStore"]
