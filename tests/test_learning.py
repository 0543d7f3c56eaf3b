"""CA learns: within one period on a fixed goal the return improves clearly."""

from __future__ import annotations

import numpy as np

from llirl.trainer import build_run
from tests.conftest import compose_config


def test_ca_improves_within_a_period(tmp_path):
    np.save(tmp_path / "goal.npy", np.array([[0.4, -0.3]]))
    cfg = compose_config(
        f"schedule.tasks_file={tmp_path / 'goal.npy'}",
        "train.iterations=40",
        "train.episodes=16",
        "logger=none",
    )
    run = build_run(cfg, tmp_path / "run")
    run.train()
    returns = run.state.returns[0]
    first, last = returns[:5].mean(), returns[-5:].mean()
    # measured with seed 0: about -96 at the start and -62 after 40 iterations
    assert last > first + 20, (first, last)
