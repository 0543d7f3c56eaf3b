"""dm_control variants: sizes, the target-velocity reward on the suite's physics, runs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("dm_control")

from llirl.envs import DMControlVelocityEnv
from llirl.trainer import build_run
from tests.conftest import compose_config

SIZES = {"cheetah": (17, 6), "hopper": (15, 4), "quadruped": (78, 12)}


@pytest.fixture(scope="module")
def cheetah():
    env = DMControlVelocityEnv("cheetah", batch_size=2, alive_bonus=0.5, velocity_coef=2.0)
    env.set_generator(torch.Generator().manual_seed(0))
    return env


@pytest.mark.parametrize("domain", sorted(SIZES))
def test_sizes(domain):
    env = DMControlVelocityEnv(domain, batch_size=2)
    env.set_generator(torch.Generator().manual_seed(0))
    assert (env.obs_dim, env.act_dim) == SIZES[domain]
    assert env.reset()["observation"].shape == (2, SIZES[domain][0])


def test_reward_is_the_velocity_form_on_the_suites_torso(cheetah):
    cheetah.set_task(torch.tensor([[0.5], [1.5]]))
    cheetah.reset_rows()
    torso = cheetah._torso
    for _ in range(3):
        x_before = [s.physics.data.xpos[torso, 0] for s in cheetah._suite]
        _, reward, terminated, _ = cheetah.advance(torch.rand(2, 6) * 2 - 1)
        for i, goal in enumerate([0.5, 1.5]):
            v = (cheetah._suite[i].physics.data.xpos[torso, 0] - x_before[i]) / cheetah.dt
            assert float(reward[i]) == pytest.approx(0.5 - 2.0 * abs(v - goal), abs=1e-5)
        assert not terminated.any()


def test_resets_follow_the_generator(cheetah):
    cheetah.set_generator(torch.Generator().manual_seed(5))
    first = cheetah.reset_rows().clone()
    cheetah.set_generator(torch.Generator().manual_seed(5))
    torch.testing.assert_close(cheetah.reset_rows(), first)
    assert not torch.equal(first[0], first[1])


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="unknown dm_control domain"):
        DMControlVelocityEnv("walker")
    with pytest.raises(ValueError, match="velocity_range"):
        DMControlVelocityEnv("cheetah", batch_size=1, velocity_range=(1.0, 1.0))


@pytest.mark.parametrize("name", ["dmc_cheetah_vel", "dmc_hopper_vel", "dmc_quadruped_vel"])
def test_llirl_runs_on_each_variant(tmp_path, name):
    cfg = compose_config(
        f"env=locomotion/{name}", "method=llirl", "schedule.num_periods=2",
        "train.iterations=2", "train.episodes=2", "env.horizon=10", "logger=none",
    )  # fmt: skip
    assert cfg.learner.name == "ppo"
    summary = build_run(cfg, tmp_path).train()
    assert summary["status"] == "complete" and summary["num_clusters"] >= 1
    assert np.isfinite(np.load(tmp_path / "returns.npy")).all()


@pytest.mark.parametrize("gl", [None, pytest.param("egl", marks=pytest.mark.slow)])
def test_headless_with_mujoco_gl_unset_or_egl(gl):
    import os
    import subprocess
    import sys

    from tests.conftest import ROOT

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MUJOCO_GL")}
    if gl is not None:
        env["MUJOCO_GL"] = gl
    code = (
        "import torch\n"
        "from llirl.envs import DMControlVelocityEnv, LocomotionEnv\n"
        "for e in (LocomotionEnv('ant', batch_size=2), DMControlVelocityEnv('hopper', 2)):\n"
        "    e.set_generator(torch.Generator().manual_seed(0))\n"
        "    assert e.rollout(3, break_when_any_done=False).shape == (2, 3)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
