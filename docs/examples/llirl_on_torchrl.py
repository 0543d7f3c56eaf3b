"""LLIRL's mixture and hooks on a stock torchrl Trainer, outside the project's pipeline.

Two goals alternate; the mixture finds two clusters and the hooks swap the matching policy in
at every period start. Run it with ``python docs/examples/llirl_on_torchrl.py``.
"""

import torch
from torchrl.envs import TransformedEnv
from torchrl.trainers import DefaultOptimizationStepper, Trainer

from llirl.collectors import EpisodeCollector
from llirl.envs import NavigationEnv
from llirl.methods import ClusterInferenceHook, PolicyLibrary, PolicyWriteBackHook
from llirl.mixture import EnvModelMixture
from llirl.objectives import ReinforceLoss
from llirl.policies import GaussianMLPActor, UniformPolicy
from llirl.trainer import IterationRecorder, LifelongState, PeriodClock
from llirl.transforms import TaskSchedule

torch.manual_seed(0)
goals = torch.tensor([[0.4, 0.4], [-0.4, -0.4], [0.4, 0.4], [-0.4, -0.4]])
periods, iterations = len(goals), 5
schedule = TaskSchedule(goals)
env = TransformedEnv(NavigationEnv("goal", batch_size=16), schedule)
actor = GaussianMLPActor(2, 2)
optimizer = torch.optim.SGD(actor.parameters(), lr=0.02)
trainer = Trainer(
    collector=EpisodeCollector(env, actor, total_batches=periods * iterations),
    total_frames=10**9,
    frame_skip=1,
    optim_steps_per_batch=1,
    loss_module=ReinforceLoss(actor),
    optimizer=optimizer,
    optimization_stepper=DefaultOptimizationStepper(),
    clip_norm=1.0,
    progress_bar=False,
)
state = LifelongState(num_periods=periods, iterations=iterations)
PeriodClock(state, schedule).register(trainer)
IterationRecorder(state).register(trainer)

window = 4  # h: the model sees 4 consecutive (s, a) pairs and predicts the 4 rewards (g1)
mixture = EnvModelMixture(window * 4, window * 1, zeta=1.0)
library = PolicyLibrary()
explorer = EpisodeCollector(env, UniformPolicy(-0.1, 0.1, 2))
inference = ClusterInferenceHook(
    mixture, library, actor, explorer, model="g1", window=window, optimizer=optimizer, state=state
)
inference.register(trainer)
PolicyWriteBackHook(library, actor, optimizer).register(trainer)

trainer.train()
print("clusters per period:", [c + 1 for c in inference.assignments])
print("mean return per period:", state.returns.mean(axis=1).round(2).tolist())
