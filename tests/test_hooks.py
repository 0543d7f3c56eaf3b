"""PeriodClock and IterationRecorder on a stock torchrl Trainer built by hand."""

from __future__ import annotations

import numpy as np
import torch
from torchrl.envs import TransformedEnv
from torchrl.trainers import Trainer

from llirl.collectors import EpisodeCollector
from llirl.envs import NavigationEnv
from llirl.objectives import ReinforceLoss
from llirl.periods import IterationRecorder, LifelongState, PeriodClock
from llirl.policies import GaussianMLPActor
from llirl.transforms import TaskSchedule


class Journal:
    def __init__(self, name: str, log: list, env: NavigationEnv) -> None:
        self.name, self.log, self.env = name, log, env

    def on_period_start(self, period: int) -> None:
        self.log.append((self.name, "start", period, self.env.task[0].tolist()))

    def on_period_end(self, period: int) -> None:
        self.log.append((self.name, "end", period))


def test_hooks_on_a_plain_torchrl_trainer():
    torch.manual_seed(0)
    tasks = torch.tensor([[0.3, 0.3], [-0.3, 0.1], [0.2, -0.4]])
    base = NavigationEnv("goal", batch_size=4, horizon=10)
    schedule = TaskSchedule(tasks)
    env = TransformedEnv(base, schedule)
    actor = GaussianMLPActor(2, 2, hidden=(16,))
    collector = EpisodeCollector(env, actor, total_batches=3 * 2)
    loss = ReinforceLoss(actor)
    trainer = Trainer(
        collector=collector,
        total_frames=10**9,
        frame_skip=1,
        optim_steps_per_batch=1,
        loss_module=loss,
        optimizer=torch.optim.SGD(actor.parameters(), lr=0.01),
        progress_bar=False,
    )
    state = LifelongState(num_periods=3, iterations=2)
    clock = PeriodClock(state, schedule)
    clock.register(trainer)
    log: list = []
    clock.add_listener(Journal("a", log, base))
    clock.add_listener(Journal("b", log, base))
    IterationRecorder(state).register(trainer)
    assert PeriodClock.of(trainer) is clock

    trainer.train()

    starts = [e for e in log if e[1] == "start" and e[0] == "a"]
    assert [s[2] for s in starts] == [0, 1, 2]
    assert [s[3] for s in starts] == [t.tolist() for t in tasks]  # task set before the start
    # listeners run in order, ends before the next start
    assert [e[:3] for e in log[2:6]] == [
        ("a", "end", 0),
        ("b", "end", 0),
        ("a", "start", 1),
        ("b", "start", 1),
    ]
    assert state.complete and np.isfinite(state.returns).all()
    assert state.env_steps == collector.frames
