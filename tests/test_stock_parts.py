"""The pieces on stock torchrl parts: each case either works or fails with a message naming what
is missing (one row per case a user meets when bringing their own env, collector or actor)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torchrl.collectors import Collector
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal

from llirl.collectors import EpisodeCollector, episode_returns
from llirl.collectors.layout import as_episodes, complete_episodes, scatter_back
from llirl.methods import PolicyLibrary
from llirl.mixture import build_windows
from llirl.objectives import LinearBaselineAdvantage, ReinforceLoss, reinforce_objective
from llirl.periods import IterationRecorder, LifelongState
from llirl.transforms import TaskSchedule

envs = pytest.importorskip("torchrl.envs")
warnings.filterwarnings("ignore", category=DeprecationWarning)


def pendulum():
    env = envs.GymEnv("Pendulum-v1")
    env.set_seed(0)
    return env


def flat_batch(lengths, done_last=(True,), ids=True):
    """A stock collector's flat layout: trajectories of these lengths one after another,
    rewards 1, 2, 3, ... in order."""
    n = sum(lengths)
    done = torch.zeros(n, 1, dtype=torch.bool)
    traj = torch.zeros(n, dtype=torch.long)
    start = 0
    for i, length in enumerate(lengths):
        traj[start : start + length] = i
        if done_last[i % len(done_last)]:
            done[start + length - 1] = True
        start += length
    td = TensorDict(
        {
            "observation": torch.arange(n, dtype=torch.float32).unsqueeze(-1),
            "action": torch.zeros(n, 1),
            ("next", "observation"): torch.arange(1, n + 1, dtype=torch.float32).unsqueeze(-1),
            ("next", "reward"): torch.arange(1, n + 1, dtype=torch.float32).unsqueeze(-1),
            ("next", "done"): done,
        },
        batch_size=[n],
    )
    if ids:
        td.set(("collector", "traj_ids"), traj)
    return td


# ------------------------------------------------------------------------------------ layouts
@pytest.mark.parametrize("ids", [True, False], ids=["traj_ids", "done flags"])
def test_a_flat_batch_splits_into_episodes(ids):
    batch = flat_batch([3, 2], ids=ids)
    episodes = as_episodes(batch, keep_index=True)
    assert episodes.shape == (2, 3)
    assert episodes.get(("collector", "mask")).tolist() == [[True] * 3, [True, True, False]]
    assert episode_returns(batch).tolist() == [1 + 2 + 3, 4 + 5]
    assert complete_episodes(episodes).tolist() == [True, True]
    back = scatter_back(episodes.get(("next", "reward")), episodes, batch)
    assert torch.equal(back, batch.get(("next", "reward")))


def test_a_padded_batch_with_its_own_mask_key():
    batch = TensorDict({("next", "reward"): torch.ones(2, 3, 1),
                        "valid": torch.tensor([[1, 1, 0], [1, 1, 1]], dtype=torch.bool)},
                       batch_size=[2, 3])  # fmt: skip
    assert episode_returns(as_episodes(batch, mask_key="valid")).tolist() == [2.0, 3.0]


def test_a_batch_without_mask_ids_or_done_names_them():
    batch = TensorDict({("next", "reward"): torch.ones(4, 1)}, batch_size=[4])
    either = (
        r"needs one of the batch entries \('collector', 'traj_ids'\) or \('next', 'done'\) "
        r"\(either suffices\); the batch has \('next', 'reward'\)"
    )
    with pytest.raises(KeyError, match=either):
        as_episodes(batch)
    as_episodes(batch.set(("next", "done"), torch.ones(4, 1, dtype=torch.bool)))  # one is enough


def test_build_windows_names_a_missing_key():
    with pytest.raises(KeyError, match="needs the batch entries action;"):
        build_windows(flat_batch([3]).exclude("action"), "g1", 1)


def test_build_windows_names_an_unknown_model():
    with pytest.raises(ValueError, match=r"kind='g_2' is not an environment model.*'g1'.*'g3'"):
        build_windows(flat_batch([3]), "g_2", 1)


def test_build_windows_reads_a_flat_batch_by_episode():
    _, y, episode = build_windows(flat_batch([3, 2]), "g2", 2, state_change=False)
    assert episode.tolist() == [0, 0, 1]  # windows never cross the episode boundary
    assert y[:, 0].tolist() == [1.0, 2.0, 4.0]


# ----------------------------------------------------------------------------------- recorder
def test_the_recorder_counts_episodes_whole_across_batches():
    """Episodes cut by the batch's end are carried over by trajectory id."""
    state = LifelongState(num_periods=1, iterations=2)
    recorder = IterationRecorder(state)
    first = flat_batch([3, 2], done_last=(True, False))  # the second episode runs on
    second = flat_batch([2, 2])
    second.set(("collector", "traj_ids"), torch.tensor([1, 1, 2, 2]))
    recorder.record_batch(first)
    state.iteration = 1
    recorder.record_batch(second)
    assert state.returns[0, 0] == 6.0  # only the finished episode
    assert state.returns[0, 1] == ((4 + 5 + 1 + 2) + (3 + 4)) / 2
    assert state.env_steps == 9


