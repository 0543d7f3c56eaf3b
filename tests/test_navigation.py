"""The navigation dynamics against steps computed by hand."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from llirl.envs import NavigationEnv

FAR = [10.0, 10.0]


def step(env: NavigationEnv, actions: list[list[float]]) -> TensorDict:
    td = env.reset()
    td.set("action", torch.tensor(actions))
    return env.step(td)["next"]


@pytest.mark.parametrize("variant", ["goal", "puddle", "both"])
def test_check_env_specs(variant):
    env = NavigationEnv(variant, batch_size=3)
    env.set_task(env.task_sampler().sample(3, torch.Generator().manual_seed(0)))
    check_env_specs(env)


def test_type1_clip_and_reward():
    env = NavigationEnv("goal", batch_size=1)
    env.set_task(torch.tensor([0.3, -0.2]))
    out = step(env, [[0.5, -0.05]])
    # the action is clipped to (0.1, -0.05); distance to the goal after the step is 0.25
    assert out["observation"][0].tolist() == pytest.approx([0.1, -0.05])
    assert out["reward"].item() == pytest.approx(-0.25 - 0.01 * (0.01 + 0.0025), abs=1e-6)
    assert not out["terminated"].item()


def test_type1_termination_within_001():
    env = NavigationEnv("goal", batch_size=2)
    env.set_task(torch.tensor([[0.055, 0.0], [0.07, 0.0]]))
    out = step(env, [[0.05, 0.0], [0.05, 0.0]])
    assert out["terminated"].squeeze(-1).tolist() == [True, False]  # 0.005 < 0.01 <= 0.02
    assert out["reward"][0].item() == pytest.approx(-0.005 - 0.01 * 0.0025, abs=1e-6)


def test_type2_puddle_blocks_and_no_penalty():
    env = NavigationEnv("puddle", batch_size=2)
    # puddle 1 (radius 0.1) just right of the start (-0.5, -0.5); the others far away
    env.set_task(torch.tensor([-0.35, -0.5, *FAR, *FAR]))
    out = step(env, [[0.1, 0.0], [0.0, 0.1]])
    pos = out["observation"]
    assert pos[0].tolist() == pytest.approx([-0.5, -0.5])  # blocked: stays
    assert pos[1].tolist() == pytest.approx([-0.5, -0.4])  # free: moves
    reward = out["reward"].squeeze(-1)
    assert reward[0].item() == pytest.approx(-math.sqrt(2) - 1e-4, abs=1e-6)
    assert reward[1].item() == pytest.approx(-math.sqrt(1 + 0.81) - 1e-4, abs=1e-6)


def test_type3_block_penalty_and_goal_from_task():
    env = NavigationEnv("both", batch_size=2)
    # puddle 3 (radius 0.2) at (0.25, 0); goal (-0.3, 0.4)
    env.set_task(torch.tensor([*FAR, *FAR, 0.25, 0.0, -0.3, 0.4]))
    out = step(env, [[0.1, 0.0], [-0.1, 0.0]])
    reward = out["reward"].squeeze(-1)
    assert out["observation"][0].tolist() == pytest.approx([0.0, 0.0])
    assert reward[0].item() == pytest.approx(-0.5 - 1e-4 - 0.1, abs=1e-6)
    assert reward[1].item() == pytest.approx(-math.hypot(0.2, 0.4) - 1e-4, abs=1e-6)


def test_start_positions():
    assert NavigationEnv("goal", 1).reset()["observation"].tolist() == [[0.0, 0.0]]
    assert NavigationEnv("puddle", 1).reset()["observation"].tolist() == [[-0.5, -0.5]]
    assert NavigationEnv("both", 1).reset()["observation"].tolist() == [[0.0, 0.0]]


def test_rows_carry_their_own_tasks():
    env = NavigationEnv("goal", batch_size=2)
    env.set_task(torch.tensor([[0.5, 0.0], [-0.5, 0.0]]))
    reward = step(env, [[0.1, 0.0], [0.1, 0.0]])["reward"].squeeze(-1)
    assert reward.tolist() == pytest.approx([-0.4 - 1e-4, -0.6 - 1e-4], abs=1e-6)


def test_partial_reset_keeps_other_rows():
    env = NavigationEnv("goal", batch_size=3)
    env.set_task(torch.tensor([0.4, 0.4]))
    step(env, [[0.1, 0.1]] * 3)
    env.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, batch_size=[3]))
    expected = torch.tensor([[0.1, 0.1], [0.0, 0.0], [0.1, 0.1]])
    assert torch.allclose(env.position, expected)


def test_time_limit_truncates():
    env = NavigationEnv("goal", batch_size=2, horizon=3)
    td = env.rollout(10, break_when_any_done=True)
    assert td.shape == (2, 3)
    assert td["next", "truncated"][:, -1].all() and not td["next", "terminated"].any()


def test_bad_task_width_and_values():
    env = NavigationEnv("puddle", batch_size=2)
    with pytest.raises(ValueError, match="width 6"):
        env.set_task(torch.zeros(2))
    with pytest.raises(ValueError, match="non-finite"):
        env.set_task(torch.full((6,), float("nan")))
    with pytest.raises(ValueError, match="unknown navigation variant"):
        NavigationEnv("maze")
