"""Experiment presets (``conf/experiment/``): each composes, and so does every job of its sweep."""

from __future__ import annotations

import itertools
import json
import os

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from llirl.commandline import group_options
from llirl.config import validate_run_config
from llirl.methods.registry import METHODS
from tests.commands import run_python_m
from tests.conftest import CONF

PRESETS = group_options(CONF, "experiment")
PAPER = {"paper_nav_goal": "navigation/goal", "paper_nav_puddle": "navigation/puddle",
         "paper_nav_both": "navigation/both"}  # fmt: skip
FIVE_METHODS = list(METHODS)
#: The locomotion presets: env, and iterations per period of the authors' scripts.
PAPER_LOCOMOTION = {
    "paper_hopper": ("locomotion/hopper_vel", 200),
    "paper_halfcheetah": ("locomotion/halfcheetah_vel", 500),
    "paper_ant": ("locomotion/ant_vel", 500),
}


def compose_with_hydra(*overrides: str) -> DictConfig:
    """The configuration ``python -m pipelines.lifelong <overrides>`` runs, with its ``hydra``."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides), return_hydra_config=True)


def sweep_jobs(cfg: DictConfig) -> list[list[str]]:
    """The overrides of each job of ``hydra.sweeper.params`` (the basic sweeper's product)."""
    params = OmegaConf.to_container(cfg.hydra.sweeper.params)
    assert isinstance(params, dict) and params
    keys = list(params)
    values = [str(params[k]).split(",") for k in keys]
    return [
        [f"{k}={v}" for k, v in zip(keys, combo, strict=True)]
        for combo in itertools.product(*values)
    ]


def test_the_presets_are_there():
    assert set(PRESETS) >= {*PAPER, *PAPER_LOCOMOTION, "cluster_study"}


@pytest.mark.parametrize("preset", PRESETS)
def test_every_job_of_every_preset_composes_and_validates(preset):
    cfg = compose_with_hydra(f"+experiment={preset}")
    # the sweep folder is named after the preset, one sub-folder per job
    assert f"multirun/{preset}/" in str(cfg.hydra.sweep.dir)
    assert cfg.hydra.sweep.subdir
    jobs = sweep_jobs(cfg)
    assert len(jobs) >= 2
    for job in jobs:
        job_cfg = compose_with_hydra(f"+experiment={preset}", *job)
        validate_run_config(job_cfg)
        assert job_cfg.hydra.runtime.choices.experiment == preset


@pytest.mark.parametrize("preset", sorted(PAPER))
def test_paper_presets_follow_the_protocol(preset):
    cfg = compose_with_hydra(f"+experiment={preset}")
    assert cfg.env.name == PAPER[preset]
    assert (cfg.schedule.num_periods, cfg.train.iterations, cfg.train.episodes) == (50, 100, 16)
    assert cfg.seed == 0
    assert str(cfg.hydra.sweeper.params.method).split(",") == FIVE_METHODS


@pytest.mark.parametrize("preset", sorted(PAPER_LOCOMOTION))
def test_locomotion_presets_follow_the_protocol_with_ppo(preset):
    cfg = compose_with_hydra(f"+experiment={preset}")
    env, iterations = PAPER_LOCOMOTION[preset]
    assert cfg.env.name == env and cfg.learner.name == "ppo"
    assert (cfg.schedule.num_periods, cfg.train.iterations, cfg.train.episodes) == (
        50,
        iterations,
        16,
    )
    assert str(cfg.hydra.sweeper.params.method).split(",") == FIVE_METHODS


def test_cluster_study_sweeps_zeta_from_one_cluster_up():
    cfg = compose_with_hydra("+experiment=cluster_study")
    assert cfg.method.name == "llirl" and cfg.env.name == "navigation/goal"
    zetas = [float(z) for z in str(cfg.hydra.sweeper.params["method.zeta"]).split(",")]
    assert zetas[0] == 0.0 and zetas == sorted(zetas) and len(zetas) == 6


def test_a_preset_sweep_runs_into_named_folders(tmp_path):
    """The paper preset's sweep, shrunk: runs land in ``<sweep dir>/<method>/seed_<seed>``."""
    proc = run_python_m(
        "pipelines.lifelong", "-m", "+experiment=paper_nav_goal", "method=ca,llirl", "seed=0,1",
        "schedule.num_periods=1", "train.iterations=2", "train.episodes=2", "logger=none",
        f"hydra.sweep.dir={tmp_path}", env={**os.environ, "HYDRA_FULL_ERROR": "0"}, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    for method, seed in itertools.product(["ca", "llirl"], [0, 1]):
        summary = json.loads((tmp_path / method / f"seed_{seed}" / "summary.json").read_text())
        assert summary["status"] == "complete"
        assert (summary["method"], summary["seed"], summary["num_periods"]) == (method, seed, 1)


def test_unknown_preset_lists_the_presets(tmp_path):
    proc = run_python_m("pipelines.lifelong", "+experiment=paper_nav_typo",
                        f"hydra.run.dir={tmp_path}", timeout=120)  # fmt: skip
    assert proc.returncode == 2
    assert "experiment" in proc.stderr and "paper_nav_typo" in proc.stderr
    assert all(p in proc.stderr for p in PRESETS)
    assert not (tmp_path / "summary.json").exists()
