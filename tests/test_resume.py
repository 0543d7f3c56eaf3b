"""Checkpoints and resume: killed runs continue bit for bit, interruptions and NaNs stop cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from llirl.errors import NumericalError
from llirl.methods.registry import METHODS
from llirl.rundir import PRETRAIN_FILE
from llirl.storage import read_verified
from llirl.trainer import build_run
from llirl.trainer.checkpoint import load_checkpoint
from tests.commands import Command, python_m
from tests.conftest import ROOT, compose_config

RUN = ["schedule.num_periods=4", "train.iterations=12", "train.episodes=8", "progress=false",
       "seed=7"]  # fmt: skip
#: Every method of the registry (their pre-trained policies are part of the checkpoint), and
METHOD = {name: [f"method={name}"] for name in METHODS} | {
    "llirl": ["method=llirl"],
    # the env's own explorer (waypoints), whose state lives within a batch
    "llirl_puddle": ["env=navigation/puddle", "method=llirl"],
    # MuJoCo rows, random initial states, PPO with Adam and the refitted baseline
    "llirl_hopper": [
        "env=locomotion/hopper_vel",
        "env.horizon=20",
        "method=llirl",
    ],
}


def start(run_dir: Path, *extra: str) -> Command:
    env = {**os.environ, "LLIRL_CACHE_DIR": str(run_dir.parent / "cache")}
    return python_m("pipelines.lifelong", *RUN, *extra, f"hydra.run.dir={run_dir}", env=env)


def periods_done(run_dir: Path) -> int:
    try:
        return json.loads((run_dir / "summary.json").read_text())["periods_done"]
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return -1


def wait_for(test, proc: Command, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while not test():
        if proc.poll() is not None:
            raise AssertionError(f"the run ended early: {proc.stderr.read()}")
        if time.monotonic() > end:
            raise TimeoutError
        time.sleep(0.005)


def finish(run_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    proc = start(run_dir, *extra, "resume=true")
    out, err = proc.communicate(timeout=300)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def comparable(run_dir: Path) -> tuple[np.ndarray, dict]:
    summary = json.loads((run_dir / "summary.json").read_text())
    summary.pop("wall_time_s")
    return np.load(run_dir / "returns.npy"), summary


#: Each method's kill-and-resume runs in the slow suite; LLIRL's (whose hooks hold the most
#: state) in the default one too.
_RESUME_BY_DEFAULT = ("llirl",)


@pytest.mark.parametrize(
    "method",
    [m if m in _RESUME_BY_DEFAULT else pytest.param(m, marks=pytest.mark.slow)
     for m in sorted(METHOD)],
)  # fmt: skip
def test_sigkill_anywhere_then_resume_is_bit_identical(tmp_path, method):
    ref = tmp_path / "ref"
    proc = start(ref, *METHOD[method])
    assert proc.wait(timeout=300) == 0, proc.stderr.read()

    run = tmp_path / "run"
    kill_points = [
        # before the first checkpoint: the run has started but no period is done
        lambda: (run / "summary.json").exists(),
        # mid-period: a period after the first checkpoint is under way
        lambda: periods_done(run) >= 1 and (run / "returns.npy").exists(),
        # right after a checkpoint
        lambda: periods_done(run) >= 3,
    ]
    seen = []
    for i, point in enumerate(kill_points):
        proc = start(run, *METHOD[method], *(["resume=true"] if i else []))
        wait_for(point, proc)
        if i == 1:
            time.sleep(0.05)
        seen.append(periods_done(run))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert json.loads((run / "summary.json").read_text())["status"] != "complete"
    assert seen[0] == 0 and seen[1] >= 1 and seen[2] >= 3
    done = finish(run, *METHOD[method])
    assert done.returncode == 0, done.stderr
    a, sa = comparable(ref)
    b, sb = comparable(run)
    assert np.array_equal(a, b)
    assert sa == sb


def test_sigint_stops_cleanly_and_resume_completes(tmp_path):
    run = tmp_path / "run"
    proc = start(run, "method=ca")
    wait_for(lambda: periods_done(run) >= 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert "resume=true" in summary["resume_command"] and "resume with" in err
    checkpoint = load_checkpoint(run)
    assert checkpoint is not None and checkpoint["progress"]["periods_done"] >= 1
    done = finish(run, "method=ca")
    assert done.returncode == 0, done.stderr
    assert json.loads((run / "summary.json").read_text())["status"] == "complete"


#: MAML with a meta-training long enough to be stopped in, saving after every meta-iteration.
META = ["method=maml", "method.meta_batch=4", "method.pretrain_iterations=40",
        "method.pretrain_checkpoint_s=0", "method.pretrain_cache=false"]  # fmt: skip


@pytest.mark.slow
def test_sigint_during_meta_training_saves_it_and_resume_continues_it(tmp_path):
    ref = tmp_path / "ref"
    assert start(ref, *META).wait(timeout=300) == 0
    run = tmp_path / "run"
    proc = start(run, *META)
    wait_for(lambda: (run / PRETRAIN_FILE).exists(), proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["periods_done"] == 0
    done_before = read_verified(run / PRETRAIN_FILE)["iteration"]
    assert 1 <= done_before < 40
    done = finish(run, *META, "method.pretrain_checkpoint_s=30")  # may differ on resume
    assert done.returncode == 0, done.stderr
    log = (run / "lifelong.log").read_text()
    assert f"continuing the pre-training after iteration {done_before}" in log
    a, sa = comparable(ref)
    b, sb = comparable(run)
    sa.pop("pretrain_wall_time_s"), sb.pop("pretrain_wall_time_s")
    assert np.array_equal(a, b) and sa == sb
    assert not (run / PRETRAIN_FILE).exists()


def test_resume_of_a_finished_run_changes_nothing(tmp_path):
    run = tmp_path / "run"
    proc = start(run, "method=ca", "schedule.num_periods=2")
    assert proc.wait(timeout=300) == 0

    def files() -> dict[str, bytes]:  # the log is appended to by every command: not a run file
        return {p.name: p.read_bytes() for p in run.iterdir() if p.is_file() and p.suffix != ".log"}

    before = files()
    done = finish(run, "method=ca", "schedule.num_periods=2")
    assert done.returncode == 0 and "already complete" in done.stdout
    assert files() == before
    assert "already complete" in (run / "lifelong.log").read_text()


def test_a_run_started_over_in_a_used_directory_keeps_nothing_of_the_one_before(tmp_path):
    run = tmp_path / "run"
    assert start(run, "method=llirl", "schedule.num_periods=2").wait(timeout=300) == 0
    again = start(run, "method=ca", "schedule.num_periods=1", "train.iterations=3")
    _, err = again.communicate(timeout=300)
    assert again.returncode == 2 and "overwrite=true" in err, err  # refused unless asked
    again = start(
        run, "method=ca", "schedule.num_periods=1", "train.iterations=3", "overwrite=true"
    )
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert not (run / "clusters.jsonl").exists()  # LLIRL's records went with its run
    assert not list(run.glob("checkpoint.*.pt"))
    header, *rows = (run / "logs" / "scalars" / "train" / "return.csv").read_text().splitlines()
    assert header == "step,value" and [int(r.split(",")[0]) for r in rows] == [0, 1, 2]
    summary = json.loads((run / "summary.json").read_text())
    assert (summary["method"], summary["num_periods"], summary["status"]) == ("ca", 1, "complete")
    assert np.load(run / "returns.npy").shape == (1, 3)


def test_a_run_built_from_python_in_a_used_directory_starts_over_too(tmp_path):
    tiny = ["schedule.num_periods=2", "train.iterations=2", "train.episodes=4", "method=llirl"]
    build_run(compose_config(*tiny), tmp_path).train()
    again = build_run(compose_config(*tiny[1:], "schedule.num_periods=1"), tmp_path)
    assert again.train()["status"] == "complete"  # neither resume() nor start_over() called
    assert len((tmp_path / "clusters.jsonl").read_text().splitlines()) == 1
    assert not (tmp_path / "checkpoint.1.pt").exists()


def test_resume_with_nothing_to_resume_says_so_and_starts(tmp_path):
    run = tmp_path / "new"
    done = finish(run, "method=ca", "schedule.num_periods=1", "train.iterations=2")
    assert done.returncode == 0, done.stderr
    assert f"nothing to resume in {run}" in done.stderr
    assert json.loads((run / "summary.json").read_text())["status"] == "complete"


def test_resume_with_another_config_is_refused(tmp_path):
    run = tmp_path / "run"
    proc = start(run, "method=ca", "schedule.num_periods=2")
    assert proc.wait(timeout=300) == 0
    done = finish(run, "method=ca", "schedule.num_periods=2", "learner.optimizer.lr=0.5")
    assert done.returncode == 2
    assert "learner.optimizer.lr" in done.stderr


def test_a_saved_config_without_a_setting_added_since_resumes_at_its_neutral_value():
    """A run saved before ``method.mixture.resolution_clusters`` existed did what ``0`` does: its
    config resumes under 0, and is refused under any other value, naming the key."""
    from omegaconf import OmegaConf

    current = compose_config(*RUN, "method=llirl", "method.mixture.resolution_clusters=0")
    saved = OmegaConf.create(OmegaConf.to_container(current))
    del saved.method.mixture["resolution_clusters"]
    assert differing_keys(saved, current) == {}
    current.method.mixture.resolution_clusters = 4
    assert differing_keys(saved, current) == {"method.mixture.resolution_clusters": (0, 4)}


def test_a_run_saved_before_the_cluster_margin_resumes_under_its_default():
    """Before ``method.start_cluster_margin`` the cluster's policy cleared ``start_margin``,
    what the default ``null`` does: such a config resumes as it is, and not under 3."""
    from omegaconf import OmegaConf

    current = compose_config(*RUN, "method=llirl")
    assert current.method.start_cluster_margin is None
    saved = OmegaConf.create(OmegaConf.to_container(current))
    del saved.method["start_cluster_margin"]
    assert differing_keys(saved, current) == {}
    current.method.start_cluster_margin = 3.0
    assert differing_keys(saved, current) == {"method.start_cluster_margin": (None, 3.0)}


def test_a_run_saved_before_the_joint_distance_resumes_under_the_fits_distance():
    """A config without ``method.mixture.distance`` was judged by the fits' distance: it resumes
    under ``fits`` and is refused under the later ``joint`` and the default ``shared``, naming
    the key."""
    from omegaconf import OmegaConf

    current = compose_config(*RUN, "method=llirl", "method.mixture.distance=fits")
    saved = OmegaConf.create(OmegaConf.to_container(current))
    del saved.method.mixture["distance"]
    assert differing_keys(saved, current) == {}
    current.method.mixture.distance = "joint"
    assert differing_keys(saved, current) == {"method.mixture.distance": ("fits", "joint")}
    default = compose_config(*RUN, "method=llirl")
    assert default.method.mixture.distance == "shared"
    assert differing_keys(saved, default) == {"method.mixture.distance": ("fits", "shared")}


@pytest.mark.parametrize("env", ["navigation/goal", "navigation/puddle", "navigation/both"])
def test_a_run_saved_before_the_tasks_spread_resumes_under_auto_where_the_env_gives_none(env):
    """Without ``method.mixture.target_spread`` the resolution was a share of the first period's
    spread (``null``). Navigation gives no spread of its own, so there ``auto`` is ``null``: the
    config resumes under the default; on a locomotion env, which gives one, it is refused under
    ``auto`` and resumes under ``null``, naming the key."""
    from omegaconf import OmegaConf

    for name, default in ((env, "auto"), ("locomotion/hopper_vel", None)):
        current = compose_config(*RUN, "method=llirl", f"env={name}")
        saved = OmegaConf.create(OmegaConf.to_container(current))
        del saved.method.mixture["target_spread"]
        expected = {} if default == "auto" else {"method.mixture.target_spread": (None, "auto")}
        assert differing_keys(saved, current) == expected
        current.method.mixture.target_spread = default
        assert differing_keys(saved, current) == {}
    # on navigation null and auto compute alike: either resumes the other's run
    null = "method.mixture.target_spread=null"
    current = compose_config(*RUN, "method=llirl", f"env={env}", null)
    saved = OmegaConf.create(OmegaConf.to_container(current))
    del saved.method.mixture["target_spread"]
    assert differing_keys(saved, current) == {}
    auto = compose_config(*RUN, "method=llirl", f"env={env}")
    assert differing_keys(auto, current) == differing_keys(current, auto) == {}
    current.method.mixture.target_spread = 2.0  # a number is a run of its own
    assert differing_keys(auto, current) == {"method.mixture.target_spread": ("auto", 2.0)}


def test_the_envs_said_to_give_no_spread_are_the_shipped_envs_that_give_none():
    """``NO_SPREAD_ENVS`` (where ``target_spread``'s ``auto`` and ``null`` compute alike) is
    every shipped env config whose env says nothing of how far apart its tasks' rewards lie."""
    from llirl.commandline import group_options
    from llirl.envs.traits import task_reward_spread
    from llirl.rundir import NO_SPREAD_ENVS
    from llirl.trainer.build import build_env
    from tests.conftest import CONF

    none = []
    for name in group_options(CONF, "env"):
        cfg = compose_config(*RUN, f"env={name}")
        env = build_env(cfg, 1, torch.Generator().manual_seed(0), torch.device("cpu"))
        if task_reward_spread(env) is None:
            none.append(cfg.env.name)
    assert sorted(none) == sorted(NO_SPREAD_ENVS)


def test_nan_loss_stops_with_the_quantity_period_and_iteration(tmp_path):
    cfg = compose_config(*RUN, "method=ca", "logger=none")
    run = build_run(cfg, tmp_path)
    loss = run.loss
    original = loss.forward
    calls = {"n": 0}

    def poisoned(td):
        calls["n"] += 1
        out = original(td)
        if calls["n"] == 12 + 5:  # period 2, iteration 5
            out["loss_objective"] = out["loss_objective"] * torch.nan
        return out

    loss.forward = poisoned
    with pytest.raises(NumericalError, match=r"train/loss in period 2, iteration 5"):
        run.train()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and "train/loss" in summary["error"]
    assert load_checkpoint(tmp_path)["progress"]["periods_done"] == 1  # the last good period


def differing_keys(saved, current):
    """The resume check's differences between two composed configurations."""
    from llirl.rundir import differing_settings

    return differing_settings(OmegaConf.to_container(saved, resolve=True),
                              OmegaConf.to_container(current, resolve=True))  # fmt: skip


def _old_form(cfg, **env_values):
    """``cfg`` as a run saved before LLIRL's env-dependent settings moved would have it: the
    env config's values under ``env.<key>``, the method's ``null`` (the env config's)."""
    from omegaconf import OmegaConf

    saved = OmegaConf.create(OmegaConf.to_container(cfg))
    for key in ("model", "explore_episodes", "explore"):
        if key in saved.method:
            saved.method[key] = None
    for key in ("noise_dof", "prior_precision"):
        if key in saved.method.get("mixture", {}):
            saved.method.mixture[key] = None
    for key, value in env_values.items():
        saved.env[key] = value
    return saved


@pytest.mark.parametrize(
    ("env", "shipped"),
    [
        ("navigation/goal", {"model": "g1", "explore_episodes": 1}),
        ("navigation/puddle", {"model": "g2", "explore_episodes": 1, "explore": "env",
                               "noise_dof": float("inf"), "prior_precision": 0.1}),
        ("locomotion/hopper_vel", {"model": "gr", "explore_episodes": 3}),
    ],
)  # fmt: skip
def test_a_run_saved_with_the_env_configs_llirl_settings_resumes_under_auto(env, shipped):
    """A config saved when the env config held ``model``, ``explore_episodes``, ``explore``,
    ``noise_dof`` and ``prior_precision`` (the method's ``null`` taking them) resumes under
    today's ``auto``; one that overrode the env's value is refused under ``auto`` and resumes
    with the value given to the method, naming the key."""

    current = compose_config(*RUN, "method=llirl", f"env={env}")
    unsaid = {"explore": None, "noise_dof": None, "prior_precision": None}
    assert differing_keys(_old_form(current, **{**unsaid, **shipped}), current) == {}
    overridden = _old_form(current, **{**unsaid, **shipped, "model": "g3"})
    assert differing_keys(overridden, current) == {"method.model": ("g3", "auto")}
    current.method.model = "g3"
    assert differing_keys(overridden, current) == {}
    ca = compose_config(*RUN, "method=ca", f"env={env}")
    assert differing_keys(_old_form(ca, **{**unsaid, **shipped}), ca) == {}


def test_an_env_key_that_moved_to_the_method_is_refused_with_its_new_key(tmp_path):
    from llirl.commandline import check_group_choices
    from llirl.errors import ConfigError

    for old, new in (("env.model", "method.model"),
                     ("env.noise_dof", "method.mixture.noise_dof")):  # fmt: skip
        with pytest.raises(ConfigError, match=f"{old}: is LLIRL's setting now .*: {new}=g2"):
            check_group_choices([f"{old}=g2"], ROOT / "conf")
