"""Per-period checkpoints: everything a run needs to continue exactly where a period ended.

A checkpoint is the run's ``state_dict`` (see
:meth:`~llirl.trainer.lifelong.LifelongRun.state_dict`) as a verified file
(:mod:`llirl.storage`: a checksum, then a ``torch.save`` payload read with
``weights_only=True``), written into the run directory after every period. Restoring it and
training on gives, bit for bit, the returns an uninterrupted run gives: every generator the run
draws from, the global RNGs, the policies, the optimisers, the method's state (LLIRL: mixture,
CRP counts, library) and the schedule are in it.

The newest is ``checkpoint.pt``; the ``keep - 1`` before it stay beside it as
``checkpoint.1.pt``, ``checkpoint.2.pt``, ... (:func:`save_checkpoint`), so that one torn or
altered file costs the periods after the last intact checkpoint, not the run
(:func:`find_checkpoint`). The state's tensors are in chunk packs beside them
(:mod:`llirl.trainer.packs`): a checkpoint file holds the small state and a table of its
chunks, and a period writes the chunks it changed.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from torchrl.record.loggers.tensorboard import TensorboardLogger

from llirl.errors import DamagedFileError, NoIntactCheckpointError
from llirl.rundir import (
    LOGS_DIR,
    PRETRAIN_FILE,
    RUN_FILES,
    atomic_write_bytes,
    checkpoint_age,
    checkpoint_name,
    commit,
    write_temp,
)
from llirl.storage import encode, read_verified
from llirl.trainer.packs import PackWriter, join_state, pack_paths, read_chunks

log = logging.getLogger(__name__)

#: Bumped when the layout changes, so that an old checkpoint is refused rather than misread.
#: 2: the verified file of :mod:`llirl.storage`, NumPy arrays and RNG states as tensors and lists.
#: 3: the tensors in chunk packs (:mod:`llirl.trainer.packs`), the table under ``"chunks"``.
CHECKPOINT_FORMAT = 3
#: The formats this version reads (2: the whole state in the file, read as it is).
READABLE_FORMATS = (2, 3)
#: Checkpoints kept by default (``checkpoint.keep``): the newest and the one before it.
DEFAULT_KEEP = 2


def checkpoint_paths(run_dir: Path) -> list[Path]:
    """The checkpoints of ``run_dir``, newest first (``checkpoint.pt``, ``checkpoint.1.pt``, ...);
    a number may be missing (a kill between two renames of :func:`save_checkpoint`)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return []
    aged = [(checkpoint_age(p.name), p) for p in run_dir.iterdir() if p.is_file()]
    return [p for age, p in sorted((a, p) for a, p in aged if a is not None)]


def _make_room(run_dir: Path, ring: list[Path], keep: int) -> None:
    """Moves the ``keep - 1`` newest of ``ring`` to ``checkpoint.1.pt`` ... in order, so that
    ``checkpoint.pt`` is free for the new one; the older ones are replaced or left to
    :func:`save_checkpoint` to delete.

    Moves to a lower number go first, then those to a higher number, oldest first: no move lands
    on a file still to be moved, and at every moment the files present are newest first.
    """
    moves = [(path, run_dir / checkpoint_name(i + 1)) for i, path in enumerate(ring[: keep - 1])]
    age = {p: checkpoint_age(p.name) or 0 for pair in moves for p in pair}
    for src, dst in [m for m in moves if age[m[0]] > age[m[1]]]:
        os.replace(src, dst)
    for src, dst in reversed([m for m in moves if age[m[0]] < age[m[1]]]):
        os.replace(src, dst)


def save_checkpoint(
    run_dir: Path, state: dict[str, Any], keep: int = DEFAULT_KEEP, packs: PackWriter | None = None
) -> Path:
    """Writes ``state`` as ``run_dir/checkpoint.pt``, keeping the ``keep - 1`` before it.

    The chunks the state needs are appended to the pack first (and flushed), then the new file is
    written completely (and flushed) before anything is moved: when either fails (a full disk)
    the checkpoints on disk are as they were. Then the older ones move up one number
    (:func:`_make_room`), the new one is renamed into place, the ones beyond ``keep`` are
    deleted, and so are the packs none of those left refers to. A kill in between leaves every
    file whole, the newest first.

    Args:
        packs: the run's pack writer, which knows the chunks already on disk (a run keeps one
            from save to save); ``None``: a new one, which writes every chunk into a new pack.

    Returns:
        The path of the new checkpoint.
    """
    if int(keep) < 1:
        raise ValueError(f"keep must be >= 1, got {keep}")
    run_dir = Path(run_dir)
    path = run_dir / checkpoint_name(0)
    writer = packs if packs is not None else PackWriter(run_dir)
    tree, table = writer.split(state)
    tmp = write_temp(path, encode({"format": CHECKPOINT_FORMAT, "chunks": table, **tree}))
    try:
        ring = checkpoint_paths(run_dir)
        _make_room(run_dir, ring, int(keep))
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    commit(tmp, path)
    for old in ring[int(keep) - 1 :]:
        if (checkpoint_age(old.name) or 0) > min(len(ring), int(keep) - 1):
            old.unlink(missing_ok=True)
    writer.saved = [list(table["packs"]), *writer.saved][: int(keep)]
    _drop_unused_packs(run_dir, writer.saved)
    return path


