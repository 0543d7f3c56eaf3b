"""Adaptive: windows of observations, and training log-probabilities equal to collection's."""

from __future__ import annotations

import torch
from torchrl.envs import TransformedEnv

from llirl.collectors import EpisodeCollector
from llirl.envs import NavigationEnv
from llirl.policies import RecurrentGaussianActor
from llirl.trainer import build_run
from llirl.transforms import TaskSchedule
from tests.conftest import TINY, compose_config


def collect(history: int = 5):
    torch.manual_seed(0)
    base = NavigationEnv("goal", batch_size=6, horizon=20)
    env = TransformedEnv(base, TaskSchedule(torch.tensor([[0.3, -0.2]])))
    base.set_task(torch.tensor([0.3, -0.2]))
    actor = RecurrentGaussianActor(2, 2, history=history, embed=16, hidden=16,
                                   generator=torch.Generator().manual_seed(1))  # fmt: skip
    return actor, EpisodeCollector(env, actor).rollout()


def test_windows_hold_the_last_observations():
    _, batch = collect(history=3)
    obs, win = batch["observation"], batch["observation_history"]
    assert win.shape == (6, obs.shape[1], 3, 2)
    assert torch.equal(win[:, 0], obs[:, :1].expand(-1, 3, -1))  # first obs repeated
    assert torch.equal(win[:, 1, :2], obs[:, :1].expand(-1, 2, -1))
    assert torch.equal(win[:, 5], obs[:, 3:6])  # steps 3, 4, 5
    assert torch.equal(win[:, :, -1], obs)


def test_training_log_probs_equal_collection_log_probs():
    actor, batch = collect()
    mask = batch["collector", "mask"]
    replay = actor.log_prob(batch["observation_history"], batch["action"])
    assert torch.allclose(replay[mask], batch["action_log_prob"][mask], atol=1e-5)


def test_adaptive_end_to_end(tmp_path):
    cfg = compose_config(*TINY, "method=adaptive", "method.pretrain_iterations=2",
                         "method.embed=16", "method.hidden=16",
                         f"method.pretrain_cache_dir={tmp_path / 'cache'}")  # fmt: skip
    run = build_run(cfg, tmp_path / "run")
    summary = run.train()
    assert summary["status"] == "complete" and summary["method"] == "adaptive"
    assert isinstance(run.actor, RecurrentGaussianActor)
    assert run.loss.tensor_keys.observation == "observation_history"
    assert summary["pretrain_env_steps"] > 0
