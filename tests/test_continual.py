"""Continual evaluation: task-sequence generators, the evaluation hook, the metrics, the
multi-seed statistics."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from llirl.envs.navigation import NavigationEnv
from llirl.envs.sequences import SequenceSpec, generate_tasks
from llirl.envs.tasks import GoalTaskSampler, UniformTaskSampler
from llirl.errors import ConfigError
from llirl.report.continual import (
    backward_transfer,
    cluster_quality,
    forgetting,
    forward_transfer,
    revisit_gain,
)
from llirl.trainer import build_run
from tests.commands import run_python_m
from tests.conftest import TINY, compose_config

# ------------------------------------------------------------------------------- generators


@pytest.mark.parametrize("kind", ["iid", "recurring", "cyclic", "blocks", "drift"])
def test_generators_are_reproducible(kind):
    spec = SequenceSpec(kind=kind, num_tasks=3, jitter=0.01, block=2)
    a = generate_tasks(spec, GoalTaskSampler(), 9, torch.Generator().manual_seed(4))
    b = generate_tasks(spec, GoalTaskSampler(), 9, torch.Generator().manual_seed(4))
    assert torch.equal(a[0], b[0]) and (a[1] is None) == (b[1] is None)
    assert a[0].shape == (9, 2) and bool(((a[0] >= -0.5) & (a[0] <= 0.5)).all())


def test_the_labels_name_the_tasks():
    sampler = UniformTaskSampler([0.0], [1.0])
    spec = SequenceSpec(kind="recurring", num_tasks=3)
    tasks, labels = generate_tasks(spec, sampler, 12, torch.Generator().manual_seed(0))
    assert sorted(set(labels[:3].tolist())) == [0, 1, 2]  # each task once in the first K periods
    for label in range(3):  # one task per label (no jitter)
        assert len({float(t) for t in tasks[labels == label, 0]}) == 1
    _, cyclic = generate_tasks(SequenceSpec(kind="cyclic", num_tasks=3), sampler, 7,
                               torch.Generator())  # fmt: skip
    assert cyclic.tolist() == [0, 1, 2, 0, 1, 2, 0]
    _, blocks = generate_tasks(SequenceSpec(kind="blocks", num_tasks=2, block=3), sampler, 7,
                               torch.Generator())  # fmt: skip
    assert blocks.tolist() == [0, 0, 0, 1, 1, 1, 0]
    drift, none = generate_tasks(SequenceSpec(kind="drift", step=0.01), sampler, 5,
                                 torch.Generator().manual_seed(1))  # fmt: skip
    assert none is None and float((drift[1:] - drift[:-1]).abs().max()) < 0.1


def test_iid_draws_what_the_paper_protocol_draws():
    tasks, labels = generate_tasks(SequenceSpec(), GoalTaskSampler(), 5,
                                   torch.Generator().manual_seed(3))  # fmt: skip
    assert torch.equal(tasks, GoalTaskSampler().sample(5, torch.Generator().manual_seed(3)))
    assert labels.tolist() == [0, 1, 2, 3, 4]


def test_a_run_writes_its_tasks_and_labels(tmp_path):
    cfg = compose_config(*TINY, "method=ca", "schedule=cyclic", "schedule.num_periods=4",
                         "schedule.num_tasks=2", "eval.every=0")  # fmt: skip
    summary = build_run(cfg, tmp_path).train()
    assert summary["labels"] == [0, 1, 0, 1]
    assert np.load(tmp_path / "labels.npy").tolist() == [0, 1, 0, 1]
    assert np.load(tmp_path / "tasks.npy").shape == (4, 2)


def test_a_tasks_file_may_carry_a_label_column(tmp_path):
    np.save(tmp_path / "t.npy", np.array([[0.1, 0.2, 0], [0.3, 0.1, 1], [0.1, 0.2, 0]]))
    cfg = compose_config(*TINY, "method=ca", f"schedule.tasks_file={tmp_path}/t.npy",
                         "schedule.num_periods=null", "schedule.label_column=true",
                         "eval.every=0")  # fmt: skip
    run = build_run(cfg, tmp_path / "run")
    assert run.labels.tolist() == [0, 1, 0] and run.schedule.tasks.shape == (3, 2)


@pytest.mark.parametrize(
    "override,key",
    [("schedule.num_tasks=0", "schedule.num_tasks"), ("schedule.jitter=-0.1", "schedule.jitter"),
     ("schedule.kind=zigzag", "schedule.kind"), ("schedule.order=up", "schedule.order"),
     ("schedule.block=0", "schedule.block"), ("eval.every=-1", "eval.every")],
)  # fmt: skip
def test_bad_schedule_settings_are_refused_naming_them(tmp_path, override, key):
    cfg = compose_config(*TINY, "schedule=recurring", override)
    with pytest.raises(ConfigError) as info:
        build_run(cfg, tmp_path / "run")
    assert info.value.key == key and key in str(info.value)


def test_a_bad_schedule_setting_exits_2_naming_it(tmp_path):
    """The command's side of the refusals above: exit status 2, the setting named."""
    proc = run_python_m("pipelines.lifelong", *TINY, "schedule=recurring", "schedule.kind=zigzag",
                        f"hydra.run.dir={tmp_path}", timeout=120)  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "schedule.kind" in proc.stderr


