"""The run directory's contract: the files a run writes and the keys of ``summary.json``.

One home for the names that the trainer writes and the report (and users' scripts) read. This
module imports nothing but the standard library, so that reading runs never loads the training
stack. The contract is documented in docs/configuration.md ("The run directory").
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import socket
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal, TypedDict

log = logging.getLogger(__name__)

#: The run's summary, rewritten atomically after every period.
SUMMARY_FILE = "summary.json"
#: ``[T, iterations]`` float64: the mean undiscounted episode return of each iteration (NaN rows:
#: periods not finished yet).
RETURNS_FILE = "returns.npy"
#: The composed configuration of the run.
CONFIG_FILE = "config.yaml"
#: What a resumed run continues from (the state after the last finished period). The ones
#: before it are kept beside it as ``checkpoint.1.pt``, ``checkpoint.2.pt``, ...
#: (:func:`checkpoint_name`; ``checkpoint.keep`` of them in all).
CHECKPOINT_FILE = "checkpoint.pt"
#: MAML: the meta-training's progress while it runs (parameters, optimiser, random streams), which
#: a resumed run continues from; deleted once the first period's checkpoint holds the result.
PRETRAIN_FILE = "pretrain.pt"
#: Held (``flock``) by the one process that writes the run directory; holds its pid and host.
LOCK_FILE = "run.lock"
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

#: The files a run writes as it goes, besides its checkpoints, configuration and logs: a run
#: started over in a directory removes the ones an earlier run left there
#: (:meth:`~llirl.trainer.lifelong.LifelongRun.start_over`), so that no file mixes two runs.
RUN_FILES: tuple[str, ...] = (
    SUMMARY_FILE, RETURNS_FILE, CLUSTERS_FILE, TASKS_FILE, LABELS_FILE, EVAL_FILE, EVAL_INFO_FILE,
)  # fmt: skip

#: Keys of ``config.yaml`` (a top-level group, or one dotted key) that may differ between a run
#: and its resumption: none changes what the run computes (``overwrite``: whether a command may
#: start over a directory's run; ``checkpoint``: how many checkpoints
#: are kept; ``method.pretrain_checkpoint_s``: how often MAML saves its meta-training's progress;
#: runs saved before either existed lack it; ``bench``: the benchmark's settings, in the configs
#: of runs saved before they left the run schema, always null). The report does not compare
#: them either.
RESUME_FREE_KEYS: tuple[str, ...] = (
    "resume", "overwrite", "progress", "checkpoint", "method.pretrain_checkpoint_s", "bench",
)  # fmt: skip

#: Settings added after runs were first saved, each with the value that does what a run saved
#: without it did. A saved ``config.yaml`` that lacks one resumes under that value (and is
#: refused, naming it, under another); the report counts such a run as having it (or, where the
#: run stayed within what the new default changes, the default: ``BACKFILLED_SETTINGS`` of
#: :mod:`llirl.report.groups`).
ADDED_SETTINGS: dict[str, Any] = {
    "method.start_margin": 1.0,
    "method.start_cluster_margin": None,
    "method.mixture.candidates": 0,
    "eval.tasks": None,
    "method.mixture.resolution_clusters": 0,
    "method.mixture.distance": "fits",
    "method.mixture.target_spread": None,
}


#: Settings that moved: each old dotted key of a saved ``config.yaml`` and its key now. LLIRL's
#: env-dependent settings were the env config's (``env.model``, with ``method.model: null``
#: meaning "the env config's"); they are the method's now, ``auto`` deciding them from the env.
MOVED_SETTINGS: dict[str, str] = {
    "env.model": "method.model",
    "env.explore_episodes": "method.explore_episodes",
    "env.explore": "method.explore",
    "env.noise_dof": "method.mixture.noise_dof",
    "env.prior_precision": "method.mixture.prior_precision",
}
#: What LLIRL took where the env config said nothing (``null``) before the settings moved.
_UNSAID = {"model": "g1", "explore_episodes": 1, "explore": "uniform", "noise_dof": 4.0,
           "prior_precision": None}  # fmt: skip
_LOCOMOTION = {**_UNSAID, "model": "gr", "explore_episodes": 3}
_LOCOMOTION_ENVS = ("hopper_vel", "halfcheetah_vel", "ant_vel", "dmc_hopper_vel",
                    "dmc_cheetah_vel", "dmc_quadruped_vel")  # fmt: skip
#: What LLIRL took on each shipped env config for :data:`MOVED_SETTINGS` before they moved: what
#: ``auto`` gives it now. A saved run that took that is read as ``auto``; one that took another
#: value (an override) keeps it, under the new key.
ENV_SETTINGS_BEFORE: dict[str, dict[str, Any]] = {
    "navigation/goal": _UNSAID,
    "navigation/puddle": {
        **_UNSAID,
        "model": "g2",
        "explore": "env",
        "noise_dof": math.inf,
        "prior_precision": 0.1,
    },
    "navigation/both": {**_UNSAID, "model": "g3", "noise_dof": math.inf},
    **{f"locomotion/{name}": _LOCOMOTION for name in _LOCOMOTION_ENVS},
}


def moved_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """A run's flattened ``settings`` in today's keys (:data:`MOVED_SETTINGS`): each old env key
    leaves; where the method left the setting to the env (``null``), the method's key takes
    ``auto`` if LLIRL took what the shipped env config gave, else the value it took."""
    if not any(old in settings for old in MOVED_SETTINGS):
        return settings
    out = dict(settings)
    before = ENV_SETTINGS_BEFORE.get(str(out.get("env.name")))
    for old, new in MOVED_SETTINGS.items():
        if old not in out:
            continue
        name, value = old.partition(".")[2], out.pop(old)
        if new in out and out[new] is None:
            took = _UNSAID[name] if value is None else value
            out[new] = "auto" if before is not None and before[name] == took else took
    return out


#: The shipped env configs whose envs say nothing of how far apart their tasks lie: there
#: ``method.mixture.target_spread: auto`` is ``null``, and a run saved before the setting existed
#: computed what ``auto`` computes now.
NO_SPREAD_ENVS: tuple[str, ...] = ("navigation/goal", "navigation/puddle", "navigation/both")


def canonical_setting(key: str, value: Any, settings: dict[str, Any]) -> Any:
    """``value`` of ``key`` as the run of flattened ``settings`` computes it, so that two values
    that compute alike compare (and pool) as one: ``target_spread``'s ``null`` is ``auto`` on an
    env of :data:`NO_SPREAD_ENVS`, which gives no spread; any other value is itself."""
    if key == "method.mixture.target_spread" and value is None:
        return "auto" if settings.get("env.name") in NO_SPREAD_ENVS else None
    return value


def added_value(key: str, settings: dict[str, Any]) -> Any:
    """The value of ``key`` (one of :data:`ADDED_SETTINGS`) that a run saved before it existed
    computed as, from the run's flattened ``settings``: its neutral value, as
    :func:`canonical_setting` reads it (``target_spread`` on navigation: ``auto``), so that
    such a run resumes and pools with today's default without an override."""
    return canonical_setting(key, ADDED_SETTINGS[key], settings)


