"""The lifelong run built from the real conf/: contract files, determinism, tasks, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from llirl.errors import ConfigError
from llirl.trainer import build_run
from tests.conftest import TINY, compose_config

SUMMARY_KEYS = {
    "method", "env", "seed", "num_periods", "iterations", "episodes", "mean_return", "se_return",
    "jumpstart_return", "final_return", "num_clusters", "assignments", "tasks", "env_steps",
    "wall_time_s", "status",
}  # fmt: skip


def run_tiny(tmp_path, *overrides: str):
    run = build_run(compose_config(*TINY, *overrides), tmp_path)
    return run, run.train()


def test_contract_files_and_statistics(tmp_path):
    run, summary = run_tiny(tmp_path, "method=ca")
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == summary
    assert set(on_disk) >= SUMMARY_KEYS
    returns = np.load(tmp_path / "returns.npy")
    assert returns.shape == (2, 3) and np.isfinite(returns).all()
    assert on_disk["status"] == "complete"
    assert on_disk["method"] == "ca" and on_disk["env"] == "navigation/goal"
    assert on_disk["num_clusters"] is None and on_disk["assignments"] is None
    assert on_disk["mean_return"] == pytest.approx(returns.mean())
    per_period = returns.mean(1)
    assert on_disk["se_return"] == pytest.approx(per_period.std(ddof=1) / np.sqrt(2))
    assert on_disk["jumpstart_return"] == pytest.approx(returns[:, 0].mean())
    assert on_disk["final_return"] == pytest.approx(returns[:, -1].mean())
    assert len(on_disk["tasks"]) == 2 and len(on_disk["tasks"][0]) == 2
    assert 0 < on_disk["env_steps"] <= 2 * 3 * 4 * 100
    assert on_disk["env_steps"] == run.collector.frames


def test_same_seed_same_returns(tmp_path):
    _, a = run_tiny(tmp_path / "a", "seed=3")
    _, b = run_tiny(tmp_path / "b", "seed=3")
    _, c = run_tiny(tmp_path / "c", "seed=4")
    ra, rb, rc = (np.load(tmp_path / d / "returns.npy") for d in "abc")
    assert np.array_equal(ra, rb) and a["tasks"] == b["tasks"]
    assert a["assignments"] == b["assignments"]
    assert (tmp_path / "a/clusters.jsonl").read_text().count("\n") == 2
    assert not np.array_equal(ra, rc) and a["tasks"] != c["tasks"]


@pytest.mark.parametrize("env", ["navigation/puddle", "navigation/both"])
def test_other_navigation_types_run(tmp_path, env):
    _, summary = run_tiny(tmp_path, f"env={env}")
    assert summary["status"] == "complete" and summary["env"] == env
    assert len(summary["tasks"][0]) == {"navigation/puddle": 6, "navigation/both": 8}[env]


def test_tasks_file_is_used_in_order(tmp_path):
    tasks = np.array([[0.1, 0.1], [0.2, -0.2], [-0.3, 0.3]])
    np.savetxt(tmp_path / "tasks.csv", tasks, delimiter=",")
    overrides = [o for o in TINY if not o.startswith("schedule.num_periods")]
    cfg = compose_config(*overrides, f"schedule.tasks_file={tmp_path / 'tasks.csv'}")
    run = build_run(cfg, tmp_path / "run")
    summary = run.train()
    assert summary["num_periods"] == 3  # T defaults to the file's rows
    assert np.allclose(summary["tasks"], tasks)
    cfg = compose_config(
        *overrides, f"schedule.tasks_file={tmp_path / 'tasks.csv'}", "schedule.num_periods=2"
    )
    assert build_run(cfg, tmp_path / "run2").state.num_periods == 2


def _write_bad_files(tmp_path):
    np.save(tmp_path / "wide.npy", np.zeros((3, 5)))
    np.save(tmp_path / "nan.npy", np.array([[0.1, np.inf]]))
    np.save(tmp_path / "ok.npy", np.zeros((2, 2)))


BAD = [
    ("schedule.num_periods=0", "schedule.num_periods"),
    ("schedule.num_periods=-3", "schedule.num_periods"),
    ("train.iterations=0", "train.iterations"),
    ("train.episodes=0", "train.episodes"),
    ("learner.optimizer.lr=0", "learner.optimizer.lr"),
    ("learner.optimizer.lr=-0.1", "learner.optimizer.lr"),
    ("learner.gamma=0", "learner.gamma"),
    ("learner.gamma=1.01", "learner.gamma"),
    ("learner.max_grad_norm=0", "learner.max_grad_norm"),
    ("policy.init_std=0", "policy.init_std"),
    ("env.horizon=0", "env.horizon"),
    ("seed=-1", "seed"),
    ("device=gpu0", "device"),
    ("schedule.tasks_file={tmp}/missing.npy", "schedule.tasks_file"),
    ("schedule.tasks_file={tmp}/wide.npy", "schedule.tasks_file"),
    ("schedule.tasks_file={tmp}/nan.npy", "schedule.tasks_file"),
    ("schedule.tasks_file={tmp}/ok.npy,schedule.num_periods=5",
     "schedule.num_periods"),
    ("method=llirl,method.zeta=-1", "method.zeta"),
    ("method=llirl,method/mixture=mlp,method.mixture.sigma=0", "method.mixture.sigma"),
    ("method=llirl,method.likelihood=prod", "method.likelihood"),
    ("method=llirl,method.temperature=0", "method.temperature"),
    ("method=llirl,method.window=0", "method.window"),
    ("method=llirl,method/mixture=mlp,method.mixture.model_lr=-1", "method.mixture.model_lr"),
    ("method=llirl,method/mixture=mlp,method.mixture.em_steps=0", "method.mixture.em_steps"),
    ("method=llirl,method/mixture=mlp,method.mixture.holdout=1.0", "method.mixture.holdout"),
    ("method=llirl,method.explore_episodes=0", "method.explore_episodes"),
    ("method=llirl,method.new_policy_init=best", "method.new_policy_init"),
    ("method=llirl,method.model=g4", "method.model"),
    ("method=llirl,method/mixture=mlp,method.mixture.hidden=[0]", "method.mixture.hidden"),
    ("method=llirl,method.mixture=mlp", "method.mixture"),
    ("method=llirl,method.explore=greedy", "method.explore"),
    ("method=llirl,method.start=best", "method.start"),
    ("method=llirl,method.mixture.num_features=-1", "method.mixture.num_features"),
    ("method=llirl,method.mixture.lengthscale=0", "method.mixture.lengthscale"),
    ("method=llirl,method.mixture.prior_precision=-1", "method.mixture.prior_precision"),
    ("method=llirl,method.mixture.min_sigma=0", "method.mixture.min_sigma"),
    ("method=llirl,method.shared=[head]", "method.shared"),
    ("method=llirl,method.graft=[mean_net.9]", "method.graft"),
    ("env=locomotion/hopper_vel,learner.epochs=0", "learner.epochs"),
    ("env=locomotion/hopper_vel,learner.loss.clip_epsilon=1.5", "learner.loss.clip_epsilon"),
    ("env=locomotion/hopper_vel,learner.loss.entropy_coeff=-1", "learner.loss.entropy_coeff"),
    ("env=locomotion/hopper_vel,learner.advantage.lmbda=2", "learner.advantage.lmbda"),
    ("env=locomotion/hopper_vel,learner.advantage.reg_coeff=-1", "learner.advantage.reg_coeff"),
    ("env=locomotion/ant_vel,env.velocity_range=[1.0]", "env.velocity_range"),
    ("method=llirl,env=locomotion/ant_vel,method.explore_episodes=0", "method.explore_episodes"),
    ("method=llirl,method.explore_episodes=often", "method.explore_episodes"),
    ("method=llirl,method.explore=greedy", "method.explore"),
    ("method=llirl,method.model=g9", "method.model"),
    ("method=llirl,env=locomotion/hopper_vel,method.model=g_2", "method.model"),
    ("method=llirl,method.mixture.noise_dof=0", "method.mixture.noise_dof"),
    ("method=llirl,method.mixture.noise_dof=some", "method.mixture.noise_dof"),
    ("method=llirl,method.mixture.noise_dof=-1", "method.mixture.noise_dof"),
]  # fmt: skip


@pytest.mark.parametrize(("override", "key"), BAD)
def test_bad_settings_stop_before_any_work(tmp_path, override, key):
    _write_bad_files(tmp_path)
    overrides = [o.format(tmp=tmp_path) for o in override.split(",")]
    tiny = [o for o in TINY if o.split("=")[0] not in {x.split("=")[0] for x in overrides}]
    cfg = compose_config(*tiny, *overrides)
    with pytest.raises(ConfigError) as info:
        build_run(cfg, tmp_path / "run")
    assert info.value.key == key and key in str(info.value)
    assert not (tmp_path / "run" / "summary.json").exists()


COMPOSE_BAD = [
    ("train.episodes=2.5", "train.episodes"),
    ("train.episodes=abc", "train.episodes"),
    ("seed=x", "seed"),
    ("learner.optimizer.lr=fast", "learner.optimizer.lr"),
    ("method.zetta=3", "zetta"),
    ("method.zeta=much", "method.zeta"),
    ("policy.hidden=[a]", "policy.hidden"),
    ("schedule.num_periods=1.5", "schedule.num_periods"),
]


@pytest.mark.parametrize(("override", "key"), COMPOSE_BAD)
def test_wrong_types_and_unknown_keys_are_refused_while_composing(override, key):
    """The typed schemas (llirl/schema.py) refuse these before the run is even built."""
    with pytest.raises(Exception, match=key.replace(".", r"\.")):
        compose_config(*TINY, "method=llirl", override)


def test_failed_run_never_says_complete(tmp_path, monkeypatch):
    run = build_run(compose_config(*TINY), tmp_path)

    def boom(*args, **kwargs):
        raise RuntimeError("injected")

    monkeypatch.setattr(run.method, "on_period_end", boom)
    with pytest.raises(RuntimeError, match="injected"):
        run.train()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and "injected" in summary["error"]


def test_heap_frozen_during_training_only(tmp_path):
    """The objects alive when training starts are out of the full collections while it runs
    (they cost about 200 ms a collection), and collectable again afterwards."""
    import gc

    assert gc.get_freeze_count() == 0
    counts: list[int] = []
    run = build_run(compose_config(*TINY, "method=ca"), tmp_path)
    run.train(on_iteration=lambda _: counts.append(gc.get_freeze_count()))
    assert counts and min(counts) > 10_000  # the libraries and the run itself
    assert gc.get_freeze_count() == 0


def test_heap_frozen_by_the_caller_is_left_alone(monkeypatch):
    """A caller that froze its heap, or turned the collector off, keeps it so: ``frozen_heap``
    neither freezes nor unfreezes. (Counted by call, not by ``gc.get_freeze_count()``: a frozen
    object that another thread frees leaves the permanent generation while the test looks.)"""
    import gc

    from llirl.trainer.lifelong import frozen_heap

    freeze, unfreeze = gc.freeze, gc.unfreeze
    calls: list[str] = []
    freeze()
    try:
        monkeypatch.setattr(gc, "freeze", lambda: calls.append("freeze"))
        monkeypatch.setattr(gc, "unfreeze", lambda: calls.append("unfreeze"))
        with frozen_heap():
            assert gc.get_freeze_count() > 0
        assert calls == []
    finally:
        monkeypatch.undo()
        unfreeze()
    assert gc.get_freeze_count() == 0
    gc.disable()
    try:
        monkeypatch.setattr(gc, "freeze", lambda: calls.append("freeze"))
        with frozen_heap():
            assert gc.get_freeze_count() == 0
        assert calls == []
    finally:
        monkeypatch.undo()
        gc.enable()
