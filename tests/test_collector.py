"""EpisodeCollector: complete episodes, masks, and the fast path equal to torchrl's rollout."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import RewardSum, TransformedEnv

from llirl.collectors import EpisodeCollector, episode_returns
from llirl.envs import NavigationEnv
from llirl.transforms import TaskSchedule


class ConstantPolicy(TensorDictModuleBase):
    """Always (0.1, 0): a deterministic policy for exact comparisons."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        obs = td.get("observation")
        td.set("action", torch.tensor([0.1, 0.0]).expand(obs.shape))
        return td


def make_env(horizon: int = 5) -> TransformedEnv:
    base = NavigationEnv("goal", batch_size=2, horizon=horizon)
    schedule = TaskSchedule(torch.zeros(1, 2))
    env = TransformedEnv(base, schedule)
    base.set_task(torch.tensor([[0.2, 0.0], [-0.4, 0.4]]))
    return env


def test_layout_and_early_termination_mask():
    collector = EpisodeCollector(make_env(), ConstantPolicy(), total_batches=1)
    batch = collector.rollout()
    assert batch.shape == (2, 5)
    mask = batch["collector", "mask"]
    # row 0 reaches (0.2, 0) at its second step; row 1 runs to the time limit
    assert mask.tolist() == [[True, True, False, False, False], [True] * 5]
    assert batch["next", "terminated"][0, 1].item() and batch["next", "truncated"][1, -1].item()
    assert batch["next", "done"].squeeze(-1).sum(1).tolist() == [1, 1]
    assert batch["next", "reward"][0, 2:].abs().sum() == 0  # padded steps carry no reward
    expected0 = -(0.1 + 1e-4) - (0.0 + 1e-4)
    assert episode_returns(batch)[0].item() == pytest.approx(expected0, abs=1e-5)
    assert collector.frames == 7


def test_fast_path_equals_torchrl_rollout():
    fast = EpisodeCollector(make_env(), ConstantPolicy())
    # Any per-step transform sends the collector through the env's own rollout.
    slow_env = make_env()
    slow_env.append_transform(RewardSum())
    slow = EpisodeCollector(slow_env, ConstantPolicy())
    assert fast._fast_env is not None and slow._fast_env is None
    a, b = fast.rollout(), slow.rollout()
    assert torch.equal(a["collector", "mask"], b["collector", "mask"])
    mask = a["collector", "mask"]
    for key in ("observation", "action", ("next", "observation"), ("next", "reward")):
        assert torch.allclose(a[key][mask], b[key][mask]), key


def test_iterator_yields_total_batches():
    collector = EpisodeCollector(make_env(horizon=3), ConstantPolicy(), total_batches=4)
    batches = list(collector)
    assert len(batches) == 4
    ids = torch.stack([b["collector", "traj_ids"][:, 0] for b in batches]).flatten()
    assert ids.tolist() == list(range(8))
    assert collector.state_dict()["batches"] == 4


def test_randomising_schedule_draws_new_tasks_per_batch():
    base = NavigationEnv("goal", batch_size=4, horizon=3)
    schedule = TaskSchedule(sampler=base.task_sampler(), randomize=True)
    collector = EpisodeCollector(TransformedEnv(base, schedule), ConstantPolicy())
    collector.rollout()
    first = base.task.clone()
    collector.rollout()
    assert len({tuple(r) for r in first.tolist()}) == 4
    assert not torch.equal(first, base.task)


def test_gaussian_log_probs_once_a_rollout_equal_those_of_each_step():
    """A GaussianMLPActor's log-densities, computed once per rollout from the stacked noise, are
    bit-identical to those its ``sample`` gives step by step (the path of any other policy)."""
    from llirl.policies.gaussian import GaussianMLPActor

    class StepByStep(GaussianMLPActor):
        def sample(self, observation):  # overridden: the collector calls it every step
            return super().sample(observation)

    batches = []
    for cls in (GaussianMLPActor, StepByStep):
        torch.manual_seed(0)
        actor = cls(2, 2, hidden=(8,), generator=torch.Generator().manual_seed(3))
        batches.append(EpisodeCollector(make_env(horizon=20), actor).rollout())
    fast, slow = batches
    assert torch.equal(fast["action"], slow["action"])
    assert torch.equal(fast["action_log_prob"], slow["action_log_prob"])
    assert fast["action_log_prob"].shape == fast["collector", "mask"].shape
