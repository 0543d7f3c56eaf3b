"""Robust: domain-randomised pre-training, the restart protocol and the pre-training cache."""

from __future__ import annotations

import numpy as np
import torch

from llirl.trainer import build_run
from tests.conftest import TINY, compose_config, returns_before_and_after_pretraining


def robust(tmp_path, name, *extra):
    cfg = compose_config(*TINY, "method=robust", "method.pretrain_iterations=5",
                         f"method.pretrain_cache_dir={tmp_path / 'cache'}", *extra)  # fmt: skip
    run = build_run(cfg, tmp_path / name)
    return run, run.train()


def test_robust_end_to_end_and_restart(tmp_path):
    run, s = robust(tmp_path, "a")
    assert s["status"] == "complete" and s["method"] == "robust"
    assert s["pretrain_env_steps"] > 0 and s["pretrain_wall_time_s"] >= 0
    assert s["env_steps"] > s["pretrain_env_steps"]  # the total includes pre-training
    # every period starts from the universal policy
    universal = run.method.universal
    assert not all(torch.equal(universal[k], v) for k, v in run.actor.state_dict().items())
    assert np.load(tmp_path / "a/returns.npy").shape == (2, 3)


def test_cache_hit_gives_identical_runs(tmp_path):
    run_a, a = robust(tmp_path, "a")
    run_b, b = robust(tmp_path, "b")
    assert not run_a.method.pretrain_info["pretrain_cached"]
    assert run_b.method.pretrain_info["pretrain_cached"]
    assert np.array_equal(np.load(tmp_path / "a/returns.npy"), np.load(tmp_path / "b/returns.npy"))
    assert a["pretrain_env_steps"] == b["pretrain_env_steps"]
    run_c, _ = robust(tmp_path, "c", "method.pretrain_cache=false")
    assert not run_c.method.pretrain_info["pretrain_cached"]
    assert np.array_equal(np.load(tmp_path / "a/returns.npy"), np.load(tmp_path / "c/returns.npy"))


def test_pretraining_leaves_the_evaluation_streams_alone(tmp_path):
    ca = build_run(compose_config(*TINY, "method=ca"), tmp_path / "ca").train()
    _, rb = robust(tmp_path, "rb")
    assert ca["tasks"] == rb["tasks"]


def test_pretraining_improves_the_return_on_random_tasks(tmp_path):
    before, after = returns_before_and_after_pretraining(
        tmp_path, "method=robust", "method.pretrain_iterations=40"
    )
    # measured: about -92 before and -68 after 40 iterations
    assert after > before + 10, (before, after)