def predates(settings: dict[str, Any], key: str) -> bool:
    """Whether a run's flattened ``settings`` (dotted keys) come from before ``key`` existed:
    they lack it but hold its parent's other settings (a run of another method family, which
    never had the parent, does not)."""
    parent = key.rpartition(".")[0] + "."
    return key not in settings and any(k.startswith(parent) for k in settings)


def flat_settings(node: Any, prefix: str = "") -> dict[str, Any]:
    """A nested mapping of settings (a ``config.yaml`` as plain containers) as dotted keys."""
    out: dict[str, Any] = {}
    if isinstance(node, dict):
        for k, v in node.items():
            out.update(flat_settings(v, f"{prefix}.{k}" if prefix else str(k)))
    else:
        out[prefix] = node
    return out


def differing_settings(
    saved: dict[str, Any], current: dict[str, Any]
) -> dict[str, tuple[Any, Any]]:
    """Dotted keys whose values differ between a run's saved settings and the current ones
    (nested plain containers, interpolations resolved), each with its saved and its current
    value (a key one of them lacks: ``None``). Resume-free keys are left out, a key of
    :data:`ADDED_SETTINGS` the saved ones lack counts as what such a run computed
    (:func:`added_value`), a saved key of :data:`MOVED_SETTINGS` is read under its new key,
    and values that compute alike (:func:`canonical_setting`) do not differ."""
    a, b = moved_settings(flat_settings(saved)), flat_settings(current)
    for key in ADDED_SETTINGS:
        if key in b and predates(a, key):
            a[key] = added_value(key, a)
    keys = sorted(set(a) | set(b))
    free = [k for k in keys if k in RESUME_FREE_KEYS or k.split(".")[0] in RESUME_FREE_KEYS]
    return {
        k: (a.get(k), b.get(k))
        for k in keys
        if k not in free and canonical_setting(k, a.get(k), a) != canonical_setting(k, b.get(k), b)
    }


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
    #: LLIRL: the settings it judged its periods with, each ``auto`` resolved on the env and
    #: the mixture's choices from the first period's data (``LLIRL.resolved``)
    resolved: dict[str, Any]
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