def test_the_recorder_refuses_a_batch_where_no_episode_ends():
    recorder = IterationRecorder(LifelongState(num_periods=1, iterations=1))
    with pytest.raises(ValueError, match="frames_per_batch"):
        recorder.record_batch(flat_batch([4], done_last=(False,)))


def test_the_recorder_on_a_stock_collector():
    collector = Collector(pendulum(), None, frames_per_batch=300, total_frames=600)
    state = LifelongState(num_periods=1, iterations=2)
    recorder = IterationRecorder(state)
    for i, batch in enumerate(collector):
        state.iteration = i
        recorder.record_batch(batch)
    collector.shutdown()
    assert np.isfinite(state.returns).all() and state.env_steps == 600


# ------------------------------------------------------------------------------ env and tasks
def test_task_schedule_on_a_stock_env_without_a_protocol_says_how():
    with pytest.raises(TypeError, match=r"apply_task.*task_key.*set_task"):
        envs.TransformedEnv(pendulum(), TaskSchedule(torch.tensor([[2.0]])))


def test_task_schedule_with_apply_task_sets_gravity():
    def gravity(env, task, rows):
        env.unwrapped.g = float(task[0])

    schedule = TaskSchedule(torch.tensor([[2.0], [16.0]]), apply_task=gravity)
    env = envs.TransformedEnv(pendulum(), schedule)
    schedule.set_period(1)
    assert env.base_env.unwrapped.g == 16.0
    with pytest.raises(ValueError, match="not both"):
        TaskSchedule(torch.tensor([[2.0]]), apply_task=gravity, task_key="task")


@pytest.mark.parametrize("batched", ["SerialEnv", "ParallelEnv"])
@pytest.mark.parametrize("route", ["apply_task", "set_task"])
def test_task_schedule_on_a_batched_env_points_to_task_key(batched, route):
    """A task set on a batched env never reaches its sub-envs (and torchrl's ``__getattr__``
    recursed on the look-up): refused when attached, naming the route that works."""

    def gravity(env, task, rows):
        env.unwrapped.g = float(task[0])

    kwargs = {"apply_task": gravity} if route == "apply_task" else {}
    env = getattr(envs, batched)(2, pendulum)
    expected = (
        rf"{batched} through {'apply_task' if route == 'apply_task' else 'the env.s set_task'}"
        r".*For a batched env, put the task in the reset tensordict: "
        r'TaskSchedule\(tasks, task_key="task"\) on the outer env and TaskFromReset.*each worker'
        r".*docs/examples/llirl_on_stock_parts.py"
    )
    with pytest.raises(TypeError, match=expected):
        envs.TransformedEnv(env, TaskSchedule(torch.tensor([[2.0]]), **kwargs))
    env.close(raise_if_closed=False)


def test_episode_collector_on_an_unbatched_env():
    env = pendulum()
    with pytest.raises(ValueError, match="max_steps"):
        EpisodeCollector(env, None)
    policy = envs.utils.RandomPolicy(env.action_spec)
    batch = EpisodeCollector(env, policy, max_steps=50).rollout()
    assert batch.shape == (1, 50) and bool(batch.get(("collector", "mask")).all())


def test_episode_collector_on_a_serial_env():
    env = envs.SerialEnv(2, pendulum)
    batch = EpisodeCollector(env, envs.utils.RandomPolicy(env.action_spec), max_steps=30).rollout()
    assert batch.shape == (2, 30)
    env.close(raise_if_closed=False)


def test_episode_collector_refuses_a_2d_batch():
    with pytest.raises(ValueError, match="batch_size"):
        EpisodeCollector(type("E", (), {"batch_size": torch.Size([2, 2])})(), None)


# ----------------------------------------------------------------------------- library, losses
def test_the_library_swaps_only_its_modules_share_of_the_optimiser():
    actor, critic = torch.nn.Linear(3, 2), torch.nn.Linear(3, 1)
    optimizer = torch.optim.Adam([*actor.parameters(), *critic.parameters()], lr=1e-2)

    def step():
        optimizer.zero_grad()
        (actor(torch.ones(1, 3)).sum() + critic(torch.ones(1, 3)).sum()).backward()
        optimizer.step()

    library = PolicyLibrary()
    step()
    library.add(actor.state_dict(), PolicyLibrary.share(actor, optimizer))
    library.load(0, actor, optimizer)
    step()
    library.store(actor, optimizer)
    library.add(actor.state_dict())  # a second cluster with a fresh optimiser share
    library.load(1, actor, optimizer)
    critic_steps = [float(optimizer.state[p]["step"]) for p in critic.parameters()]
    assert critic_steps == [2.0, 2.0]  # untouched by the swap
    assert all(p not in optimizer.state for p in actor.parameters())
    library.load(0, actor, optimizer)
    assert [float(optimizer.state[p]["step"]) for p in actor.parameters()] == [2.0, 2.0]
    with pytest.raises(ValueError, match="does not train"):
        library.load(0, actor, torch.optim.Adam(critic.parameters()))
    with pytest.raises(TypeError, match="share"):
        library.add(actor.state_dict(), optimizer.state_dict())


