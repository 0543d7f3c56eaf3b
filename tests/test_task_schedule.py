"""TaskSchedule: switching periods, randomising per row and per reset, state."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from llirl.envs import NavigationEnv
from llirl.transforms import TaskSchedule

TASKS = torch.tensor([[0.3, 0.3], [-0.3, 0.1], [0.0, -0.4]])


def make(randomize: bool = False, seed: int = 0) -> tuple[TransformedEnv, TaskSchedule]:
    base = NavigationEnv("goal", batch_size=4)
    schedule = TaskSchedule(
        TASKS,
        sampler=base.task_sampler(),
        randomize=randomize,
        generator=torch.Generator().manual_seed(seed),
    )
    return TransformedEnv(base, schedule), schedule


def test_set_period_applies_the_task_to_every_row():
    env, schedule = make()
    for t in range(3):
        schedule.set_period(t)
        assert torch.equal(env.base_env.task, TASKS[t].expand(4, 2))
        assert torch.equal(schedule.current_task(), TASKS[t])
    check_env_specs(env)


def test_task_is_not_observed():
    env, schedule = make()
    schedule.set_period(0)
    td = env.rollout(3)
    assert set(td.keys()) == {"observation", "action", "next", "done", "terminated", "truncated"}
    assert td["observation"].shape[-1] == 2


def test_randomising_draws_per_row_and_per_reset():
    env, _ = make(randomize=True)
    env.reset()
    first = env.base_env.task.clone()
    assert len({tuple(r) for r in first.tolist()}) == 4  # one task per row
    env.reset()
    assert not torch.equal(first, env.base_env.task)  # a fresh draw at every reset


def test_partial_reset_redraws_only_reset_rows():
    env, _ = make(randomize=True)
    env.reset()
    before = env.base_env.task.clone()
    env.reset(TensorDict({"_reset": torch.tensor([[True], [False], [False], [True]])}, [4]))
    after = env.base_env.task
    assert torch.equal(before[1:3], after[1:3])
    assert not torch.equal(before[0], after[0]) and not torch.equal(before[3], after[3])


def test_set_period_leaves_randomising_mode():
    env, schedule = make(randomize=True)
    env.reset()
    schedule.set_period(2)
    env.reset()
    assert torch.equal(env.base_env.task, TASKS[2].expand(4, 2))


def test_state_dict_round_trip_restores_period_and_generator():
    env, schedule = make(randomize=True, seed=7)
    env.reset()
    state = schedule.state_dict()
    env.reset()
    expected = env.base_env.task.clone()

    env2, schedule2 = make(randomize=False, seed=99)
    schedule2.load_state_dict(state)
    env2.reset()
    assert torch.equal(env2.base_env.task, expected)

    schedule.set_period(1)
    env3, schedule3 = make()
    schedule3.load_state_dict(schedule.state_dict())
    assert schedule3.period == 1 and torch.equal(env3.base_env.task, TASKS[1].expand(4, 2))