def test_a_label_column_that_is_not_integer_is_refused(tmp_path):
    np.save(tmp_path / "t.npy", np.array([[0.1, 0.2, 0.5], [0.3, 0.1, 1]]))
    cfg = compose_config(*TINY, "method=ca", f"schedule.tasks_file={tmp_path}/t.npy",
                         "schedule.num_periods=null", "schedule.label_column=true")  # fmt: skip
    with pytest.raises(Exception, match=r"schedule\.label_column"):
        build_run(cfg, tmp_path / "run")


# ------------------------------------------------------------------------ evaluation hook
RECURRING = [*TINY[1:], "schedule=recurring", "schedule.num_periods=4", "schedule.num_tasks=2",
             "eval.probe=2"]  # fmt: skip


@pytest.mark.parametrize("method", ["llirl", "ca"])
def test_evaluation_leaves_returns_bit_identical(tmp_path, method):
    runs = {}
    for every in (0, 2):
        run_dir = tmp_path / f"every{every}"
        build_run(compose_config(*RECURRING, f"method={method}", f"eval.every={every}"),
                  run_dir).train()  # fmt: skip
        runs[every] = np.load(run_dir / "returns.npy")
    assert np.array_equal(runs[0], runs[2])
    evals = np.load(tmp_path / "every2" / "eval.npy")
    info = json.loads((tmp_path / "every2" / "eval.json").read_text())
    assert evals.shape == (2, 2 + 2) and info["periods"] == [2, 4]
    assert info["probe_columns"] == [2, 3] and len(info["reference"]) == 4
    assert info["reference"][:2] == [None, None]  # strict JSON: not evaluated is null
    assert np.isfinite(info["reference"][2:]).all()
    assert np.isfinite(evals[:, 2:]).all()  # probes are always evaluated
    seen_first = info["period_columns"][:2]
    assert np.isfinite(evals[0, seen_first]).all()
    if method == "llirl":
        assert all("cluster" in a for a in info["answers"][-1].values())
    else:
        assert all(a == {"policy": "current"} for a in info["answers"][-1].values())


def test_a_resumed_run_evaluates_as_an_uninterrupted_one(tmp_path):
    cfg = compose_config(*RECURRING, "method=llirl", "eval.every=1")
    whole = build_run(cfg, tmp_path / "whole")
    whole.train()
    part = build_run(cfg, tmp_path / "part")
    stops = []  # stop the run when its third period starts

    class Stop:
        def on_period_start(self, period):
            if period == 2 and not stops:
                stops.append(period)
                part.request_stop()

        def on_period_end(self, period):
            return None

    from llirl.periods import PeriodClock

    PeriodClock.of(part.trainer).add_listener(Stop())
    with pytest.raises(Exception, match="stopped on request"):
        part.train()
    resumed = build_run(cfg, tmp_path / "part")
    assert resumed.resume()
    resumed.train()
    for name in ("returns.npy", "eval.npy"):
        whole_file, part_file = (
            np.load(tmp_path / "whole" / name),
            np.load(tmp_path / "part" / name),
        )
        assert np.array_equal(whole_file, part_file, equal_nan=True), name


def test_the_hook_runs_on_a_stock_trainer():
    """The hook on a hand-built trainer: a plain torchrl Trainer, the project's clock."""
    from torchrl.envs import TransformedEnv
    from torchrl.trainers import DefaultOptimizationStepper, Trainer

    from llirl.collectors import EpisodeCollector
    from llirl.objectives import ReinforceLoss
    from llirl.periods import LifelongState, PeriodClock
    from llirl.periods.evaluation import EvaluationHook
    from llirl.policies import GaussianMLPActor
    from llirl.transforms import TaskSchedule

    tasks = torch.tensor([[0.3, 0.3], [-0.3, -0.3], [0.3, 0.3]])
    schedule = TaskSchedule(tasks)
    env = TransformedEnv(NavigationEnv("goal", batch_size=4), schedule)
    actor = GaussianMLPActor(2, 2, hidden=(16,))
    trainer = Trainer(
        collector=EpisodeCollector(env, actor, total_batches=6),
        total_frames=10**9,
        frame_skip=1,
        optim_steps_per_batch=1,
        loss_module=ReinforceLoss(actor),
        optimizer=torch.optim.SGD(actor.parameters(), lr=0.01),
        optimization_stepper=DefaultOptimizationStepper(),
        progress_bar=False,
    )
    state = LifelongState(num_periods=3, iterations=2)
    PeriodClock(state, schedule).register(trainer)
    hook = EvaluationHook(state, lambda g: NavigationEnv("goal", batch_size=4), actor,
                          lambda env, g: (actor.state_dict(), {"policy": "current"}), tasks,
                          labels=torch.tensor([0, 1, 0]), every=1)  # fmt: skip
    hook.register(trainer)
    trainer.train()
    rows = np.asarray(hook.rows)
    assert rows.shape == (3, 2) and np.isnan(rows[0, 1]) and np.isfinite(rows[1:]).all()


