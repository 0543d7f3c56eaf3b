"""Hydra launchers: local parallel sweeps (joblib, Ray) and the Slurm configuration."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch
from hydra.core.utils import JobReturn
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from tests.conftest import ROOT, TINY
from tests.test_presets import compose_with_hydra

THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
PROBE = "+hydra.callbacks.threads._target_=tests.test_launchers.ThreadProbe"


class ThreadProbe(Callback):
    """Writes the thread settings a job ran with into ``threads.json`` of its run directory.

    Added to a sweep from the command line (``PROBE``); Hydra calls it in the job's own process,
    so it sees what the launcher gave that process.
    """

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        probe = {var: os.environ.get(var) for var in THREAD_VARS}
        probe["torch_threads"] = torch.get_num_threads()
        out = Path(config.hydra.runtime.output_dir) / "threads.json"
        out.write_text(json.dumps(probe))


def sweep(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    # no thread settings inherited from this shell: the launcher has to provide them
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS} | {"HYDRA_FULL_ERROR": "1"}
    return subprocess.run(
        [sys.executable, "-m", "pipelines.lifelong", "-m", *TINY, "progress=false", *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def run_dirs(sweep_dir: Path) -> list[Path]:
    return sorted(p.parent for p in sweep_dir.rglob("summary.json"))


@pytest.mark.slow  # a sweep through the CLI runs in the default suite too (tests/test_cli.py)
def test_joblib_sweep_runs_in_parallel_one_thread_each_then_reports(tmp_path):
    sweep_dir = tmp_path / "sweep"
    proc = sweep("hydra/launcher=joblib", "method=llirl,ca", "seed=0,1", PROBE,
                 f"hydra.sweep.dir={sweep_dir}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Joblib.Parallel" in proc.stderr + proc.stdout
    dirs = run_dirs(sweep_dir)
    assert len(dirs) == 4
    done = {}
    for d in dirs:
        summary = json.loads((d / "summary.json").read_text())
        assert summary["status"] == "complete"
        done[(summary["method"], summary["seed"])] = d
        # each job's folder is named after what it sets (hydra.job.override_dirname)
        name = f"method-{summary['method']}_schedule.num_periods-2_seed-{summary['seed']}"
        assert d.name == f"logger-none_{name}_train.episodes-4_train.iterations-3"
        # each job got one thread in every pool: torch's (threads: 1) and the OpenMP/BLAS ones,
        # which loky sets to cores // n_jobs = 1 with n_jobs = -1 (one job per core)
        probe = json.loads((d / "threads.json").read_text())
        assert probe["torch_threads"] == 1
        assert all(probe[var] == "1" for var in THREAD_VARS), probe
    assert set(done) == {("llirl", 0), ("llirl", 1), ("ca", 0), ("ca", 1)}

    out = tmp_path / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.report", f"runs=[{sweep_dir}]", f"out={out}"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    table = (out / "table.md").read_text()
    assert "| ca |" in table and "| llirl |" in table  # one row per method of the sweep


def test_slurm_launchers_compose_without_slurm():
    plugin = compose_with_hydra("hydra/launcher=submitit_slurm")
    launcher = plugin.hydra.launcher
    assert (
        launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    )
    assert launcher.timeout_min == 60 and launcher.tasks_per_node == 1
    assert launcher.submitit_folder == f"{plugin.hydra.sweep.dir}/.submitit/%j"

    ours = compose_with_hydra("hydra/launcher=slurm", "hydra.launcher.partition=cpu").hydra.launcher
    assert ours._target_ == launcher._target_
    assert set(ours) == set(launcher)  # every key of the plugin's, none added
    assert ours.cpus_per_task == 1 and ours.partition == "cpu" and ours.mem_gb == 4
    assert "export OMP_NUM_THREADS=1" in ours.setup


def test_ray_launcher_composes_by_name():
    launcher = compose_with_hydra("hydra/launcher=ray").hydra.launcher
    assert launcher._target_ == "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"
    assert launcher.ray.init.address is None  # null: start a local Ray instance


@pytest.mark.slow
def test_ray_sweep_on_a_local_instance(tmp_path):
    pytest.importorskip("ray")
    sweep_dir = tmp_path / "sweep"
    proc = sweep(
        "hydra/launcher=ray",
        "+hydra.launcher.ray.init.num_cpus=2",
        "+hydra.launcher.ray.init.include_dashboard=false",
        "+hydra.launcher.ray.remote.num_cpus=1",
        "method=ca",
        "seed=0,1",
        PROBE,
        f"hydra.sweep.dir={sweep_dir}",
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    dirs = run_dirs(sweep_dir)
    assert len(dirs) == 2
    for d in dirs:
        assert json.loads((d / "summary.json").read_text())["status"] == "complete"
        probe = json.loads((d / "threads.json").read_text())
        assert probe["torch_threads"] == 1 and probe["OMP_NUM_THREADS"] == "1"
