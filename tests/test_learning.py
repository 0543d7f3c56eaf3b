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


def test_llirl_reuses_policies_on_revisited_goals(tmp_path):
    """Two goals alternate: CA starts each period from the other goal's policy, LLIRL from the
    policy it trained on the same goal two periods before."""
    goals = np.array([[0.4, 0.4], [-0.4, -0.4]] * 3)
    np.save(tmp_path / "goals.npy", goals)
    jumpstart = {}
    for method in ("llirl", "ca"):
        cfg = compose_config(
            f"method={method}",
            f"schedule.tasks_file={tmp_path / 'goals.npy'}",
            "train.iterations=25",
            "logger=none",
        )
        run = build_run(cfg, tmp_path / method)
        summary = run.train()
        jumpstart[method] = run.state.returns[2:, :3].mean()  # first iterations of revisits
        if method == "llirl":
            assert summary["assignments"] == [1, 2, 1, 2, 1, 2]
    # measured with seed 0: about -67 for LLIRL against -106 for CA
    assert jumpstart["llirl"] > jumpstart["ca"] + 10, jumpstart
