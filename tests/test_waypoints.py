"""The waypoint explorer: an env's own explorer that covers the region where its tasks differ."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from llirl.collectors.episodes import EpisodeCollector
from llirl.envs.navigation import NavigationEnv
from llirl.policies import UniformPolicy, WaypointExplorer
from llirl.policies.exploration import ExplorationPolicy
from tests.conftest import compose_config


def _explorer(seed: int = 0, **kwargs) -> WaypointExplorer:
    g = torch.Generator().manual_seed(seed)
    return WaypointExplorer(-0.1, 0.1, (-0.5, -0.5), (0.5, 0.5), generator=g, **kwargs)


def test_actions_head_for_the_waypoint_within_the_bounds():
    """Without noise the action is the clipped step to the waypoint; with it, still in bounds."""
    still = _explorer(noise=0.0)
    still.begin_rollout(3)
    assert still.waypoint is not None
    position = torch.zeros(3, 2)
    action, log_prob = still.sample(position)
    expected = (still.waypoint - position).clamp(-0.1, 0.1)
    assert torch.equal(action, expected) and log_prob.shape == (3,)
    noisy = _explorer(noise=1.0)
    actions = torch.cat([noisy.sample(torch.rand(8, 2) - 0.5)[0] for _ in range(50)])
    assert bool((actions.abs() <= 0.1).all()) and float(actions.std()) > 0.03


def test_a_waypoint_is_renewed_when_reached_or_held_too_long():
    explorer = _explorer(noise=0.0, hold=3)
    explorer.begin_rollout(2)
    assert explorer.waypoint is not None
    first = explorer.waypoint.clone()
    explorer.sample(torch.stack([first[0], torch.tensor([9.0, 9.0])]))  # row 0 is there
    assert not torch.equal(explorer.waypoint[0], first[0])
    assert torch.equal(explorer.waypoint[1], first[1])
    for _ in range(3):  # row 1 never gets there: renewed after hold steps
        explorer.sample(torch.full((2, 2), 9.0))
    assert not torch.equal(explorer.waypoint[1], first[1])


def test_a_batch_depends_on_the_generator_only_and_covers_the_task_region():
    """Each rollout starts afresh (the collector calls ``begin_rollout``): equal generator states
    give equal batches. From Type II's start, the explorer spreads over the square where the
    puddles lie, where uniform actions stay near the corner they start in."""
    env = NavigationEnv("puddle", batch_size=16)
    batches = []
    for _ in range(2):
        explorer = _explorer(seed=4)
        collector = EpisodeCollector(env, explorer)
        collector.rollout()  # a batch that leaves its waypoints behind
        batches.append(collector.rollout().get("observation"))
    assert torch.equal(*batches)
    positions = batches[0].reshape(-1, 2)
    uniform = EpisodeCollector(env, UniformPolicy(-0.1, 0.1, 2, generator=torch.Generator()))
    walk = uniform.rollout().get("observation").reshape(-1, 2)
    quadrants = [((positions[:, 0] > 0) == right) & ((positions[:, 1] > 0) == up)
                 for right in (False, True) for up in (False, True)]  # fmt: skip
    shares = [float(q.float().mean()) for q in quadrants]
    assert min(shares) > 0.1, shares
    assert float((walk > 0).all(-1).float().mean()) < 0.05  # the walk rarely reaches (+, +)


def test_the_env_mode_needs_an_explorer_and_passes_the_batch_start_on():
    uniform = UniformPolicy(-0.1, 0.1, 2)
    with pytest.raises(TypeError, match="own explorer"):
        ExplorationPolicy(uniform, None, mode="env")
    own = _explorer()
    behaviour = ExplorationPolicy(uniform, None, mode="env", own=own)
    behaviour.begin_rollout(5)
    assert own.waypoint is not None and own.waypoint.shape == (5, 2)
    assert behaviour.sample(torch.zeros(5, 2))[0].shape == (5, 2)


@pytest.mark.parametrize(
    ("args", "match"),
    [((0.1, -0.1, (0.0,), (1.0,)), "high > low"), ((-1, 1, (0.0,), (0.0,)), "region_high"),
     ((-1, 1, (0.0, 0.0), (1.0,)), "same"), ((-1, 1, (0.0,), (1.0,), {"hold": 0}), "hold")],
)  # fmt: skip
def test_bad_settings_are_refused(args, match):
    kwargs = args[4] if len(args) > 4 else {}
    with pytest.raises(ValueError, match=match):
        WaypointExplorer(*args[:4], **kwargs)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_type_ii_layouts_recurring_are_found_with_the_envs_explorer_and_the_defaults(seed):
    """Type II's ``auto`` settings: its own explorer (``explore: env``), Gaussian noise, its
    prior precision, the default evidence. Three puddle layouts from the paper's distribution
    recurring over 12 periods, one batch of 16 episodes a period: the layouts are the
    clusters."""
    from sklearn.metrics import adjusted_rand_score

    from llirl.methods.env_fit import fit_to_env
    from llirl.mixture import EnvModelMixture, build_windows

    env = NavigationEnv("puddle", batch_size=16)
    layouts = env.task_sampler().sample(3, generator=torch.Generator().manual_seed(100 + seed))
    truth = [0, 1, 2, 1, 0, 2, 1, 0, 2, 0, 1, 2]
    explorer = EpisodeCollector(env, env.exploration_policy(torch.Generator().manual_seed(seed)))
    fit = fit_to_env(env)
    assert fit.explore == "env" and fit.model == "g2"
    mixture = EnvModelMixture(4, 2, noise_dof=fit.noise_dof, prior_precision=fit.prior_precision,
                              generator=torch.Generator().manual_seed(seed))  # fmt: skip
    found = []
    for k in truth:
        env.set_task(layouts[k])
        x, y, episodes = build_windows(explorer.rollout(), "g2", 1, action_bounds=(-0.1, 0.1))
        found.append(mixture.infer(x, y, episodes).cluster)
    assert adjusted_rand_score(truth, found) == 1.0, found
    assert mixture.num_clusters == 3


@pytest.mark.slow
def test_type_ii_whole_run_whose_first_layout_lies_off_the_explorers_paths(tmp_path):
    """The sequence whose first layout puts its puddles where the explorer seldom goes (seed 0,
    3 layouts over 12 periods, 20 iterations a period, the defaults): with the prior precision
    the first period chose (1e-4) its revisits opened new clusters and the other two layouts
    merged (ARI 0.21, 6 clusters); with Type II's own (0.1) the layouts are found."""
    from sklearn.metrics import adjusted_rand_score

    from llirl.trainer import build_run

    cfg = compose_config("method=llirl", "env=navigation/puddle", "schedule=recurring",
                         "schedule.num_tasks=3", "schedule.num_periods=12",
                         "train.iterations=20", "seed=0", "eval.every=0")  # fmt: skip
    summary = build_run(cfg, tmp_path).train()
    truth = np.load(tmp_path / "labels.npy")
    assert adjusted_rand_score(truth, summary["assignments"]) >= 0.8, summary["assignments"]
    assert 3 <= summary["num_clusters"] <= 4
