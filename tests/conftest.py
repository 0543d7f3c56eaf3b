"""Shared fixtures: configurations composed from the real ``conf/`` with tiny overrides."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

import llirl  # noqa: F401  (registers the config schemas the YAML files build on)

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"

#: Overrides that shrink a run to seconds while keeping every piece.
TINY = ["schedule.num_periods=2", "train.iterations=3", "train.episodes=4", "logger=none"]


def compose_config(*overrides: str, config_name: str = "config") -> DictConfig:
    """The configuration ``python -m pipelines.lifelong <overrides>`` would run."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name=config_name, overrides=list(overrides))


def returns_before_and_after_pretraining(tmp_path: Path, *overrides: str) -> tuple[float, float]:
    """Random-task return of the initial policy and of the pre-trained universal policy."""
    from llirl.trainer import build_run

    cache = f"method.pretrain_cache_dir={tmp_path / 'cache'}"
    cfg = compose_config(*overrides, "logger=none", "schedule.num_periods=1", "train.iterations=1",
                         cache)  # fmt: skip
    run = build_run(cfg, tmp_path / "run")
    before = random_task_return(run.actor, seed=11)
    run.train()
    run.actor.load_state_dict(run.method.universal)
    return before, random_task_return(run.actor, seed=11)


def random_task_return(actor, seed: int) -> float:
    """Mean return of ``actor`` over 3 x 64 episodes of navigation/goal, one random task each."""
    from torchrl.envs import TransformedEnv

    from llirl.collectors import EpisodeCollector, episode_returns
    from llirl.envs import NavigationEnv
    from llirl.transforms import TaskSchedule

    base = NavigationEnv("goal", batch_size=64)
    schedule = TaskSchedule(
        sampler=base.task_sampler(), randomize=True, generator=torch.Generator().manual_seed(seed)
    )
    collector = EpisodeCollector(TransformedEnv(base, schedule), actor)
    return float(torch.stack([episode_returns(collector.rollout()) for _ in range(3)]).mean())


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)