def _drop_unused_packs(run_dir: Path, saved: list[list[str]]) -> None:
    """Deletes the packs that no readable checkpoint of the ring refers to. ``saved``: the
    packs of the newest checkpoints, which this process wrote; the ring's older ones (written
    before a resume) are read for theirs."""
    used = {name for packs in saved for name in packs}
    for path in checkpoint_paths(run_dir)[len(saved) :]:
        try:
            stored = read_verified(path)
        except DamagedFileError:
            continue  # a damaged checkpoint is never read; what it referred to may go
        if isinstance(stored, dict) and isinstance(stored.get("chunks"), dict):
            used.update(str(name) for name in stored["chunks"].get("packs", ()))
    for pack in pack_paths(run_dir):
        if pack.name not in used:
            pack.unlink(missing_ok=True)


def read_checkpoint(path: Path) -> dict[str, Any]:
    """One checkpoint file's state, verified.

    Raises:
        DamagedFileError: torn, altered, planted (``UnsafeFileError``), or of another format;
            or one of its chunks is missing, torn or altered.
    """
    path = Path(path)
    state = read_verified(path)
    if not isinstance(state, dict) or state.get("format") not in READABLE_FORMATS:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        readable = " and ".join(str(f) for f in READABLE_FORMATS)
        raise DamagedFileError(path, f"checkpoint format {found}, this version reads {readable}")
    table = state.pop("chunks", None)
    if state["format"] == 2 or table is None:
        return state
    try:
        return join_state(state, read_chunks(path.parent, table, path))
    except DamagedFileError:
        raise
    except (KeyError, ValueError, RuntimeError, TypeError) as exc:
        raise DamagedFileError(path, f"its chunk table cannot be read ({exc})") from None


@dataclass(frozen=True)
class Restored:
    """The checkpoint :func:`find_checkpoint` found: its file, its state, and the newer files
    that could not be read (each with what is wrong with it)."""

    path: Path
    state: dict[str, Any]
    skipped: tuple[tuple[Path, str], ...] = ()


def find_checkpoint(run_dir: Path) -> Restored | None:
    """The newest intact checkpoint of ``run_dir``; ``None`` when there is none at all.

    Each damaged newer one is passed over with a warning naming it.

    Raises:
        NoIntactCheckpointError: there are checkpoints, but none can be read.
    """
    skipped: list[tuple[Path, str]] = []
    for path in checkpoint_paths(run_dir):
        try:
            state = read_checkpoint(path)
        except DamagedFileError as exc:
            log.warning("checkpoint %s cannot be used: %s", path, exc.reason)
            skipped.append((path, exc.reason))
            continue
        return Restored(path, state, tuple(skipped))
    if skipped:
        raise NoIntactCheckpointError(run_dir, skipped)
    return None


def load_checkpoint(run_dir: Path) -> dict[str, Any] | None:
    """The state of the newest intact checkpoint of ``run_dir``, or ``None`` when there is none
    yet (see :func:`find_checkpoint`)."""
    found = find_checkpoint(run_dir)
    return None if found is None else found.state


def set_aside(paths: list[Path]) -> list[Path]:
    """Renames damaged checkpoints to ``<name>.damaged``, out of the ring (where the next
    checkpoints would otherwise push the intact ones out) but kept for a look; returns the new
    paths."""
    moved = []
    for path in paths:
        target = path.with_name(path.name + ".damaged")
        try:
            os.replace(path, target)
        except FileNotFoundError:
            continue
        moved.append(target)
    return moved


def discard_checkpoints(run_dir: Path, *, keep_pretraining: bool = False) -> None:
    """Deletes the checkpoints of ``run_dir``: a run started over (``resume=false``) must not
    resume, later, from the state of the run it replaced.

    Keyword Args:
        keep_pretraining: keep the pre-training's progress (:data:`~llirl.rundir.PRETRAIN_FILE`):
            a resumed run interrupted before its first period ended continues it.
    """
    for path in checkpoint_paths(run_dir) + pack_paths(run_dir):
        path.unlink(missing_ok=True)
    if not keep_pretraining:
        (Path(run_dir) / PRETRAIN_FILE).unlink(missing_ok=True)


def clear_run_dir(run_dir: Path, logger: Any, *, keep_pretraining: bool = False) -> None:
    """Removes what an earlier run left in ``run_dir`` before a run starts over there: its
    checkpoints (:func:`discard_checkpoints`), its run files (:data:`~llirl.rundir.RUN_FILES`:
    summary, returns, cluster records, evaluation, ...) and its logged steps
    (:func:`rewind_logs` to step 0). Other files (``*.damaged``, the user's own) stay.
    """
    discard_checkpoints(run_dir, keep_pretraining=keep_pretraining)
    for name in RUN_FILES:
        (Path(run_dir) / name).unlink(missing_ok=True)
    rewind_logs(logger, run_dir, 0)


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
        kept = [
            ln for ln in lines
            if ln and (not _is_number(ln.split(",", 1)[0])  # the header row
                       or float(ln.split(",", 1)[0]) < first_unfinished_step)
        ]  # fmt: skip
        if len(kept) != len(lines):
            atomic_write_bytes(path, "".join(f"{ln}\n" for ln in kept).encode())


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
