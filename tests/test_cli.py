"""The command line, run as a user runs it (subprocesses)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from llirl.methods.registry import METHODS
from tests.commands import run_python_m
from tests.conftest import ROOT, TINY


def lifelong(*args: str, timeout: int = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    return run_python_m("pipelines.lifelong", *args, env=env, timeout=timeout)


def test_command_writes_the_contract_files(tmp_path):
    tiny = [o for o in TINY if not o.startswith("logger")]
    proc = lifelong(*tiny, f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["num_periods"] == 2
    assert np.load(tmp_path / "returns.npy").shape == (2, 3)
    assert (tmp_path / "config.yaml").is_file()
    scalars = tmp_path / "logs" / "scalars"
    for name in ("train/return.csv", "train/loss.csv"):
        lines = (scalars / name).read_text().strip().splitlines()
        assert lines[0] == "step,value" and len(lines) == 1 + 6, name  # one row per iteration
    assert "mean return" in proc.stdout
    log = (tmp_path / "lifelong.log").read_text()  # the run's lines are in its log
    assert "mean return" in log and "status complete" in log
    # a line per period, and once what LLIRL's auto settings became (the summary's resolved)
    returns = np.load(tmp_path / "returns.npy")
    for period in (1, 2):
        line = next(x for x in log.splitlines() if f"period {period} of 2 (task [" in x)
        assert f"return {returns[period - 1].mean():.2f} over its iterations" in line, line
        assert f"cluster {summary['assignments'][period - 1]} of " in line, line
    settings = next(x for x in log.splitlines() if "settings on this env: " in x)
    assert f"model {summary['resolved']['model']}, " in settings
    assert "period 1 of 2" not in proc.stderr + proc.stdout  # the terminal keeps its bar only


def test_unknown_names_list_the_valid_ones(tmp_path):
    proc = lifelong("method=nope", f"hydra.run.dir={tmp_path}")
    assert proc.returncode != 0 and "ca" in proc.stderr and "nope" in proc.stderr
    proc = lifelong("env=navigation/maze", f"hydra.run.dir={tmp_path}")
    assert proc.returncode != 0 and "navigation/goal" in proc.stderr
    proc = lifelong("schedule=iidd", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2 and "schedule: unknown option 'iidd'" in proc.stderr
    assert "recurring" in proc.stderr
    assert not (tmp_path / "summary.json").exists()


def test_bad_value_exits_nonzero_naming_the_setting(tmp_path):
    proc = lifelong(*TINY, "train.episodes=0", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2
    assert "train.episodes" in proc.stderr and ">= 1" in proc.stderr
    assert not (tmp_path / "summary.json").exists()


def test_multirun_over_seeds(tmp_path):
    proc = lifelong("-m", *TINY, "env=navigation/goal", "seed=0,1", f"hydra.sweep.dir={tmp_path}",
                    "progress=false")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    jobs = [f"env-navigation.goal_logger-none_schedule.num_periods-2_seed-{i}_train.episodes-4_"
            "train.iterations-3" for i in (0, 1)]  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == jobs  # named by the grid
    summaries = [json.loads((tmp_path / job / "summary.json").read_text()) for job in jobs]
    assert [s["seed"] for s in summaries] == [0, 1]
    assert all(s["status"] == "complete" for s in summaries)


@pytest.mark.slow
def test_default_command_runs_llirl_with_full_sizes(tmp_path):
    proc = lifelong("schedule.num_periods=3", f"hydra.run.dir={tmp_path}", timeout=600)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["method"] == "llirl" and summary["env"] == "navigation/goal"
    assert summary["iterations"] == 100 and summary["episodes"] == 16
    assert summary["status"] == "complete" and len(summary["assignments"]) == 3


@pytest.mark.slow
def test_all_five_methods_in_one_sweep(tmp_path):
    env = {**os.environ, "LLIRL_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.lifelong", "-m", f"method={','.join(METHODS)}",
         *TINY, "progress=false", f"hydra.sweep.dir={tmp_path}"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    jobs = [f"logger-none_method-{m}_schedule.num_periods-2_train.episodes-4_train.iterations-3"
            for m in METHODS]  # fmt: skip
    summaries = [json.loads((tmp_path / job / "summary.json").read_text()) for job in jobs]
    assert [s["method"] for s in summaries] == list(METHODS)
    assert all(s["status"] == "complete" for s in summaries)
    pretrained = [s for s in summaries if s["method"] in ("robust", "adaptive", "maml")]
    assert len(pretrained) == 3 and all(s["pretrain_env_steps"] > 0 for s in pretrained)