def strict_json(value: Any, **kwargs: Any) -> str:
    """``value`` as strict JSON: NaN and the infinities (an evaluation not made yet, a
    log-probability of zero) are written ``null``, which every JSON reader accepts, where
    Python's default ``NaN`` / ``Infinity`` are refused by strict readers (``jq``, browsers)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(value), allow_nan=False, **kwargs)


def checkpoint_name(age: int) -> str:
    """The name of a run's checkpoint: ``checkpoint.pt`` for ``age`` 0 (the newest), then
    ``checkpoint.1.pt``, ``checkpoint.2.pt``, ... each older than the one before."""
    if age == 0:
        return CHECKPOINT_FILE
    stem, _, suffix = CHECKPOINT_FILE.rpartition(".")
    return f"{stem}.{age}.{suffix}"


def checkpoint_age(name: str) -> int | None:
    """The ``age`` of :func:`checkpoint_name`, or ``None`` for a name that is not a checkpoint's."""
    if name == CHECKPOINT_FILE:
        return 0
    stem, _, suffix = CHECKPOINT_FILE.rpartition(".")
    found = re.fullmatch(rf"{re.escape(stem)}\.([1-9][0-9]*)\.{re.escape(suffix)}", name)
    return int(found.group(1)) if found else None


def current_umask() -> int:
    """The process's umask, read without changing it where the system allows (Linux); elsewhere
    set and restored at once, as the standard library offers no other way."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode(path: Path) -> int:
    """The mode an ordinary ``open(path, "w")`` leaves ``path`` with: the mode it has when it
    exists, else ``0o666`` less the umask (a temporary file alone would be ``0o600``)."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except FileNotFoundError:
        return 0o666 & ~current_umask()


