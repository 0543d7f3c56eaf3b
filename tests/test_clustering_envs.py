"""The default mixture on environments whose tasks differ by small per-step amounts, as a user
meets them: a stock gymnasium env through stock torchrl parts, and MuJoCo locomotion."""

from __future__ import annotations

import pytest
import torch
from sklearn.metrics import adjusted_rand_score

from llirl.collectors import EpisodeCollector
from llirl.mixture import EnvModelMixture, build_windows
from llirl.policies import UniformPolicy

POWERS = (0.0015, 0.0030, 0.0045)
TRUTH = [0, 1, 2, 1, 0, 2, 1]


def _set_power(env, task: torch.Tensor, rows: torch.Tensor | None) -> None:
    env.unwrapped.power = float(task.reshape(-1)[0])


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_stock_mountain_car_with_its_own_999_step_episodes(seed):
    """``GymEnv("MountainCarContinuous-v0")``, the engine power recurring A B C B A C B, a stock
    ``Collector`` + ``ClipPPOLoss`` + ``Trainer``, ``TaskSchedule(apply_task=...)``, the mixture
    with its defaults, and one uniform exploration episode of the env's own 999 steps a period
    (the recipe of docs/own_env.md): the clusters are the powers."""
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.envs import GymEnv, TransformedEnv
    from torchrl.envs.utils import RandomPolicy
    from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
    from torchrl.objectives import ClipPPOLoss
    from torchrl.trainers import Trainer

    from llirl.methods import ClusterInferenceHook, PolicyLibrary, PolicyWriteBackHook
    from llirl.periods import IterationRecorder, LifelongState, PeriodClock
    from llirl.transforms import TaskSchedule

    torch.manual_seed(seed)
    tasks = torch.tensor([[POWERS[k]] for k in TRUTH])
    schedule = TaskSchedule(tasks, apply_task=_set_power)
    env = TransformedEnv(GymEnv("MountainCarContinuous-v0"), schedule)
    env.set_seed(seed)
    net = torch.nn.Sequential(MLP(in_features=2, out_features=2, num_cells=[16]),
                              NormalParamExtractor())  # fmt: skip
    actor = ProbabilisticActor(TensorDictModule(net, ["observation"], ["loc", "scale"]),
                               in_keys=["loc", "scale"], distribution_class=TanhNormal,
                               distribution_kwargs={"low": -1.0, "high": 1.0},
                               return_log_prob=True)  # fmt: skip
    critic = ValueOperator(MLP(in_features=2, out_features=1, num_cells=[16]), ["observation"])
    loss = ClipPPOLoss(actor, critic)
    optimizer = torch.optim.Adam(loss.parameters(), lr=3e-4)
    frames, total = 999, 999 * len(TRUTH)  # one PPO iteration (one whole episode) a period
    collector = Collector(env, actor, frames_per_batch=frames, total_frames=total,
                          reset_at_each_iter=True)  # fmt: skip
    explorer = Collector(env, RandomPolicy(env.action_spec), frames_per_batch=999,
                         reset_at_each_iter=True)  # fmt: skip
    trainer = Trainer(collector=collector, total_frames=total, frame_skip=1,
                      optim_steps_per_batch=1, loss_module=loss, optimizer=optimizer,
                      progress_bar=False)  # fmt: skip
    state = LifelongState(num_periods=len(TRUTH), iterations=1)
    PeriodClock(state, schedule).register(trainer)
    IterationRecorder(state).register(trainer)
    library = PolicyLibrary()
    inference = ClusterInferenceHook(EnvModelMixture(3, 2), library, actor, explorer,
                                     model="g2", window=1, optimizer=optimizer, state=state,
                                     action_bounds=(-1.0, 1.0))  # fmt: skip
    inference.register(trainer)
    PolicyWriteBackHook(library, actor, optimizer).register(trainer)
    trainer.train()
    env.close(raise_if_closed=False)
    assert adjusted_rand_score(TRUTH, inference.assignments) >= 0.8, inference.assignments


