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
from llirl.periods import IterationRecorder, LifelongState, PeriodClock
from llirl.policies import GaussianMLPActor, UniformPolicy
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

# The environment model g1 reads one step (s, a) = 4 numbers and predicts its reward. The
# mixture's defaults (normalised data, evidence in effective samples, zeta = 1e-9) need no
# tuning here.
mixture = EnvModelMixture(4, 1)
library = PolicyLibrary()
explorer = EpisodeCollector(env, UniformPolicy(-0.1, 0.1, 2))
inference = ClusterInferenceHook(
    mixture,
    library,
    actor,
    explorer,
    model="g1",
    window=1,
    optimizer=optimizer,
    state=state,
    action_bounds=(-0.1, 0.1),
)
inference.register(trainer)
PolicyWriteBackHook(library, actor, optimizer).register(trainer)

trainer.train()
found = [c + 1 for c in inference.assignments]
print("clusters per period:", found)
assert found == [1, 2, 1, 2], found  # the two goals, told apart and revisited
print("mean return per period:", state.returns.mean(axis=1).round(2).tolist())