def _write_all(fd: int, data: bytes | memoryview) -> None:
    """Writes every byte of ``data`` to ``fd`` (``os.write`` may write fewer at a time)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def write_temp(path: Path, data: bytes) -> Path:
    """``data`` in a new temporary file beside ``path``, on disk (``fsync``), with the mode
    ``path`` is to have; on any failure (a full disk) the temporary file is removed again and
    ``path`` is untouched. :func:`commit` puts it in place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = file_mode(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        try:
            os.fchmod(fd, mode)
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def sync_dir(directory: Path) -> None:
    """Flushes ``directory``'s entries, so that a rename into it survives a power cut too
    (skipped where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def commit(tmp: Path, path: Path) -> None:
    """Renames the finished temporary file ``tmp`` (:func:`write_temp`) over ``path`` in one
    step, then flushes the directory."""
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    sync_dir(path.parent)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` so that readers see the old file or the new one, never a part.

    A temporary file beside it is written and flushed, renamed over ``path``, then the directory
    is flushed; the file gets the mode an ordinary ``open()`` would give it (the umask's).
    """
    commit(write_temp(path, data), path)


class RunDirInUse(RuntimeError):
    """Another process holds the run directory's lock (:func:`hold_run_dir`).

    Args:
        run_dir: the run directory.
        holder: what its lock file says of the holder (``pid`` and ``host``), if anything.
    """

    def __init__(self, run_dir: Path, holder: dict[str, object]) -> None:
        self.run_dir, self.holder = run_dir, holder
        pid, host = holder.get("pid"), holder.get("host")
        who = f"process {pid} on {host}" if pid else "another process"
        stop = f" (kill {pid} on {host})" if pid else ""
        super().__init__(
            f"{run_dir} is in use: {who} is writing it, and a run directory takes one writer at "
            f"a time. Wait for that run to end, or stop it{stop}, then run the command again"
        )

    def __reduce__(self) -> tuple[type, tuple[Path, dict[str, object]]]:
        """Picklable with its arguments: a sweep's worker hands it to the launching process."""
        return type(self), (self.run_dir, self.holder)


#: The run directories this process holds: resolved path -> (lock file descriptor, depth).
_HELD: dict[Path, tuple[int, int]] = {}


def _read_holder(fd: int) -> dict[str, object]:
    try:
        holder = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (OSError, ValueError):
        return {}
    return holder if isinstance(holder, dict) else {}


def _lock(run_dir: Path) -> int:
    """Takes ``run_dir``'s lock without waiting; returns the lock file's descriptor."""
    import fcntl

    run_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(run_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _read_holder(fd)
        os.close(fd)
        raise RunDirInUse(run_dir, holder) from None
    except OSError as exc:  # a filesystem without locks: go on, unguarded, and say so
        log.warning("%s cannot be locked (%s); one writer at a time is not enforced", run_dir, exc)
    os.ftruncate(fd, 0)
    _write_all(fd, (json.dumps({"pid": os.getpid(), "host": socket.gethostname()}) + "\n").encode())
    return fd


@contextmanager
def hold_run_dir(run_dir: Path) -> Iterator[None]:
    """Holds ``run_dir``'s lock (``run.lock``) for the duration: one writer per run directory.

    A second process asking for it is refused at once (:class:`RunDirInUse`, naming the
    holder's pid and host); the same process may ask again while it holds it (the command holds
    it while it builds the run, the run while it trains). The lock is the kernel's (``flock``),
    so it ends with the process however that ends, and a killed run's directory is free again.
    Without ``fcntl`` (Windows) nothing is locked.

    Raises:
        RunDirInUse: another process holds the lock.
    """
    key = Path(run_dir).resolve()
    if key in _HELD:
        fd, depth = _HELD[key]
        _HELD[key] = (fd, depth + 1)
    else:
        try:
            fd = _lock(key)
        except ImportError:
            yield
            return
        _HELD[key] = (fd, 1)
    try:
        yield
    finally:
        fd, depth = _HELD[key]
        if depth > 1:
            _HELD[key] = (fd, depth - 1)
        else:
            del _HELD[key]
            os.ftruncate(fd, 0)  # no pid of a process that no longer writes here
            os.close(fd)  # ends the lock


__all__ = [
    "CHECKPOINT_FILE",
    "CLUSTERS_FILE",
    "CONFIG_FILE",
    "EVAL_FILE",
    "EVAL_INFO_FILE",
    "LABELS_FILE",
    "LOCK_FILE",
    "LOGS_DIR",
    "MOVED_SETTINGS",
    "NO_SPREAD_ENVS",
    "REQUIRED_KEYS",
    "RESUME_FREE_KEYS",
    "RETURNS_FILE",
    "RETURN_KEYS",
    "RUN_FILES",
    "STATUSES",
    "SUMMARY_FILE",
    "TASKS_FILE",
    "RunDirInUse",
    "Status",
    "Summary",
    "added_value",
    "atomic_write_bytes",
    "canonical_setting",
    "checkpoint_age",
    "checkpoint_name",
    "commit",
    "differing_settings",
    "file_mode",
    "flat_settings",
    "hold_run_dir",
    "moved_settings",
    "strict_json",
    "write_temp",
]
