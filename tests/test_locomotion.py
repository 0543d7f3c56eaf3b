"""MuJoCo locomotion: sizes, rewards and termination against MuJoCo's own state, batching."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

mujoco = pytest.importorskip("mujoco")

from llirl.envs import LocomotionEnv  # noqa: E402
from llirl.envs.locomotion import ROBOTS  # noqa: E402
from llirl.methods.registry import METHODS  # noqa: E402
from llirl.trainer import build_run  # noqa: E402
from tests.conftest import compose_config  # noqa: E402

SIZES = {"hopper": (11, 3), "halfcheetah": (20, 6), "ant": (111, 8)}
#: Every (robot, env config) pair.
ENVS = [("hopper", "hopper_vel"), ("halfcheetah", "halfcheetah_vel"), ("ant", "ant_vel")]


def make_env(robot: str, m: int = 3, seed: int = 0, **kwargs) -> LocomotionEnv:
    env = LocomotionEnv(robot, batch_size=m, **kwargs)
    env.set_generator(torch.Generator().manual_seed(seed))
    return env


@pytest.mark.parametrize("robot", sorted(SIZES))
def test_observation_and_action_sizes(robot):
    env = make_env(robot)
    obs_dim, act_dim = SIZES[robot]
    assert (env.obs_dim, env.act_dim) == (obs_dim, act_dim)
    td = env.reset()
    assert td["observation"].shape == (3, obs_dim)
    assert env.action_spec.shape == (3, act_dim)
    assert env.rollout(3, break_when_any_done=False)["next", "observation"].shape == (3, 3, obs_dim)


def reference_step(env: LocomotionEnv, row: int, action: np.ndarray, goal: float):
    """One control step of row ``row`` on a copy of its MjData, reward from the formula."""
    model, spec = env.model, ROBOTS[env.robot]
    data = mujoco.MjData(model)
    mujoco.mj_copyData(data, model, env.datas[row])
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    x_before = data.xpos[torso][0] if spec.x_from_body else data.qpos[0]
    data.ctrl[:] = np.clip(action, -1, 1)
    mujoco.mj_step(model, data, spec.frame_skip)
    mujoco.mj_rnePostConstraint(model, data)
    x_after = data.xpos[torso][0] if spec.x_from_body else data.qpos[0]
    velocity = (x_after - x_before) / (model.opt.timestep * spec.frame_skip)
    reward = spec.alive_bonus - spec.velocity_coef * abs(velocity - goal)
    if env.robot == "hopper":
        obs = np.concatenate([data.qpos[1:], np.clip(data.qvel, -10, 10)])
    elif env.robot == "halfcheetah":
        obs = np.concatenate([data.qpos[1:], data.qvel, data.xpos[torso]])
    else:
        obs = np.concatenate([data.qpos[2:], data.qvel, np.clip(data.cfrc_ext, -1, 1).ravel()])
    return reward, obs


@pytest.mark.parametrize("robot", sorted(SIZES))
def test_reward_and_observation_equal_the_formula_on_mujocos_state(robot):
    env = make_env(robot, m=2)
    goals = torch.tensor([[0.3], [0.8]])
    env.set_task(goals)
    env.reset_rows()
    rng = np.random.default_rng(0)
    for _ in range(3):
        action = rng.uniform(-1.5, 1.5, size=(2, env.act_dim))  # some entries get clipped
        expected = [reference_step(env, i, action[i], float(goals[i, 0])) for i in range(2)]
        obs, reward, terminated, _ = env.advance(torch.tensor(action, dtype=torch.float32))
        for i, (r, o) in enumerate(expected):
            assert float(reward[i]) == pytest.approx(r, rel=1e-5, abs=1e-5)
            np.testing.assert_allclose(obs[i].numpy(), o, rtol=1e-5, atol=1e-5)
        assert not terminated.any()


def set_row_state(env: LocomotionEnv, row: int, qpos: np.ndarray, qvel: np.ndarray) -> None:
    data = env.datas[row]
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(env.model, data)
    env._read(row)


def test_hopper_terminates_when_low_tilted_or_diverging():
    env = make_env("hopper", m=4)
    env.reset_rows()
    init_q, init_v = env._init_qpos.copy(), env._init_qvel.copy()
    low = init_q.copy()
    low[1] = 0.5
    tilted = init_q.copy()
    tilted[2] = 0.5
    fast = init_v.copy()
    fast[3] = 500.0
    states = [(init_q, init_v), (low, init_v), (tilted, init_v), (init_q, fast)]
    for row, (q, v) in enumerate(states):
        set_row_state(env, row, q, v)
    _, _, terminated, _ = env.advance(torch.zeros(4, 3))
    assert terminated.tolist() == [False, True, True, True]


def test_ant_terminates_outside_its_height_band_and_cheetah_never():
    ant = make_env("ant", m=3)
    ant.reset_rows()
    # The rule on the state itself (contacts would push a sunken torso back up within a step).
    for row, z in enumerate([0.55, 0.19, 1.01]):
        q = ant._init_qpos.copy()
        q[2] = z
        set_row_state(ant, row, q, np.zeros_like(ant._init_qvel))
    assert ant._healthy().tolist() == [True, False, False]
    for row, z in enumerate([0.55, 1.5, 1.5]):
        q = ant._init_qpos.copy()
        q[2] = z
        set_row_state(ant, row, q, np.zeros_like(ant._init_qvel))
    _, _, terminated, _ = ant.advance(torch.zeros(3, 8))
    assert terminated.tolist() == [False, True, True]
    cheetah = make_env("halfcheetah", m=2, horizon=50)
    td = cheetah.rollout(60, break_when_any_done=False)
    assert not td["next", "terminated"].any()
    assert td["next", "truncated"][:, 49].all()


def test_finished_rows_are_frozen_until_reset():
    env = make_env("hopper", m=2)
    env.reset_rows()
    q = env._init_qpos.copy()
    q[1] = 0.5
    set_row_state(env, 1, q, env._init_qvel)
    env.advance(torch.zeros(2, 3))
    frozen = env.datas[1].qpos.copy()
    _, reward, terminated, _ = env.advance(torch.ones(2, 3))
    np.testing.assert_array_equal(env.datas[1].qpos, frozen)
    assert float(reward[1]) == 0.0 and not bool(terminated[1])
    env.reset_rows(torch.tensor([False, True]))
    assert abs(env.datas[1].qpos[1] - env._init_qpos[1]) < 0.01


@pytest.mark.parametrize("robot", sorted(SIZES))
def test_batched_stepping_matches_one_row_at_a_time(robot):
    m = 3
    batched = make_env(robot, m=m, seed=4)
    tasks = torch.tensor([[0.1], [0.2], [0.4]])
    batched.set_task(tasks)
    batched.reset_rows()
    singles = []
    for i in range(m):
        single = make_env(robot, m=1)
        single.set_task(tasks[i])
        single.reset_rows()
        set_row_state(single, 0, batched.datas[i].qpos.copy(), batched.datas[i].qvel.copy())
        singles.append(single)
    actions = torch.rand(10, m, batched.act_dim, generator=torch.Generator().manual_seed(1)) * 2 - 1
    for t in range(10):
        obs, reward, terminated, truncated = batched.advance(actions[t])
        for i, single in enumerate(singles):
            o, r, te, tr = single.advance(actions[t, i : i + 1])
            torch.testing.assert_close(obs[i : i + 1], o)
            torch.testing.assert_close(reward[i : i + 1], r)
            assert bool(terminated[i]) == bool(te[0]) and bool(truncated[i]) == bool(tr[0])


def test_models_equal_mujocos_own_compilation(tmp_path, monkeypatch):
    from llirl.envs.locomotion import gymnasium_model_path, load_model

    monkeypatch.chdir(tmp_path)  # MuJoCo logs the deprecation warning of theirs to the cwd

    for spec in ROBOTS.values():
        ours = load_model(spec.model_file)
        theirs = mujoco.MjModel.from_xml_path(str(gymnasium_model_path(spec.model_file)))
        np.testing.assert_allclose(ours.body_mass, theirs.body_mass)
        np.testing.assert_allclose(ours.body_inertia, theirs.body_inertia)
        assert (ours.nq, ours.nv, ours.nu) == (theirs.nq, theirs.nv, theirs.nu)


def test_resets_are_reproducible_from_the_generator():
    a, b = make_env("ant", seed=3), make_env("ant", seed=3)
    torch.testing.assert_close(a.reset_rows(), b.reset_rows())
    c = make_env("ant", seed=4)
    assert not torch.equal(a.reset_rows(), c.reset_rows())


def test_bad_robot_and_velocity_range_are_refused():
    with pytest.raises(ValueError, match="unknown robot"):
        LocomotionEnv("walker")
    with pytest.raises(ValueError, match="velocity_range"):
        LocomotionEnv("hopper", velocity_range=(1.0, 0.0))
    sampled = make_env("halfcheetah").task_sampler().sample(500, torch.Generator().manual_seed(0))
    assert sampled.min() >= 0.0 and sampled.max() <= 2.0 and sampled.max() > 1.9


@pytest.mark.parametrize("robot,name", ENVS)
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_runs_on_every_task(tmp_path, robot, name, method):
    overrides = [
        f"env=locomotion/{name}",
        f"method={method}",
        "schedule.num_periods=2",
        "train.iterations=2",
        "train.episodes=3",
        "env.horizon=15",
        "logger=none",
        "progress=false",
    ]
    if method in ("robust", "adaptive", "maml"):
        overrides += ["method.pretrain_iterations=2", f"method.pretrain_cache_dir={tmp_path / 'c'}"]
    if method == "maml":
        overrides += ["method.meta_batch=2"]
    cfg = compose_config(*overrides)
    assert cfg.learner.name == "ppo"
    summary = build_run(cfg, tmp_path / "run").train()
    assert summary["status"] == "complete" and summary["env"] == f"locomotion/{name}"
    returns = np.load(tmp_path / "run" / "returns.npy")
    assert returns.shape == (2, 2) and np.isfinite(returns).all()
    lo, hi = ROBOTS[robot].velocity_range
    assert all(lo <= t[0] <= hi for t in summary["tasks"])
    if method == "llirl":
        record = json.loads((tmp_path / "run" / "clusters.jsonl").read_text().splitlines()[0])
        assert record["num_clusters"] >= 1


def test_locomotion_defaults_and_overrides_compose():
    cfg = compose_config("env=locomotion/ant_vel")
    assert cfg.learner.name == "ppo" and cfg.learner.epochs == 5
    assert cfg.learner.loss.clip_epsilon == 0.2 and cfg.learner.optimizer.lr == 1e-3
    assert cfg.learner.max_grad_norm == 1.0
    assert cfg.learner.advantage.lmbda == 1.0 and "model" not in cfg.env
    assert compose_config("env=locomotion/ant_vel", "learner=reinforce").learner.name == "reinforce"
    assert compose_config().learner.name == "reinforce"


def test_run_is_deterministic_on_locomotion(tmp_path):
    overrides = ["env=locomotion/halfcheetah_vel", "method=ca", "schedule.num_periods=2",
                 "train.iterations=2", "train.episodes=3", "env.horizon=10",
                 "logger=none"]  # fmt: skip
    first = build_run(compose_config(*overrides), tmp_path / "a").train()
    second = build_run(compose_config(*overrides), tmp_path / "b").train()
    assert first["mean_return"] == second["mean_return"]
    np.testing.assert_array_equal(
        np.load(tmp_path / "a" / "returns.npy"), np.load(tmp_path / "b" / "returns.npy")
    )


def test_replicated_rows_start_where_one_block_would():
    """``replicas = c``: a full reset gives every block of ``m / c`` rows the initial states an
    env of ``m / c`` rows draws from the same generator state, and leaves the generator where
    that env leaves it; partial resets draw per row as always; ``c`` must divide ``m``."""
    wide = LocomotionEnv("hopper", batch_size=6, horizon=5,
                         generator=torch.Generator().manual_seed(7))  # fmt: skip
    narrow = LocomotionEnv("hopper", batch_size=2, horizon=5,
                           generator=torch.Generator().manual_seed(7))  # fmt: skip
    wide.replicas = 3
    blocks = wide.reset_rows().view(3, 2, -1)
    assert torch.equal(blocks[0], narrow.reset_rows())
    assert torch.equal(blocks[1], blocks[0]) and torch.equal(blocks[2], blocks[0])
    assert wide.generator is not None and narrow.generator is not None
    assert torch.equal(wide.generator.get_state(), narrow.generator.get_state())
    rows = torch.tensor([True, False, False, True, False, False])
    again = wide.reset_rows(rows).view(3, 2, -1)
    assert not torch.equal(again[0, 0], again[1, 1])
    wide.replicas = 4
    with pytest.raises(ValueError, match="replicas=4"):
        wide.reset_rows()
