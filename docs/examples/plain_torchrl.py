"""The project's pieces in a plain torchrl script: no Hydra, no pipeline.

A batched navigation environment whose goal changes every period through ``TaskSchedule``, the
complete-episode collector, the REINFORCE loss on a stock torchrl ``Trainer``, and the
``PeriodClock`` hook that turns the trainer's batches into periods.
Run it with ``python docs/examples/plain_torchrl.py``.
"""

import torch
from torchrl.envs import TransformedEnv
from torchrl.trainers import DefaultOptimizationStepper, Trainer

from llirl.collectors import EpisodeCollector
from llirl.envs import NavigationEnv
from llirl.objectives import ReinforceLoss
from llirl.periods import IterationRecorder, LifelongState, PeriodClock
from llirl.policies import GaussianMLPActor
from llirl.transforms import TaskSchedule

torch.manual_seed(0)
periods, iterations = 3, 10
base = NavigationEnv("goal", batch_size=16)
schedule = TaskSchedule(base.task_sampler().sample(periods, torch.Generator().manual_seed(0)))
env = TransformedEnv(base, schedule)
actor = GaussianMLPActor(env.obs_dim, env.act_dim)
trainer = Trainer(
    collector=EpisodeCollector(env, actor, total_batches=periods * iterations),
    total_frames=10**9,
    frame_skip=1,
    optim_steps_per_batch=1,
    loss_module=ReinforceLoss(actor, gamma=0.99),
    optimizer=torch.optim.SGD(actor.parameters(), lr=0.02),
    optimization_stepper=DefaultOptimizationStepper(),
    clip_norm=1.0,
    progress_bar=False,
)
state = LifelongState(num_periods=periods, iterations=iterations)
PeriodClock(state, schedule).register(trainer)
IterationRecorder(state).register(trainer)
trainer.train()
print("mean return per period:", state.returns.mean(axis=1).round(2).tolist())
# Every iteration of every period was recorded, and the last period ran on the last goal.
assert state.periods_done == periods and not torch.isnan(torch.from_numpy(state.returns)).any()
assert torch.equal(base.task[0], schedule.tasks[-1]), (base.task[0], schedule.tasks[-1])
print("periods done:", state.periods_done, "of", periods)