def test_shared_parameters_stay_live_across_clusters():
    """A two-layer net whose first layer is shared: loading a cluster swaps only the second
    layer; the first keeps its live values and its Adam state, the comparison's candidate sees
    the same merge, and a name that matches nothing is refused listing the entries."""
    net = torch.nn.Sequential(torch.nn.Linear(2, 3), torch.nn.Linear(3, 1))
    optimizer = torch.optim.Adam(net.parameters(), lr=0.1)
    library = PolicyLibrary(shared=["0"])
    library.check_shared(net)
    with torch.no_grad():
        for p in net.parameters():
            p.fill_(1.0)
    library.add(net.state_dict())  # cluster 0: everything 1
    library.load(0, net, optimizer)
    optimizer.zero_grad()
    net(torch.ones(1, 2)).sum().backward()
    optimizer.step()  # Adam's first step moves every entry by lr: 1 -> 0.9
    library.store(net, optimizer)
    with torch.no_grad():
        for p in net.parameters():
            p.fill_(5.0)
    library.add(net.state_dict())  # cluster 1: everything 5, no optimiser state
    library.load(1, net, optimizer)
    assert torch.equal(net[0].weight, torch.full((3, 2), 5.0))  # shared: live values kept
    assert torch.equal(net[1].weight, torch.full((1, 3), 5.0))
    assert all(float(optimizer.state[p]["step"]) == 1.0 for p in net[0].parameters())
    assert all(p not in optimizer.state for p in net[1].parameters())
    library.store(net, optimizer)
    library.load(0, net, optimizer)
    assert torch.equal(net[0].weight, torch.full((3, 2), 5.0))
    assert torch.allclose(net[1].weight, torch.full((1, 3), 0.9))
    assert all(float(optimizer.state[p]["step"]) == 1.0 for p in net[1].parameters())
    library.store(net, optimizer)
    library.load(1, net, optimizer, keep=["1"])  # for this load, layer 1 stays live too
    assert torch.equal(net[0].weight, torch.full((3, 2), 5.0))
    assert torch.allclose(net[1].weight, torch.full((1, 3), 0.9))
    assert all(float(optimizer.state[p]["step"]) == 1.0 for p in net[1].parameters())
    candidate = library.policy(1, net)
    assert torch.equal(candidate["0.weight"], net[0].weight)
    assert torch.equal(candidate["1.weight"], torch.full((1, 3), 5.0))
    with pytest.raises(ValueError, match=r"shared: \['trunk'\] match no entry.*0.weight"):
        PolicyLibrary(shared=["trunk"]).check_shared(net)
    with pytest.raises(TypeError, match="list of names"):
        PolicyLibrary(shared="0")


def stock_actor():
    net = torch.nn.Sequential(MLP(in_features=1, out_features=2, num_cells=[8]),
                              NormalParamExtractor())  # fmt: skip
    return ProbabilisticActor(
        TensorDictModule(net, ["observation"], ["loc", "scale"]),
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
    )


def test_reinforce_with_a_stock_probabilistic_actor():
    actor = stock_actor()
    batch = flat_batch([3, 2])
    batch.set("action", torch.full((5, 1), 0.5))
    loss = ReinforceLoss(actor, gamma=0.9)(batch)["loss_objective"]
    episodes = as_episodes(batch)
    log_prob = actor.get_dist(episodes).log_prob(episodes.get("action"))
    expected = reinforce_objective(log_prob, episodes.get(("next", "reward")).squeeze(-1),
                                   episodes.get(("collector", "mask")), 0.9)  # fmt: skip
    assert torch.allclose(loss, expected)
    loss.backward()
    assert all(p.grad is not None for p in actor.parameters())


def test_the_baseline_advantage_on_a_flat_batch_matches_the_padded_one():
    batch = flat_batch([3, 2])
    padded = as_episodes(batch)
    LinearBaselineAdvantage(1)(padded)
    out = LinearBaselineAdvantage(1)(batch)
    mask = padded.get(("collector", "mask"))
    assert torch.allclose(out.get("advantage"), padded.get("advantage")[mask])
    with pytest.raises(KeyError, match="reward"):
        LinearBaselineAdvantage(1)(batch.exclude(("next", "reward")))
