"""The reference loop (llirl/trainer/reference.py) against method=llirl: the same returns
and clusters, bit for bit, so each documents and checks the other."""

from __future__ import annotations

import numpy as np
import pytest

from llirl.trainer import build_run
from llirl.trainer.reference import run_llirl
from tests.conftest import compose_config

TINY = ["train.iterations=3", "train.episodes=4", "eval.every=0", "logger=none"]


@pytest.mark.parametrize(
    "overrides",
    [
        # i.i.d. goals; recurring goals (revisits: the start comparison and the graft run)
        ["schedule.num_periods=3"],
        ["schedule=recurring", "schedule.num_tasks=2", "schedule.num_periods=5"],
        # the env's own explorer and Gaussian noise (Type II), and the paper's literal settings
        ["env=navigation/puddle", "schedule.num_periods=3"],
        ["method=llirl_literal", "schedule=recurring", "schedule.num_tasks=2",
         "schedule.num_periods=4"],
    ],
)  # fmt: skip
def test_reference_loop_learns_what_the_hooks_learn(tmp_path, overrides):
    cfg = compose_config(*TINY, *overrides)
    run = build_run(cfg, tmp_path)
    summary = run.train()
    hooks = np.load(tmp_path / "returns.npy")
    reference = run_llirl(compose_config(*TINY, *overrides))
    assert np.array_equal(reference.returns, hooks)  # bit for bit
    assert [c + 1 for c in reference.assignments] == summary["assignments"]
    assert reference.starts == run.method.inference.starts
