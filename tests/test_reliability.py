"""What shared machines do to runs: torn and planted files, umasks, two writers, stale caches,
killed sweeps, full disks. Each test is one promise of docs/reliability.md."""

from __future__ import annotations

import errno
import json
import os
import pickle
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from llirl import codehash
from llirl.config import validate_run_config
from llirl.errors import ConfigError, NoIntactCheckpointError
from llirl.rundir import RunDirInUse, atomic_write_bytes, hold_run_dir
from llirl.storage import read_verified, seal
from llirl.trainer import build_run
from llirl.trainer.checkpoint import (
    checkpoint_paths,
    find_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from llirl.trainer.lifelong import RunPersister
from llirl.trainer.packs import pack_paths
from tests.commands import run_python_m
from tests.conftest import ROOT, compose_config

#: A four-period run of a few seconds, CSV logs included (to check that no row is duplicated).
RUN = ["schedule.num_periods=4", "train.iterations=2", "train.episodes=2", "method=ca",
       "progress=false", "seed=3", "logger=csv"]  # fmt: skip
KILL = "+hydra.callbacks.kill._target_=tests.test_reliability.KillAfterPeriod"
FULL = "+hydra.callbacks.full._target_=tests.test_reliability.FullDiskAtPeriod"


# ------------------------------------------------------------------ callbacks for the jobs
class KillAfterPeriod(Callback):
    """SIGKILLs the job's process right after the run has persisted period ``period`` (1-based);
    only in the job with ``seed`` (any with ``None``); ``group``: the whole process group (a
    sweep and its workers)."""

    def __init__(self, period: int, seed: int | None = None, group: bool = False) -> None:
        self.period, self.seed, self.group = int(period), seed, bool(group)
        self._original: Any = None

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        if self.seed is not None and int(config.seed) != int(self.seed):
            return
        self._original = original = RunPersister.on_period_end
        period, group = self.period, self.group

        def persist_then_die(persister: RunPersister, p: int) -> None:
            original(persister, p)
            if p + 1 == period:
                if group:
                    os.killpg(os.getpgid(0), signal.SIGKILL)
                os.kill(os.getpid(), signal.SIGKILL)

        RunPersister.on_period_end = persist_then_die  # type: ignore[method-assign]

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        if self._original is not None:
            RunPersister.on_period_end = self._original  # type: ignore[method-assign]
            self._original = None


class FullDiskAtPeriod(Callback):
    """The disk is full when the checkpoint of period ``period`` (1-based) is written: its first
    half goes to the temporary file, then the write fails with ENOSPC."""

    def __init__(self, period: int) -> None:
        self.period = int(period)

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        import llirl.rundir as rundir

        write_all, seen, period = rundir._write_all, [0], self.period

        def full_disk(fd: int, data: bytes) -> None:
            if ".checkpoint.pt." in os.readlink(f"/proc/self/fd/{fd}"):
                seen[0] += 1
                if seen[0] == period:
                    write_all(fd, data[: len(data) // 2])
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            write_all(fd, data)

        rundir._write_all = full_disk


# --------------------------------------------------------------------------------- helpers
def cli(*args: str, cache: Path | None = None, **kwargs: Any) -> subprocess.CompletedProcess:
    env = {**os.environ, "HYDRA_FULL_ERROR": "1"}
    if cache is not None:
        env["LLIRL_CACHE_DIR"] = str(cache)
    return run_python_m("pipelines.lifelong", *args, env=env, timeout=300, **kwargs)


def comparable(run_dir: Path) -> tuple[np.ndarray, dict, dict[str, list[str]]]:
    """The returns, the summary (wall time left out) and the CSV logs' steps of a run."""
    summary = json.loads((run_dir / "summary.json").read_text())
    summary.pop("wall_time_s")
    steps = {
        p.name: [line.split(",")[0] for line in p.read_text().splitlines()]
        for p in sorted((run_dir / "logs" / "scalars").rglob("*.csv"))
    }
    return np.load(run_dir / "returns.npy"), summary, steps


def assert_same_run(a: Path, b: Path) -> None:
    ra, sa, la = comparable(a)
    rb, sb, lb = comparable(b)
    assert np.array_equal(ra, rb)
    assert sa == sb
    assert la == lb  # every step once: nothing of a redone period is duplicated
    assert all(len(set(steps)) == len(steps) for steps in lb.values())


def periods_in(path: Path) -> int:
    return read_verified(path)["progress"]["periods_done"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted run the others are compared with."""
    run_dir = tmp_path_factory.mktemp("reference") / "run"
    proc = cli(*RUN, f"hydra.run.dir={run_dir}")
    assert proc.returncode == 0, proc.stderr
    return run_dir


def killed_after(run_dir: Path, period: int, *extra: str) -> None:
    proc = cli(*RUN, *extra, KILL, f"+hydra.callbacks.kill.period={period}",
               f"hydra.run.dir={run_dir}")  # fmt: skip
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert json.loads((run_dir / "summary.json").read_text())["periods_done"] == period


# ------------------------------------------------------------------------ 1. the ring
def test_the_checkpoint_ring_keeps_the_newest_first(tmp_path):
    for period in range(1, 5):
        save_checkpoint(tmp_path, {"progress": {"periods_done": period}}, keep=3)
    ring = checkpoint_paths(tmp_path)
    assert [p.name for p in ring] == ["checkpoint.pt", "checkpoint.1.pt", "checkpoint.2.pt"]
    assert [periods_in(p) for p in ring] == [4, 3, 2]
    # a gap (a kill between two renames) is closed up, in order
    (tmp_path / "checkpoint.1.pt").unlink()
    save_checkpoint(tmp_path, {"progress": {"periods_done": 5}}, keep=3)
    assert [periods_in(p) for p in checkpoint_paths(tmp_path)] == [5, 4, 2]
    # fewer kept: the oldest go
    save_checkpoint(tmp_path, {"progress": {"periods_done": 6}}, keep=1)
    assert [(p.name, periods_in(p)) for p in checkpoint_paths(tmp_path)] == [("checkpoint.pt", 6)]
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("value", ["0", "-1"])
def test_checkpoint_keep_below_one_is_refused_naming_the_setting(value):
    with pytest.raises(ConfigError, match=r"checkpoint\.keep: must be >= 1"):
        validate_run_config(compose_config(*RUN, f"checkpoint.keep={value}"))
    with pytest.raises(Exception, match=r"checkpoint\.keep"):  # the schema: an integer
        compose_config(*RUN, "checkpoint.keep=1.5")


@pytest.mark.parametrize(
    "damage",
    [
        pytest.param("truncated", marks=pytest.mark.slow),
        "random bytes",
        pytest.param("torn chunk", marks=pytest.mark.slow),  # its unit twin: tests/test_packs.py
    ],
)
def test_a_damaged_newest_checkpoint_resumes_from_the_one_before_bit_identically(
    tmp_path, reference, damage
):
    run_dir = tmp_path / "run"
    killed_after(run_dir, 3)
    newest = run_dir / "checkpoint.pt"
    data = newest.read_bytes()
    if damage == "truncated":
        newest.write_bytes(data[: len(data) // 3])
    elif damage == "torn chunk":  # the last chunk appended for period 3 was cut short
        pack = pack_paths(run_dir)[-1]
        pack.write_bytes(pack.read_bytes()[:-10])
    else:
        newest.write_bytes(np.random.default_rng(0).bytes(len(data)))
    proc = cli(*RUN, "resume=true", f"hydra.run.dir={run_dir}")
    assert proc.returncode == 0, proc.stderr
    said = proc.stdout + proc.stderr
    assert f"checkpoint {newest} cannot be used" in said
    assert "checkpoint.1.pt (after period 2)" in said and "Traceback" not in said
    assert (run_dir / "checkpoint.pt.damaged").exists()
    assert_same_run(reference, run_dir)


def test_no_intact_checkpoint_is_refused_naming_the_files_and_the_choices(tmp_path):
    run_dir = tmp_path / "run"
    killed_after(run_dir, 2)
    (run_dir / "checkpoint.pt").write_bytes(b"")
    (run_dir / "checkpoint.1.pt").write_bytes(b"\x00" * 100)
    proc = cli(*RUN, "resume=true", f"hydra.run.dir={run_dir}")
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert f"no intact checkpoint in {run_dir}" in proc.stderr
    assert "checkpoint.pt: empty" in proc.stderr and "checkpoint.1.pt: not a file" in proc.stderr
    assert "overwrite=true starts the run over" in proc.stderr


# -------------------------------------------------------------------- 2. never code
class Planted:
    """Unpickling it runs ``touch <marker>``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return os.system, (f"touch {self.marker}",)


def planted_bytes(marker: Path, sealed: bool) -> bytes:
    """A pickle that runs a command when loaded: bare, or behind a valid header and checksum
    (whoever can write the file can compute those)."""
    if not sealed:
        return pickle.dumps(Planted(marker))
    import io

    buf = io.BytesIO()
    torch.save({"format": 2, "progress": Planted(marker)}, buf)
    return seal(buf.getvalue())


@pytest.mark.parametrize("sealed", [False, True], ids=["bare pickle", "valid checksum"])
def test_a_planted_checkpoint_never_runs(tmp_path, sealed):
    armed = tmp_path / "armed"
    pickle.loads(pickle.dumps(Planted(armed)))  # the payload does run a command when unpickled
    assert armed.exists()
    marker = tmp_path / "ran"
    (tmp_path / "checkpoint.pt").write_bytes(planted_bytes(marker, sealed))
    with pytest.raises(NoIntactCheckpointError) as refused:
        load_checkpoint(tmp_path)
    assert not marker.exists()
    reason = "refused: it asks to run code" if sealed else "not a file this program wrote"
    assert reason in str(refused.value) and "checkpoint.pt" in str(refused.value)


def test_a_planted_checkpoint_is_refused_by_the_command(tmp_path):
    run_dir = tmp_path / "run"
    killed_after(run_dir, 1)
    marker = tmp_path / "ran"
    (run_dir / "checkpoint.pt").write_bytes(planted_bytes(marker, sealed=True))
    proc = cli(*RUN, "resume=true", f"hydra.run.dir={run_dir}")
    assert proc.returncode == 2 and not marker.exists()
    assert "refused: it asks to run code" in proc.stderr and "posix.system" in proc.stderr
    assert "nothing in it was run" in proc.stderr and "Traceback" not in proc.stderr


# ---------------------------------------------------------------------------- 3. umask
@pytest.mark.parametrize(("umask", "mode"), [(0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_give_the_mode_open_gives(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        atomic_write_bytes(tmp_path / "new", b"x")
        (tmp_path / "kept").write_bytes(b"")
        (tmp_path / "kept").chmod(0o640)
        atomic_write_bytes(tmp_path / "kept", b"y")  # an existing file keeps its mode, as open()
    finally:
        os.umask(old)
    assert (tmp_path / "new").stat().st_mode & 0o777 == mode
    assert (tmp_path / "kept").stat().st_mode & 0o777 == 0o640


def test_every_file_of_a_run_follows_the_umask(tmp_path):
    run_dir = tmp_path / "run"
    proc = cli(*RUN, "eval.every=2", f"hydra.run.dir={run_dir}",
               umask=0o027)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    files = {p.relative_to(run_dir).as_posix(): p.stat().st_mode & 0o777
             for p in run_dir.rglob("*") if p.is_file()}  # fmt: skip
    written = ["summary.json", "returns.npy", "tasks.npy", "labels.npy", "eval.npy", "eval.json",
               "checkpoint.pt", "checkpoint.1.pt", "config.yaml", "run.lock"]  # fmt: skip
    assert set(written) <= set(files), set(written) - set(files)
    assert {name: m for name, m in files.items() if m != 0o640} == {}


# ------------------------------------------------------------------------ 4. one writer
def hold_in_another_process(run_dir: Path) -> subprocess.Popen:
    code = (f"from llirl.rundir import hold_run_dir\nimport time\n"
            f"with hold_run_dir({str(run_dir)!r}):\n    print('held', flush=True)\n"
            f"    time.sleep(300)\n")  # fmt: skip
    holder = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                              text=True)  # fmt: skip
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    return holder


def test_a_second_writer_is_refused_and_a_stale_lock_taken_over(tmp_path):
    run_dir = tmp_path / "run"
    holder = hold_in_another_process(run_dir)
    try:
        with pytest.raises(RunDirInUse, match=rf"process {holder.pid} on "), hold_run_dir(run_dir):
            pass
        started = time.monotonic()
        proc = cli(*RUN, "resume=true", f"hydra.run.dir={run_dir}")
        assert proc.returncode == 3 and time.monotonic() - started < 60
        assert f"process {holder.pid} on {socket.gethostname()} is writing it" in proc.stderr
        assert not (run_dir / "summary.json").exists()  # refused before writing anything
    finally:
        holder.kill()  # the holder is gone: the kernel drops its lock, the file stays
        holder.wait()
    assert f'"pid": {holder.pid}' in (run_dir / "run.lock").read_text()
    proc = cli(*RUN, "resume=true", f"hydra.run.dir={run_dir}")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "complete"


def test_the_lock_is_reentrant_within_a_process(tmp_path):
    with hold_run_dir(tmp_path), hold_run_dir(tmp_path / "." / ""):
        assert f'"pid": {os.getpid()}' in (tmp_path / "run.lock").read_text()
    holder = hold_in_another_process(tmp_path)  # released: another process takes it
    holder.kill()
    holder.wait()


# ------------------------------------------------------------------ 5. the pre-training cache
ROBUST = [*RUN[1:3], "method=robust", "method.pretrain_iterations=2", "logger=none",
          "schedule.num_periods=1", "eval.every=0"]  # fmt: skip


def robust_run(tmp_path: Path, name: str) -> dict:
    """A one-period Robust run with its cache in ``tmp_path/cache``; its pre-training info."""
    cfg = compose_config(*ROBUST, f"method.pretrain_cache_dir={tmp_path / 'cache'}")
    run = build_run(cfg, tmp_path / name)
    run.train()
    return run.method.pretrain_info


def test_changed_pretraining_code_is_not_served_from_the_cache(tmp_path, monkeypatch):
    assert robust_run(tmp_path, "a")["pretrain_cached"] is False
    assert robust_run(tmp_path, "b")["pretrain_cached"] is True
    source = codehash.module_source

    def edited(name: str) -> bytes:
        return source(name) + (b"\n# changed\n" if name == "llirl.objectives.reinforce" else b"")

    monkeypatch.setattr(codehash, "module_source", edited)
    codehash._digest.cache_clear()
    try:
        assert robust_run(tmp_path, "c")["pretrain_cached"] is False
    finally:
        codehash._digest.cache_clear()
    assert len(list((tmp_path / "cache").iterdir())) == 2


def test_the_pretraining_code_is_what_trains_the_policy(tmp_path):
    run = build_run(compose_config(*ROBUST, "method.pretrain_cache=false"), tmp_path)
    seen: set[str] = set()
    todo = list(run.method.code_modules())
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(codehash.imported_modules(name))
    for needed in ("llirl.methods.robust", "llirl.methods.pretrained", "llirl.trainer.lifelong",
                   "llirl.trainer.build", "llirl.objectives.reinforce", "llirl.policies.gaussian",
                   "llirl.envs.navigation", "llirl.collectors.episodes"):  # fmt: skip
        assert needed in seen, needed
    # LLIRL's own code does not train the universal policy: changing it keeps the cache
    assert not [m for m in seen if m.startswith(("llirl.mixture", "llirl.methods.llirl"))]


@pytest.mark.parametrize("damage", ["truncated", "planted"])
def test_a_damaged_cache_file_is_pretrained_again_and_replaced(tmp_path, damage, caplog):
    robust_run(tmp_path, "a")
    (path,) = (tmp_path / "cache").iterdir()
    marker = tmp_path / "ran"
    data = path.read_bytes()
    (tmp_path / "a.pt").write_bytes(data)
    path.write_bytes(data[:100] if damage == "truncated" else planted_bytes(marker, sealed=True))
    assert robust_run(tmp_path, "b")["pretrain_cached"] is False and not marker.exists()
    assert f"cached universal policy {path} is not used" in caplog.text
    replaced, before = read_verified(path), read_verified(tmp_path / "a.pt")
    assert all(torch.equal(replaced["policy"][k], v) for k, v in before["policy"].items())
    assert robust_run(tmp_path, "c")["pretrain_cached"] is True


# ----------------------------------------------------------------- 6. a killed sweep
SWEEP = ["-m", "schedule.num_periods=3", "train.iterations=2", "train.episodes=2", "method=ca",
         "progress=false", "logger=csv", "seed=0,1,2"]  # fmt: skip


def job(seed: int) -> str:
    """The folder of SWEEP's job of ``seed`` (named after what the job sets)."""
    return (f"logger-csv_method-ca_schedule.num_periods-3_seed-{seed}_train.episodes-2_"
            "train.iterations-2")  # fmt: skip


def contract_bytes(run_dir: Path) -> dict[str, bytes]:
    names = ["summary.json", "returns.npy", "checkpoint.pt", "checkpoint.1.pt", "config.yaml"]
    logs = [p.relative_to(run_dir).as_posix() for p in (run_dir / "logs").rglob("*.csv")]
    return {name: (run_dir / name).read_bytes() for name in [*names, *logs]}


def status(run_dir: Path) -> str | None:
    try:
        return json.loads((run_dir / "summary.json").read_text())["status"]
    except FileNotFoundError:
        return None


def continue_killed_sweep(tmp_path: Path, *launcher: str, kill: list[str]) -> None:
    """Runs the sweep to the end, then again killed where ``kill`` says, then the same command
    with ``resume=true``; checks that the result is the uninterrupted sweep's."""
    ref, swept = tmp_path / "ref", tmp_path / "sweep"
    proc = cli(*SWEEP, *launcher, f"hydra.sweep.dir={ref}")
    assert proc.returncode == 0, proc.stderr
    proc = cli(*SWEEP, *launcher, *kill, f"hydra.sweep.dir={swept}", start_new_session=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    time.sleep(0.5)  # the group is gone: no worker writes on
    before = {d.name: status(d) for d in sorted(swept.iterdir()) if d.is_dir()}
    assert "complete" in before.values() and before.get(job(2)) != "complete", before
    finished = {n: contract_bytes(swept / n) for n, s in before.items() if s == "complete"}
    proc = cli(*SWEEP, *launcher, "resume=true", f"hydra.sweep.dir={swept}")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("already complete") == len(finished)
    for seed in (0, 1, 2):
        assert_same_run(ref / job(seed), swept / job(seed))
    for name, files in finished.items():  # finished runs were not redone
        assert contract_bytes(swept / name) == files


@pytest.mark.slow  # killing and resuming one run is in the default suite (tests/test_resume.py)
def test_a_killed_sweep_continues_with_one_command(tmp_path):
    # seed 1 is killed after its second period: 0 is done, 1 interrupted, 2 never started
    continue_killed_sweep(tmp_path, kill=[KILL, "+hydra.callbacks.kill.period=2",
                                          "+hydra.callbacks.kill.seed=1"])  # fmt: skip


@pytest.mark.slow
def test_a_killed_joblib_sweep_continues_with_one_command(tmp_path):
    # two workers; the job of seed 2 starts when one of the others is done and kills the whole
    # sweep, workers included, after its second period
    continue_killed_sweep(
        tmp_path, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
        kill=[KILL, "+hydra.callbacks.kill.period=2", "+hydra.callbacks.kill.seed=2",
              "+hydra.callbacks.kill.group=true"],
    )  # fmt: skip


# ------------------------------------------------------------------------ 7. a full disk
def test_a_full_disk_while_a_checkpoint_is_written_stops_the_run_cleanly(tmp_path, reference):
    run_dir = tmp_path / "run"
    proc = cli(*RUN, FULL, "+hydra.callbacks.full.period=3", f"hydra.run.dir={run_dir}")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert (f"error: could not write {run_dir / 'checkpoint.pt'}: No space left on device; the run "
            "stops and the checkpoints on disk are unchanged (the newest holds period 2)"
            ) in proc.stderr  # fmt: skip
    assert "resume with: python -m pipelines.lifelong" in proc.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "failed" and "No space left on device" in summary["error"]
    assert [periods_in(p) for p in checkpoint_paths(run_dir)] == [2, 1]
    assert not [p for p in run_dir.iterdir() if p.name.endswith(".tmp")]
    assert find_checkpoint(run_dir).skipped == ()
    proc = cli(*RUN, "resume=true", f"hydra.run.dir={run_dir}")  # space freed: it goes on
    assert proc.returncode == 0, proc.stderr
    assert_same_run(reference, run_dir)
