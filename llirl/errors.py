"""Errors raised for bad user input, and for run files that cannot be trusted or written.

A single exception type for configuration problems lets the command line report them in one line
(the setting, the value, what is allowed) instead of a traceback, and lets tests match on it. The
file errors do the same for what a shared machine does to a run: a torn or planted checkpoint,
a full disk.
"""

from __future__ import annotations

from collections.abc import Sequence


class ConfigError(ValueError):
    """A setting has a value the run cannot use.

    Args:
        key: the dotted name of the setting, as typed on the command line (``train.episodes``).
        message: what is wrong and what is allowed.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(f"{key}: {message}")


class NumericalError(RuntimeError):
    """A quantity of the run became non-finite (NaN or infinite).

    Args:
        quantity: what went bad (``train/loss``, ``policy parameters``, ...).
        period: the 1-based period, when known.
        iteration: the 1-based iteration within the period, when known.
    """

    def __init__(self, quantity: str, period: int | None = None, iteration: int | None = None):
        self.quantity, self.period, self.iteration = quantity, period, iteration
        where = "".join(
            [f" in period {period}" if period is not None else "",
             f", iteration {iteration}" if iteration is not None else ""]
        )  # fmt: skip
        super().__init__(f"non-finite {quantity}{where}; the last complete period is kept")


class RunInterrupted(Exception):
    """The run was asked to stop (SIGINT or SIGTERM) and stopped after an iteration."""


class MissingKeyError(KeyError):
    """A batch lacks entries a piece reads (a ``KeyError`` whose text is the plain message).

    Args:
        who: the piece that reads them.
        missing: the missing keys, as written (``"action"``, ``("next", "reward")``).
        present: the keys the batch has.

    Keyword Args:
        any_of: the piece needs one of ``missing``, not all of them; the message says so, so
            that nobody adds both where either suffices. Defaults to ``False``.
    """

    def __init__(
        self, who: str, missing: list[str], present: list[str], *, any_of: bool = False
    ) -> None:
        self.who, self.missing = who, missing
        needs = (
            f"one of the batch entries {' or '.join(missing)} (either suffices)"
            if any_of
            else f"the batch entries {', '.join(missing)}"
        )
        self.message = f"{who} needs {needs}; the batch has {', '.join(present) or 'none'}"
        super().__init__(self.message)

    def __str__(self) -> str:
        return self.message


class DamagedFileError(ValueError):
    """A file the run reads back is not one it wrote, whole: torn, altered, of another format.

    Raised instead of whatever the reader would have failed with (a truncated zip, an unpickling
    error), so that a caller can fall back to an older copy and a person reads one line that
    names the file and what is wrong with it.

    Args:
        path: the file.
        reason: what is wrong with it, in words.
    """

    def __init__(self, path: object, reason: str) -> None:
        self.path, self.reason = path, reason
        super().__init__(f"{path}: {reason}")

    def __reduce__(self) -> tuple[type, tuple[object, str]]:
        """Picklable with its arguments (a sweep's worker hands its errors to the launcher)."""
        return type(self), (self.path, self.reason)


class UnsafeFileError(DamagedFileError):
    """A file asks to import or call code when read: no file the run writes does that, so it was
    planted or altered. It is refused before anything in it runs."""


class NoIntactCheckpointError(RuntimeError):
    """``resume=true`` found checkpoints, none of which can be read.

    Args:
        run_dir: the run directory.
        damaged: each checkpoint file with what is wrong with it.
    """

    def __init__(self, run_dir: object, damaged: Sequence[tuple[object, str]]) -> None:
        self.run_dir, self.damaged = run_dir, list(damaged)
        files = "; ".join(f"{path}: {reason}" for path, reason in damaged)
        super().__init__(
            f"no intact checkpoint in {run_dir} ({files}). Choices: overwrite=true starts the run "
            "over in this directory (its files are replaced); or put an intact copy of a "
            "checkpoint (and the chunks.<n>.pack files it names) back and resume again"
        )

    def __reduce__(self) -> tuple[type, tuple[object, list[tuple[object, str]]]]:
        """Picklable with its arguments (a sweep's worker hands its errors to the launcher)."""
        return type(self), (self.run_dir, self.damaged)


class CheckpointWriteError(RuntimeError):
    """A checkpoint could not be written (a full disk, a quota, a read-only filesystem).

    The checkpoint is written to a temporary file first and the older ones are only moved once
    it is complete, so the checkpoints already on disk are unchanged; the run stops rather than
    going on without a way back.

    Args:
        path: the checkpoint that was being written.
        cause: the operating system's error.
        periods_kept: the periods the newest checkpoint on disk holds (0: none yet).
    """

    def __init__(self, path: object, cause: OSError, periods_kept: int) -> None:
        self.path, self.cause, self.periods_kept = path, cause, periods_kept
        why = cause.strerror or str(cause)
        kept = (
            f"the checkpoints on disk are unchanged (the newest holds period {periods_kept})"
            if periods_kept
            else "no period had been checkpointed yet"
        )
        super().__init__(
            f"could not write {path}: {why}; the run stops and {kept}. Free space (or raise the "
            "quota), then resume with resume=true"
        )

    def __reduce__(self) -> tuple[type, tuple[object, OSError, int]]:
        """Picklable with its arguments (a sweep's worker hands its errors to the launcher)."""
        return type(self), (self.path, self.cause, self.periods_kept)
