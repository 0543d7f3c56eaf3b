"""LLIRL's hooks on stock torchrl parts only: Pendulum with recurring gravity, PPO with a critic.

Everything here is torchrl's: ``GymEnv("Pendulum-v1")`` (no subclass: gravity is set by a
small function), a ``Collector`` with its default batches, ``ClipPPOLoss`` with a critic, one
``Adam`` over actor and critic, a stock ``Trainer``. What llirl adds is the period structure
(``TaskSchedule``, ``PeriodClock``, ``IterationRecorder``) and LLIRL itself
(``EnvModelMixture``, ``ClusterInferenceHook``, ``PolicyLibrary``, ``PolicyWriteBackHook``).

The script checks what it claims and fails loudly otherwise:

- the clusters are the gravities: the assignments equal the true sequence up to the clusters'
  names;
- every revisit starts from the weights its cluster last wrote back (on a batched env, where
  the hook also runs the last policy on the same random numbers, from the last policy when that
  is clearly better: ``inference.starts`` says which);
- the critic, which the library does not swap, keeps its optimiser state: its Adam step count
  only ever goes up (the actor's share of the state follows the clusters).

Run ``python docs/examples/llirl_on_stock_parts.py`` (one env), ``... serial`` (a ``SerialEnv``
of 4) or ``... parallel`` (a ``ParallelEnv`` of 4). With 4 sub-envs the task travels in the reset
tensordict (``TaskSchedule(task_key=...)`` outside, ``TaskFromReset`` in each worker).
"""

from __future__ import annotations

import sys

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torchrl.collectors import Collector
from torchrl.envs import GymEnv, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import RandomPolicy
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.trainers import Trainer

from llirl.methods import ClusterInferenceHook, PolicyLibrary, PolicyWriteBackHook
from llirl.mixture import EnvModelMixture
from llirl.periods import IterationRecorder, LifelongState, PeriodClock
from llirl.transforms import TaskFromReset, TaskSchedule

GRAVITY = (2.0, 9.8, 16.0)
TRUTH = [0, 1, 2, 1, 0, 2, 1]  # which gravity each period runs on
ITERATIONS = 2  # PPO iterations per period
HORIZON = 200  # Pendulum's time limit


def set_gravity(env: GymEnv, task: torch.Tensor, rows: torch.Tensor | None) -> None:
    """The task protocol of ``TaskSchedule``: put the task on the env, here gravity."""
    env.unwrapped.g = float(task.reshape(-1)[0])


def make_worker() -> TransformedEnv:
    return TransformedEnv(GymEnv("Pendulum-v1"), TaskFromReset(set_gravity, task_dim=1))


def make_env(kind: str, tasks: torch.Tensor) -> tuple[TransformedEnv, TaskSchedule, int]:
    """The env with its schedule, and how many episodes run side by side."""
    if kind == "gym":
        schedule = TaskSchedule(tasks, apply_task=set_gravity)
        return TransformedEnv(GymEnv("Pendulum-v1"), schedule), schedule, 1
    batched = {"serial": SerialEnv, "parallel": ParallelEnv}[kind](4, make_worker)
    schedule = TaskSchedule(tasks, task_key="task")
    return TransformedEnv(batched, schedule), schedule, 4


def main(kind: str = "gym") -> None:
    torch.manual_seed(0)
    tasks = torch.tensor([[GRAVITY[k]] for k in TRUTH])
    env, schedule, rows = make_env(kind, tasks)
    env.set_seed(0)
    net = torch.nn.Sequential(MLP(in_features=3, out_features=2, num_cells=[32]),
                              NormalParamExtractor())  # fmt: skip
    actor = ProbabilisticActor(
        TensorDictModule(net, ["observation"], ["loc", "scale"]),
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -2.0, "high": 2.0},
        return_log_prob=True,
    )
    critic = ValueOperator(MLP(in_features=3, out_features=1, num_cells=[32]), ["observation"])
    loss = ClipPPOLoss(actor, critic)
    optimizer = torch.optim.Adam(loss.parameters(), lr=3e-4)
    periods = len(TRUTH)
    frames = 2 * HORIZON * rows  # two whole episodes per row and batch
    # Both collectors share the env: each batch starts at a reset, so on the period's task.
    total = frames * periods * ITERATIONS
    collector = Collector(env, actor, frames_per_batch=frames, total_frames=total,
                          reset_at_each_iter=True)  # fmt: skip
    explorer = Collector(env, RandomPolicy(env.action_spec), frames_per_batch=4 * HORIZON,
                         reset_at_each_iter=True)  # fmt: skip
    trainer = Trainer(collector=collector, total_frames=total,
                      frame_skip=1, optim_steps_per_batch=4, loss_module=loss,
                      optimizer=optimizer, progress_bar=False)  # fmt: skip

    state = LifelongState(num_periods=periods, iterations=ITERATIONS)
    PeriodClock(state, schedule).register(trainer)
    IterationRecorder(state).register(trainer)
    library = PolicyLibrary()  # swaps the actor and only the actor's share of Adam's state
    # g2: one step (cos, sin, angular velocity, torque) -> the next observation
    inference = ClusterInferenceHook(EnvModelMixture(4, 3), library, actor, explorer,
                                     model="g2", window=1, optimizer=optimizer, state=state,
                                     action_bounds=(-2.0, 2.0))  # fmt: skip
    inference.register(trainer)
    PolicyWriteBackHook(library, actor, optimizer).register(trainer)

    written: dict[int, dict[str, torch.Tensor]] = {}
    critic_steps: list[float] = []
    revisits: list[tuple[int, str]] = []
    last_written: list[dict[str, torch.Tensor]] = []

    class Checks:
        """Listens after the hooks: the start of a revisit, the write-back at each end."""

        def on_period_start(self, period: int) -> None:
            cluster, start = inference.assignments[-1], inference.starts[-1]
            if cluster in written:
                live = actor.state_dict()
                expected = written[cluster] if start == "cluster" else last_written[0]
                assert all(torch.equal(live[k], v) for k, v in expected.items()), (
                    f"period {period + 1} did not start from the {start} policy's weights"
                )
                revisits.append((period + 1, start))

        def on_period_end(self, period: int) -> None:
            written[library.active] = {k: v.clone() for k, v in actor.state_dict().items()}
            last_written[:] = [written[library.active]]

    PeriodClock.of(trainer).add_listener(Checks())
    first_critic = next(critic.parameters())
    trainer.register_op(
        "post_optim", lambda: critic_steps.append(float(optimizer.state[first_critic]["step"]))
    )
    trainer.train()
    env.close(raise_if_closed=False)  # the trainer may have closed it with its collector

    found = inference.assignments
    names = {c: i for i, c in enumerate(dict.fromkeys(found))}
    truth_names = {t: i for i, t in enumerate(dict.fromkeys(TRUTH))}
    print("gravity per period: ", [GRAVITY[k] for k in TRUTH])
    print("cluster per period: ", [c + 1 for c in found])
    print("mean return per period:", state.returns.mean(axis=1).round(1).tolist())
    assert [names[c] for c in found] == [truth_names[t] for t in TRUTH], found
    assert [p for p, _ in revisits] == [4, 5, 6, 7], revisits
    print("revisits and the weights each started from:", revisits)
    assert critic_steps == sorted(critic_steps) and len(set(critic_steps)) == len(critic_steps)
    print(f"critic's Adam steps: 1 .. {critic_steps[-1]:.0f}, never rewound")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "gym")