@pytest.mark.parametrize(
    ("robot", "seed"),
    [("ant", 0), pytest.param("ant", 1, marks=pytest.mark.slow),
     *[pytest.param(r, s, marks=pytest.mark.slow)
       for r in ("halfcheetah", "hopper") for s in (0, 1)]],
)  # fmt: skip
def test_locomotion_target_velocities_recurring(robot, seed):
    """Three target velocities recurring over 9 periods, the env config's exploration (3 uniform
    batches of 16 episodes) and model (``gr``: the reward from the step's forward velocity), the
    mixture with its defaults: the velocities are the clusters."""
    from llirl.envs import LocomotionEnv

    velocities = {"ant": (0.05, 0.25, 0.45), "halfcheetah": (0.2, 0.8, 1.4),
                  "hopper": (0.1, 0.5, 0.9)}[robot]  # fmt: skip
    truth = [0, 1, 2, 1, 0, 2, 1, 0, 2]
    env = LocomotionEnv(robot, batch_size=16, generator=torch.Generator().manual_seed(seed))
    explorer = EpisodeCollector(env, UniformPolicy(
        env.action_low, env.action_high, env.act_dim,
        generator=torch.Generator().manual_seed(seed)))  # fmt: skip
    mixture, found = None, []
    for k in truth:
        env.set_task(torch.tensor([velocities[k]]))
        parts = [build_windows(explorer.rollout(), "gr", 1) for _ in range(3)]
        x = torch.cat([p[0] for p in parts])
        y = torch.cat([p[1] for p in parts])
        episodes = torch.cat([p[2] + 16 * i for i, p in enumerate(parts)])
        if mixture is None:
            mixture = EnvModelMixture(x.shape[1], 1, generator=torch.Generator().manual_seed(seed))
        found.append(mixture.infer(x, y, episodes).cluster)
    assert mixture is not None and mixture.num_clusters == 3, found
    assert adjusted_rand_score(truth, found) == 1.0, found


def test_gr_windows_are_the_velocities_and_their_rewards():
    """``gr`` reads what the reward was computed from: on the velocity tasks the step's ``v_x``,
    and the reward is ``alive - c |v_x - v_goal|`` of it on every valid step; the torchrl path
    (``env.rollout``) publishes the same entry."""
    from llirl.envs import LocomotionEnv

    env = LocomotionEnv("hopper", batch_size=4, horizon=20,
                        generator=torch.Generator().manual_seed(0))  # fmt: skip
    env.set_task(torch.tensor([0.7]))
    collector = EpisodeCollector(
        env, UniformPolicy(-1.0, 1.0, env.act_dim, generator=torch.Generator().manual_seed(1))
    )
    x, y, _ = build_windows(collector.rollout(), "gr", 1)
    assert x.shape[1] == 1 and x.shape[0] == y.shape[0] > 0
    expected = env.alive_bonus - env.velocity_coef * (x - 0.7).abs()
    torch.testing.assert_close(y, expected)
    x2, y2, _ = build_windows(collector.rollout(), "gr", 2)  # two steps a sample
    assert x2.shape[1] == y2.shape[1] == 2
    torch.testing.assert_close(y2, env.alive_bonus - env.velocity_coef * (x2 - 0.7).abs())
    data = env.rollout(5)
    assert data.get(("next", "reward_input")).shape == (4, 5, 1)


def test_gr_on_an_env_without_a_reward_input_is_refused_naming_the_setting(tmp_path):
    from llirl.errors import ConfigError
    from llirl.trainer import build_run
    from tests.conftest import TINY, compose_config

    with pytest.raises(ConfigError) as info:
        build_run(compose_config(*TINY, "method=llirl", "method.model=gr"), tmp_path)
    assert info.value.key == "method.model" and "reward input" in str(info.value)