# ---------------------------------------------------------------------------------- metrics
EVALS = np.array([[-10.0, np.nan, -50.0],
                  [-8.0, -20.0, -45.0],
                  [-12.0, -15.0, -40.0]])  # fmt: skip


def test_forgetting_and_backward_transfer_by_hand():
    # column 0: max earlier -8, last -12 -> 4; column 1: earlier -20, last -15 -> -5
    assert forgetting(EVALS, [0, 1]) == pytest.approx((4.0 + -5.0) / 2)
    # column 0: -12 - (-10) = -2; column 1: -15 - (-20) = 5
    assert backward_transfer(EVALS, [0, 1]) == pytest.approx((-2.0 + 5.0) / 2)
    assert forgetting(EVALS[:1], [0]) is None  # one evaluation: nothing to forget yet


def test_forward_transfer_by_hand():
    assert forward_transfer(EVALS, [2], [-60.0, -60.0, -70.0]) == pytest.approx(-40.0 + 70.0)


def test_revisit_gain_by_hand():
    returns = np.array([[-30.0, 0], [-20.0, 0], [-10.0, 0], [-5.0, 0]])
    # first visits: periods 0, 1 (labels 0, 1); revisits: 2, 3
    assert revisit_gain(returns, [0, 1, 0, 1]) == pytest.approx((-10 - 5) / 2 - (-30 - 20) / 2)
    assert revisit_gain(returns, [0, 1, 2, 3]) is None


def test_cluster_quality_by_hand():
    q = cluster_quality([1, 1, 2, 2, 2], [0, 0, 1, 1, 0])
    assert q.purity == pytest.approx(4 / 5) and (q.num_clusters, q.num_tasks) == (2, 2)
    perfect = cluster_quality([5, 5, 7], [0, 0, 1])
    assert perfect.ari == pytest.approx(1.0) and perfect.nmi == pytest.approx(1.0)


def test_the_aggregates_are_rliables():
    rliable = pytest.importorskip("rliable")
    from rliable import library as rly
    from rliable import metrics

    from llirl.report.multiseed import aggregates, improvement

    rng = np.random.default_rng(0)
    scores = {"a": rng.normal(size=(5, 8)), "b": rng.normal(1.0, size=(5, 8))}
    ours = aggregates(scores, reps=300, seed=3)
    np.random.seed(3)  # rliable's resampling indices come from NumPy's global generator
    points, intervals = rly.get_interval_estimates(
        scores, lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)]),
        reps=300, random_state=np.random.RandomState(3),
    )  # fmt: skip
    assert rliable is not None
    for row in scores:
        assert ours[row]["iqm"].point == pytest.approx(points[row][0])
        assert ours[row]["mean"].low == pytest.approx(intervals[row][0, 1])
    p = improvement(scores["b"], scores["a"], reps=300, seed=3)
    assert p.point == pytest.approx(metrics.probability_of_improvement(scores["b"], scores["a"]))
    assert p.point > 0.5


def test_evaluation_of_a_bounded_sample_of_the_tasks_seen(tmp_path):
    """``eval.tasks``: at most that many seen tasks an evaluation, a sample that is the same
    from evaluation to evaluation (a task leaves it only for one seen later); the learning is
    the same, and forgetting is measured on the tasks the last evaluation measured."""
    iid = [*TINY[1:], "method=ca", "schedule.num_periods=6", "eval.every=2", "eval.probe=1"]
    runs = {}
    for tasks in ("null", "2"):
        run_dir = tmp_path / tasks
        build_run(compose_config(*iid, f"eval.tasks={tasks}"), run_dir).train()
        runs[tasks] = run_dir
    assert np.array_equal(np.load(runs["null"] / "returns.npy"), np.load(runs["2"] / "returns.npy"))
    full, sampled = np.load(runs["null"] / "eval.npy"), np.load(runs["2"] / "eval.npy")
    info = json.loads((runs["2"] / "eval.json").read_text())
    assert info["max_tasks"] == 2 and full.shape == sampled.shape == (3, 6 + 1)
    assert [int(np.isfinite(r[:6]).sum()) for r in full] == [2, 4, 6]
    assert [int(np.isfinite(r[:6]).sum()) for r in sampled] == [2, 2, 2]
    assert np.isfinite(sampled[:, 6]).all()  # the probes are always evaluated
    chosen = [set(np.flatnonzero(np.isfinite(r[:6]))) for r in sampled]
    for e in range(1, len(chosen)):  # a reservoir: a task that left it never comes back
        left = chosen[e - 1] - chosen[e]
        assert not any(left & later for later in chosen[e:])
    last = sorted(chosen[-1])
    assert forgetting(sampled, range(6)) == forgetting(sampled, last)
