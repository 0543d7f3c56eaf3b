"""LLIRL end to end: degenerate concentrations, clustering, no look-ahead, hooks, outputs."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import torch
from sklearn.metrics import adjusted_rand_score
from torchrl.envs import TransformedEnv
from torchrl.trainers import DefaultOptimizationStepper, Trainer

from llirl.collectors import EpisodeCollector
from llirl.envs import NavigationEnv
from llirl.methods import ClusterInferenceHook, PolicyLibrary, PolicyWriteBackHook
from llirl.methods.start_rule import START_CANDIDATES
from llirl.mixture import EnvModelMixture, MLPEnvMixture, build_windows
from llirl.objectives import ReinforceLoss
from llirl.periods import IterationRecorder, LifelongState, PeriodClock
from llirl.policies import GaussianMLPActor, UniformPolicy
from llirl.policies.exploration import ExplorationPolicy
from llirl.trainer import build_run
from llirl.transforms import TaskSchedule
from tests.conftest import TINY, compose_config

#: Small MLP environment models, for the runs on ``method/mixture=mlp``.
SMALL_MLP = ["method.mixture.hidden=[32,32]"]


def run(tmp_path, *overrides):
    r = build_run(compose_config(*TINY, *overrides), tmp_path)
    return r, r.train()


def test_zero_concentration_is_ca(tmp_path):
    _, ca = run(tmp_path / "ca", "method=ca", "seed=5")
    _, ll = run(tmp_path / "ll", "method=llirl", "method.zeta=0", "seed=5")
    assert ll["num_clusters"] == 1 and ll["assignments"] == [1, 1]
    assert np.array_equal(
        np.load(tmp_path / "ca/returns.npy"), np.load(tmp_path / "ll/returns.npy")
    )
    # exploration steps count as environment steps
    assert ll["env_steps"] > ca["env_steps"]


def test_huge_concentration_opens_a_cluster_every_period(tmp_path):
    r, s = run(
        tmp_path, "method=llirl", "method.zeta=inf", "schedule.num_periods=4",
        "train.iterations=1",
    )  # fmt: skip
    assert s["num_clusters"] == 4
    assert [rec["expanded"] for rec in r.method.records] == [True] * 4


def test_outputs_and_records(tmp_path):
    _, s = run(tmp_path, "method=llirl")
    assert s["status"] == "complete" and s["method"] == "llirl"
    assert isinstance(s["num_clusters"], int) and len(s["assignments"]) == 2
    records = [json.loads(line) for line in (tmp_path / "clusters.jsonl").read_text().splitlines()]
    assert [r["period"] for r in records] == [1, 2]
    for r in records:
        assert {"log_prior", "log_likelihood", "posterior", "cluster", "num_clusters"} <= set(r)
        assert abs(sum(r["posterior"]) - 1) < 1e-9
        assert len(r["log_likelihood"]) == len(r["log_prior"])
    assert [r["cluster"] for r in records] == s["assignments"]
    resolved = s["resolved"]  # what "auto" became on navigation, and the mixture's choices
    assert (resolved["model"], resolved["explore"], resolved["explore_episodes"]) == (
        "g1", "uniform", 1)  # fmt: skip
    assert resolved["target_spread"] is None and resolved["noise_dof"] == 4.0
    assert resolved == json.loads((tmp_path / "summary.json").read_text())["resolved"]


def test_the_summary_says_what_the_last_finished_period_judged_with(tmp_path):
    """A period that changes the mixture (here one more cluster, so a resolution that grows past
    one cluster grows) leaves the summary's ``resolved`` as of the last finished period until
    it ends: an interrupted run's summary describes its checkpoint."""
    r, s = run(tmp_path, "method=llirl", "method.zeta=inf", "method.mixture.resolution_clusters=1")
    before = s["resolved"]
    assert before["effective_resolution"] == pytest.approx(0.15 * s["num_clusters"])
    x = torch.rand(64, r.method.mixture.in_dim)
    r.method.mixture.infer(x, torch.rand(64, r.method.mixture.out_dim))  # a period under way
    assert r.method.resolved()["effective_resolution"] > before["effective_resolution"]
    assert r.method.summary()["resolved"] == before
    r.method.on_period_end(2)
    assert r.method.summary()["resolved"] == r.method.resolved()


def _recurring(sites: torch.Tensor, periods: int, seed: int) -> tuple[torch.Tensor, list[int]]:
    g = torch.Generator().manual_seed(seed)
    rest = torch.randint(0, len(sites), (periods - len(sites),), generator=g)
    truth = torch.cat([torch.arange(len(sites)), rest])
    return sites[truth], truth.tolist()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_four_revisited_sites_give_four_clusters(tmp_path, seed):
    """The real configuration, uniform exploration: the clusters are the goal sites."""
    sites = torch.tensor([[0.3, 0.3], [-0.3, 0.3], [-0.3, -0.3], [0.3, -0.3]])
    tasks, truth = _recurring(sites, 12, seed)
    np.save(tmp_path / "tasks.npy", tasks.numpy())
    _, s = run(tmp_path, "method=llirl", f"schedule.tasks_file={tmp_path}/tasks.npy",
               "schedule.num_periods=null", "train.iterations=1", "train.episodes=16",
               f"seed={seed}")  # fmt: skip
    assert s["num_clusters"] in (4, 5), s["assignments"]
    assert adjusted_rand_score(truth, s["assignments"]) >= 0.8, (truth, s["assignments"])


def test_a_stock_gym_environment_with_recurring_gravity():
    """GymEnv("Pendulum-v1") with gravity set on the gym env; the mixture with its defaults."""
    gym_env = pytest.importorskip("torchrl.envs").GymEnv("Pendulum-v1")
    gym_env.set_seed(0)
    truth = [0, 1, 2, 1, 0, 2, 2, 0, 1]
    gravity = (2.0, 9.8, 16.0)
    g = torch.Generator().manual_seed(0)

    def uniform(td):
        return td.set("action", 4 * torch.rand(1, generator=g) - 2)

    mixture, found = None, []
    for k in truth:
        gym_env._env.unwrapped.g = gravity[k]
        batch = torch.stack([gym_env.rollout(100, uniform, auto_reset=True) for _ in range(8)])
        batch.set(("collector", "mask"), torch.ones(batch.shape, dtype=torch.bool))
        x, y, episodes = build_windows(batch, "g2", 1, action_bounds=(-2.0, 2.0))
        if mixture is None:
            mixture = EnvModelMixture(x.shape[1], y.shape[1])
        found.append(mixture.infer(x, y, episodes).cluster)
    assert adjusted_rand_score(truth, found) >= 0.8, found


def test_no_look_ahead(tmp_path):
    first = np.array([[0.3, 0.3], [-0.3, -0.2]])
    np.save(tmp_path / "a.npy", first)
    np.save(tmp_path / "b.npy", np.concatenate([first, [[0.4, -0.4], [0.0, 0.1]]]))
    common = ["method=llirl", "train.iterations=2"]
    short = build_run(compose_config(*TINY, *common, f"schedule.tasks_file={tmp_path}/a.npy",
                                     "schedule.num_periods=null"), tmp_path / "a")  # fmt: skip
    short.train()
    long = build_run(compose_config(*TINY, *common, f"schedule.tasks_file={tmp_path}/b.npy",
                                    "schedule.num_periods=null"), tmp_path / "b")  # fmt: skip
    snapshot = {}

    class Snapshot:
        def on_period_start(self, period):
            pass

        def on_period_end(self, period):
            if period == 1:
                snapshot["mixture"] = {k: v.clone() for k, v in
                                       long.method.mixture.state_dict().items()
                                       if isinstance(v, torch.Tensor)}  # fmt: skip
                snapshot["library"] = long.method.library.state_dict()

    PeriodClock.of(long.trainer).add_listener(Snapshot())
    long.train()
    assert np.array_equal(short.state.returns, long.state.returns[:2])
    for key, value in short.method.mixture.state_dict().items():
        if isinstance(value, torch.Tensor):
            assert torch.equal(value, snapshot["mixture"][key]), key
    for p, q in zip(short.method.library.policies, snapshot["library"]["policies"], strict=True):
        assert all(torch.equal(p[k], q[k]) for k in p)
    a = [json.loads(x) for x in (tmp_path / "a/clusters.jsonl").read_text().splitlines()]
    b = [json.loads(x) for x in (tmp_path / "b/clusters.jsonl").read_text().splitlines()][:2]
    for ra, rb in zip(a, b, strict=True):
        for timing in ("inference_s", "start_s"):
            ra.pop(timing), rb.pop(timing)
        assert ra == rb


def test_hooks_on_a_stock_torchrl_trainer():
    torch.manual_seed(0)
    tasks = torch.tensor([[0.4, 0.4], [-0.4, -0.4], [0.4, 0.4]])
    base = NavigationEnv("goal", batch_size=16)
    schedule = TaskSchedule(tasks)
    env = TransformedEnv(base, schedule)
    actor = GaussianMLPActor(2, 2, hidden=(16,))
    optimizer = torch.optim.SGD(actor.parameters(), lr=0.02)
    trainer = Trainer(
        collector=EpisodeCollector(env, actor, total_batches=3 * 2),
        total_frames=10**9, frame_skip=1, optim_steps_per_batch=1,
        loss_module=ReinforceLoss(actor), optimizer=optimizer,
        optimization_stepper=DefaultOptimizationStepper(), progress_bar=False,
    )  # fmt: skip
    state = LifelongState(num_periods=3, iterations=2)
    PeriodClock(state, schedule).register(trainer)
    IterationRecorder(state).register(trainer)
    mixture = MLPEnvMixture(
        16,
        4,
        hidden=(64, 64),
        generator=torch.Generator().manual_seed(0),
        zeta=1.0,
        likelihood="sum",
        normalise=False,
    )  # the paper's; fmt: skip
    library = PolicyLibrary()
    explorer = EpisodeCollector(env, UniformPolicy(-0.1, 0.1, 2))
    inference = ClusterInferenceHook(mixture, library, actor, explorer, model="g1", window=4,
                                     optimizer=optimizer, state=state)  # fmt: skip
    inference.register(trainer)
    PolicyWriteBackHook(library, actor, optimizer).register(trainer)
    initial = {k: v.clone() for k, v in actor.state_dict().items()}

    trainer.train()

    assert inference.assignments == [0, 1, 0]
    assert len(library) == 2 and library.active == 0
    # cluster 1's policy was trained in periods 1 and 3 and written back
    assert not torch.equal(library.policies[0]["log_std"], initial["log_std"])
    assert all(torch.equal(library.policies[0][k], v) for k, v in actor.state_dict().items())
    assert state.env_steps > 3 * 2 * 16


def test_method_model_overrides_the_env_model(tmp_path):
    r = build_run(compose_config(*TINY, "method=llirl", "method.model=g3"), tmp_path)
    assert r.method.kind == "g3"
    assert r.method.mixture.out_dim == 1 + 2  # h = 1: reward and next state
    r2 = build_run(compose_config(*TINY, "method=llirl_holdout", *SMALL_MLP), tmp_path / "b")
    assert r2.method.kind == "g1" and r2.method.mixture.out_dim == 4  # the paper's h = 4


def test_auto_settings_follow_what_the_env_says_of_itself(tmp_path):
    """Type II's puddles (local, the dynamics alone) get the env's own explorer, Gaussian noise
    and a fixed prior precision; Type III (local, both) Gaussian noise only; Type I the defaults
    (uniform, Student-t 4, the prior chosen); a value given in place of ``auto`` wins."""
    built = {}
    for env in ("puddle", "both", "goal"):
        cfg = compose_config(*TINY, f"env=navigation/{env}", "method=llirl")
        r = build_run(cfg, tmp_path / env)
        m = r.method
        built[env] = (m.kind, m.explore, m.explore_episodes, m.mixture.noise_dof,
                      m.mixture.choose_precision, m.mixture.prior_precision)  # fmt: skip
    assert built["puddle"] == ("g2", "env", 1, None, False, 0.1)  # noise_dof None: Gaussian
    assert built["both"][:5] == ("g3", "uniform", 1, None, True)
    assert built["goal"][:5] == ("g1", "uniform", 1, 4.0, True)
    r = build_run(compose_config(*TINY, "env=navigation/puddle", "method=llirl",
                                 "method.explore=uniform", "method.mixture.noise_dof=8",
                                 "method.mixture.prior_precision=2", "method.explore_episodes=2"),
                  tmp_path / "given")  # fmt: skip
    m = r.method
    assert (m.explore, m.explore_episodes, m.mixture.noise_dof) == ("uniform", 2, 8.0)
    assert m.mixture.prior_precision == 2.0 and not m.mixture.choose_precision
    cfg = compose_config(*TINY, "env=navigation/puddle", "method=llirl",
                         "method.mixture.prior_precision=null")  # fmt: skip
    r = build_run(cfg, tmp_path / "chosen")
    assert r.method.mixture.choose_precision
    r = build_run(compose_config(*TINY, "method=llirl", "method.mixture.noise_dof=inf"),
                  tmp_path / "inf")  # fmt: skip
    assert r.method.mixture.noise_dof is None  # the t-distribution's limit: Gaussian


def test_a_velocity_envs_reward_spread_is_the_mean_reward_difference_of_two_tasks(tmp_path):
    """``c (high - low) / 3``: at a velocity beyond every target two uniform targets' rewards
    differ by ``c |g - g'|``, on average this (Monte Carlo over its own sampler's targets);
    LLIRL's mixture takes it where its model predicts the reward alone (``gr``, ``g1``), and the
    first period's spread (``None``) for a model of the state too or where given ``null``."""
    from llirl.envs import LocomotionEnv

    env = LocomotionEnv("hopper", batch_size=1, velocity_range=(0.5, 2.0))
    assert env.task_reward_spread == pytest.approx(4.0 * 1.5 / 3)  # c = 4 on Hopper
    goals = env.task_sampler().sample(20000, torch.Generator().manual_seed(0))[:, 0].double()
    reward = lambda g: env.alive_bonus - env.velocity_coef * (3.0 - g).abs()  # noqa: E731
    pairs = (reward(goals[::2]) - reward(goals[1::2])).abs().mean()
    assert float(pairs) == pytest.approx(env.task_reward_spread, rel=0.02)
    hopper = (*TINY, "env=locomotion/hopper_vel", "env.horizon=5", "method=llirl")
    spreads = {}
    for model in ("auto", "g1", "g3"):
        r = build_run(compose_config(*hopper, f"method.model={model}"), tmp_path / model)
        spreads[model] = r.method.mixture.target_spread
    assert spreads == {"auto": pytest.approx(4 / 3), "g1": pytest.approx(4 / 3), "g3": None}
    r = build_run(compose_config(*hopper, "method.mixture.target_spread=null"), tmp_path / "n")
    assert r.method.mixture.target_spread is None
    r = build_run(compose_config(*hopper, "method.mixture.target_spread=2"), tmp_path / "given")
    assert r.method.mixture.target_spread == 2.0
    r = build_run(compose_config(*TINY, "method=llirl"), tmp_path / "nav")  # says nothing
    assert r.method.mixture.target_spread is None
    s = build_run(compose_config(*hopper), tmp_path / "ran").train()  # the summary says it
    assert s["resolved"]["model"] == "gr" and s["resolved"]["explore_episodes"] == 3
    assert s["resolved"]["target_spread"] == pytest.approx(4 / 3)


def test_fit_to_env_by_hand():
    """The rules of :func:`fit_to_env` on envs that say each thing (and one that says nothing)."""
    import math

    from llirl.envs.traits import TaskTraits
    from llirl.methods.env_fit import EnvFit, fit_to_env

    class Bare:  # a stock env: no traits, no reward input, no explorer
        pass

    class Local:
        task_traits = TaskTraits("dynamics", local=True)

        def exploration_policy(self, generator=None):
            return None

    class LocalNoExplorer:
        task_traits = TaskTraits("dynamics", local=True)

    class Velocity:
        task_traits = TaskTraits("reward")
        reward_input_dim = 1

    assert fit_to_env(Bare()) == EnvFit("g1", "uniform", 1, 4.0, None)
    assert fit_to_env(Local()) == EnvFit("g2", "env", 1, math.inf, 0.1)
    assert fit_to_env(LocalNoExplorer()) == EnvFit("g2", "uniform", 1, math.inf, 0.1)
    assert fit_to_env(Velocity()) == EnvFit("gr", "uniform", 3, 4.0, None)

    class Spread(Velocity):
        task_reward_spread = 0.5

    assert fit_to_env(Spread()) == EnvFit("gr", "uniform", 3, 4.0, None, 0.5)
    for bad in (0.0, -1.0, math.nan):
        Spread.task_reward_spread = bad
        with pytest.raises(ValueError, match=r"Spread\.task_reward_spread must be finite"):
            fit_to_env(Spread())
    with pytest.raises(ValueError, match="changes must be one of"):
        TaskTraits("goal")  # type: ignore[arg-type]

    class Wrong:
        task_traits = "dynamics"

    with pytest.raises(TypeError, match=r"Wrong\.task_traits must be a TaskTraits"):
        fit_to_env(Wrong())


def test_a_copied_policy_brings_its_optimiser_state():
    actor = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
    actor(torch.ones(1, 3)).sum().backward()
    opt.step()
    library = PolicyLibrary()
    library.add(actor.state_dict(), PolicyLibrary.share(actor, opt))
    library.add(actor.state_dict())  # fresh weights come with a fresh optimiser
    fresh = torch.optim.Adam(actor.parameters(), lr=1e-3)
    library.load(0, actor, fresh)
    steps = [s["step"] for s in fresh.state.values()]
    assert steps and all(float(s) == 1.0 for s in steps)
    library.load(1, actor, fresh)
    assert not fresh.state
    stateless = PolicyLibrary(keep_optimizer_state=False)
    stateless.add(actor.state_dict(), PolicyLibrary.share(actor, opt))
    assert stateless.optimizer_states == [None]


def test_exploration_policies_leave_the_learners_random_stream_alone():
    actor = GaussianMLPActor(2, 2, hidden=(8,), generator=torch.Generator().manual_seed(3))
    uniform = UniformPolicy(-0.1, 0.1, 2, generator=torch.Generator().manual_seed(4))
    own = actor.generator.get_state()
    obs = torch.zeros(6, 2)
    for mode in ("policy", "mixed"):
        explore = ExplorationPolicy(
            uniform, actor, mode=mode, generator=torch.Generator().manual_seed(5)
        )
        action, _ = explore.sample(obs)
        assert torch.equal(actor.generator.get_state(), own)
        assert actor.generator is not explore.generator
    # mixed: uniform (inside the box) on the first half of the rows, the actor's on the rest
    assert bool((action[:3].abs() <= 0.1).all()) and bool((action[3:].abs() > 0.1).any())
    with pytest.raises(ValueError, match="explore must be one of"):
        ExplorationPolicy(uniform, actor, mode="greedy")


def test_policy_exploration_and_the_start_comparison_count_their_steps(tmp_path):
    _, ca = run(tmp_path / "ca", "method=ca", "seed=2", "schedule.num_periods=3")
    # without the graft, a fresh policy never beats the last one: training runs as CA's does
    r, s = run(tmp_path / "ll", "method=llirl", "method.explore=mixed", "method.zeta=inf",
               "method.new_policy_init=random", "method.graft=[]", "seed=2",
               "schedule.num_periods=3")  # fmt: skip
    records = r.method.records
    assert records[0]["start"] == "cluster"  # nothing to compare with yet
    compared = [rec for rec in records if rec["start_returns"] is not None]
    assert len(compared) == 2 and all(len(rec["start_returns"]) == 2 for rec in compared)
    explore_steps = sum(rec["explore_steps"] for rec in records)
    assert s["env_steps"] == ca["env_steps"] + explore_steps


def test_zeta_sets_the_number_of_clusters_on_iid_goals():
    """The cluster study's zetas on 20 i.i.d. goals, uniform exploration, the default mixture:
    zeta = 0 keeps one cluster and the number grows with zeta (online and greedy, an earlier
    split can change later ones, so neighbouring zetas may swap by one)."""
    from tests.test_presets import compose_with_hydra

    cfg = compose_with_hydra("+experiment=cluster_study")
    zetas = [float(z) for z in str(cfg.hydra.sweeper.params["method.zeta"]).split(",")]
    base = NavigationEnv("goal", batch_size=16)
    tasks = base.task_sampler().sample(20, torch.Generator().manual_seed(0))
    schedule = TaskSchedule(tasks)
    explorer = EpisodeCollector(
        TransformedEnv(base, schedule),
        UniformPolicy(-0.1, 0.1, 2, generator=torch.Generator().manual_seed(1)),
    )
    periods = []
    for t in range(len(tasks)):
        schedule.set_period(t)
        periods.append(build_windows(explorer.rollout(), "g1", 1))
    counts = []
    for zeta in [*zetas, 1e-9]:
        mixture = EnvModelMixture(4, 1, zeta=zeta, generator=torch.Generator().manual_seed(2))
        for x, y, episodes in periods:
            mixture.infer(x, y, episodes)
        counts.append(mixture.num_clusters)
    steps = itertools.pairwise(counts[1:])
    assert counts[0] == 1 and all(b >= a - 1 for a, b in steps) and counts[-1] > counts[1], counts


def test_a_shared_trunk_stays_in_the_actor_and_the_heads_in_the_library(tmp_path):
    r, s = run(
        tmp_path, "method=llirl", "method.zeta=inf", "schedule.num_periods=3",
        "method.shared=[trunk,log_std]",
    )  # fmt: skip
    library, live = r.method.library, r.actor.state_dict()
    assert library.shared == ("mean_net.0", "mean_net.2", "log_std")
    assert s["num_clusters"] == 3
    for cluster in range(3):
        policy = library.policy(cluster, r.actor)
        for name in ("mean_net.0.weight", "mean_net.2.bias", "log_std"):
            assert torch.equal(policy[name], live[name])
        head = library.policies[cluster]["mean_net.4.weight"]
        assert torch.equal(policy["mean_net.4.weight"], head)
    heads = [library.policies[c]["mean_net.4.weight"] for c in range(3)]
    assert not torch.equal(heads[0], heads[1]) and not torch.equal(heads[1], heads[2])


def test_shared_names_that_match_nothing_are_refused_by_setting(tmp_path):
    from llirl.errors import ConfigError

    with pytest.raises(ConfigError, match=r"method.shared: \['head'\] match no entry.*mean_net"):
        run(tmp_path, "method=llirl", "method.shared=[head]")


def test_the_graft_is_a_third_start_candidate(tmp_path):
    """With the default ``graft``, each comparison runs a third batch (the cluster's output
    layer on the trunk trained last); a start other than the last policy had the higher mean
    return (the rule asks for more: a lead beyond one paired standard error)."""
    sites = torch.tensor([[0.4, 0.4], [-0.4, -0.4]])
    tasks, _ = _recurring(sites, 4, seed=0)
    path = tmp_path / "tasks.npy"
    np.save(path, tasks.numpy())
    r, _ = run(tmp_path / "g", "method=llirl", f"schedule.tasks_file={path}",
               "schedule.num_periods=4", "seed=1")  # fmt: skip
    compared = [rec for rec in r.method.records if rec["start_returns"] is not None]
    assert compared and all(len(rec["start_returns"]) == 3 for rec in compared)
    assert r.method.inference.starts == [rec["start"] for rec in r.method.records]
    for rec in compared:
        own, last, graft = rec["start_returns"]
        if rec["start"] == "cluster":
            assert own > last
        elif rec["start"] == "graft":
            assert graft > last


def _paired(*rows: list[float]) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float64)


def test_the_paired_lead_by_hand():
    """Differences 1, 3, 2, 2: mean 2, sample std sqrt(2/3), standard error sqrt(2/3) / 2."""
    from llirl.methods.start_rule import paired_lead

    lead, se = paired_lead(_paired(-10, -8, -9, -9), _paired(-11, -11, -11, -11))
    assert lead == pytest.approx(2.0) and se == pytest.approx(math.sqrt(2 / 3) / 2)
    assert paired_lead(_paired(-1), _paired(-2)) == (1.0, 0.0)  # one episode: no error
    with pytest.raises(ValueError, match="paired returns need two"):
        paired_lead(_paired(-1, -2), _paired(-1))


def test_the_start_rule_and_its_one_tie_rule():
    """Hand values on four paired episodes. ``last`` = -12 everywhere; a candidate of
    differences (1, 3, 2, 2) leads by 2 with a standard error of 0.408 (clearly better), one of
    (3, -2, 3, -2) by 0.5 with 1.44 (not); every tie keeps the running (last) policy."""
    from llirl.methods.start_rule import StartRule

    rule = StartRule()
    last = _paired(-12, -12, -12, -12)
    clear, noisy = last + _paired(1, 3, 2, 2), last + _paired(3, -2, 3, -2)
    assert rule.choose({"last": last, "cluster": clear}) == "cluster"
    assert rule.choose({"last": last, "cluster": noisy}) == "last"  # 0.5 < 1.44
    assert rule.choose({"last": last, "cluster": last.clone()}) == "last"  # a tie
    assert rule.choose({"last": last}) == "last"
    # the graft is judged against the last policy, the cluster's own against what is kept
    assert rule.choose({"last": last, "graft": clear, "cluster": noisy}) == "graft"
    assert rule.choose({"last": last, "graft": noisy, "cluster": clear}) == "cluster"
    nudge = clear + _paired(1, -1, 1, -0.8)  # 0.05 ahead of the graft, 0.52 standard error
    assert rule.choose({"last": last, "graft": clear, "cluster": nudge}) == "graft"
    assert rule.choose({"last": last, "graft": clear, "cluster": clear + 1}) == "cluster"
    # no margin: any strictly higher mean; a wider one: 2 / 0.408 = 4.9 standard errors
    assert StartRule(margin=0.0).choose({"last": last, "cluster": noisy}) == "cluster"
    assert StartRule(margin=5.0).choose({"last": last, "cluster": clear}) == "last"
    assert StartRule(margin=4.8).choose({"last": last, "cluster": clear}) == "cluster"
    with pytest.raises(ValueError, match="returns must hold 'last'"):
        rule.choose({"cluster": clear})
    with pytest.raises(ValueError, match="margin must be finite and >= 0"):
        StartRule(margin=-1.0)
    with pytest.raises(ValueError, match="cluster_margin must be finite and >= 0"):
        StartRule(cluster_margin=float("inf"))


def test_the_cluster_policy_may_have_a_margin_of_its_own():
    """``cluster_margin`` is what the cluster's own policy must clear, the graft keeps
    ``margin``: ``clear`` leads ``last`` by 2 / 0.408 = 4.9 standard errors, so a cluster margin
    of 5 keeps the last policy (or the graft) where one of 4.8, or none given, takes it."""
    from llirl.methods.start_rule import StartRule

    last = _paired(-12, -12, -12, -12)
    clear = last + _paired(1, 3, 2, 2)
    assert StartRule(cluster_margin=5.0).choose({"last": last, "cluster": clear}) == "last"
    assert StartRule(cluster_margin=4.8).choose({"last": last, "cluster": clear}) == "cluster"
    assert (
        StartRule(margin=5.0, cluster_margin=None).choose({"last": last, "cluster": clear})
        == "last"
    )  # None: the margin
    # the graft is judged by the margin alone (it clears 1 standard error); a cluster policy
    # ahead of it by (2, 0, 2, 0), 1 / 0.577 = 1.7 standard errors, clears 1 but not 5
    ahead = clear + _paired(2, 0, 2, 0)
    assert StartRule().choose({"last": last, "graft": clear, "cluster": ahead}) == "cluster"
    wide = StartRule(cluster_margin=5.0)
    assert wide.choose({"last": last, "graft": clear, "cluster": ahead}) == "graft"
    assert wide.choose({"last": last, "graft": last.clone(), "cluster": clear}) == "last"


def test_the_candidates_run_on_common_random_numbers():
    """The same weights twice give the same returns episode by episode (the same noise and
    initial states), on navigation and on a MuJoCo env whose initial states are random; the
    next comparison draws new numbers, and the global stream is left where it was."""
    from llirl.envs import LocomotionEnv
    from llirl.methods.start_rule import PolicyComparison

    hopper = LocomotionEnv("hopper", batch_size=4, horizon=8,
                           generator=torch.Generator().manual_seed(3))  # fmt: skip
    for env in (NavigationEnv("goal", batch_size=4, horizon=8), hopper):
        actor = GaussianMLPActor(env.obs_dim, env.act_dim, hidden=(8,))
        other = GaussianMLPActor(env.obs_dim, env.act_dim, hidden=(8,)).state_dict()
        comparison = PolicyComparison(env, actor, generator=torch.Generator().manual_seed(4))
        before = torch.get_rng_state()
        first, _ = comparison.returns(
            {"a": actor.state_dict(), "b": actor.state_dict(), "c": other}
        )
        assert torch.equal(first["a"], first["b"]) and not torch.equal(first["a"], first["c"])
        again, steps = comparison.returns({"a": actor.state_dict()})
        assert not torch.equal(again["a"], first["a"]) and steps > 0
        assert torch.equal(torch.get_rng_state(), before)


@pytest.mark.parametrize("name", ["goal", "puddle", "hopper"])
def test_candidates_side_by_side_return_what_one_batch_each_returns(name):
    """With ``make_env`` the candidates run in one rollout of one block each: the same returns,
    episode by episode (to float rounding), the same env steps, and the period's env's generator and
    the global stream left where one batch each leaves them (Hopper's initial states are
    random, navigation's puddles block steps); a candidate count never seen builds its env."""
    from llirl.envs import LocomotionEnv
    from llirl.methods.start_rule import PolicyComparison

    def make(rows: int, seed: int = 3):
        if name == "hopper":
            return LocomotionEnv("hopper", batch_size=rows, horizon=12,
                                 generator=torch.Generator().manual_seed(seed))  # fmt: skip
        env = NavigationEnv(name, batch_size=rows, horizon=12)
        if name == "puddle":
            env.set_task(env.task_sampler().sample(1, torch.Generator().manual_seed(2))[0])
        return env

    results = []
    env = make(4)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        actors = [GaussianMLPActor(env.obs_dim, env.act_dim, hidden=(8, 8)) for _ in range(3)]
    policies = {k: a.state_dict() for k, a in zip(START_CANDIDATES, actors, strict=True)}
    for wide in (None, make):
        env, actor = make(4), actors[1]
        comparison = PolicyComparison(env, actor, generator=torch.Generator().manual_seed(4),
                                      make_env=wide)  # fmt: skip
        before = torch.get_rng_state()
        three = comparison.returns(policies)
        two = comparison.returns({k: policies[k] for k in ("cluster", "last")})
        assert torch.equal(torch.get_rng_state(), before)
        state = None if env.generator is None else env.generator.get_state()
        results.append((three, two, state))
        assert (len(comparison._wide) == 2) == (wide is not None)
    (three, two, state), (three_w, two_w, state_w) = results
    for a, b in ((three, three_w), (two, two_w)):
        assert a[1] == b[1] and list(a[0]) == list(b[0])
        # the same numbers; a wider tensor may round a last bit otherwise (SIMD tails)
        assert all(torch.allclose(a[0][k], b[0][k], rtol=1e-6, atol=1e-5) for k in a[0])
    assert not torch.equal(three[0]["cluster"], three[0]["last"])
    assert state is None or torch.equal(state, state_w)


def test_side_by_side_refuses_what_it_cannot_reproduce():
    """Only the actor's own Gaussian sampling is reproduced: a subclass with its own ``sample``
    or a mean network with parameters outside linear layers runs one batch per candidate."""
    from llirl.policies.gaussian import SideBySide

    actor = GaussianMLPActor(2, 2, hidden=(4,))
    assert SideBySide.supports(actor)

    class Tempered(GaussianMLPActor):
        def sample(self, observation):
            return super().sample(observation)

    assert not SideBySide.supports(Tempered(2, 2, hidden=(4,)))
    normed = GaussianMLPActor(2, 2, hidden=(4,))
    normed.mean_net.insert(1, torch.nn.LayerNorm(4))
    assert not SideBySide.supports(normed)
    with pytest.raises(ValueError, match="GaussianMLPActor"):
        SideBySide(normed, [normed.state_dict()], None)


def test_a_frozen_explorer_keeps_the_first_periods_policy_and_counts_its_steps(tmp_path):
    """``explore=frozen``: uniform in the first period, then a snapshot of the policy the first
    period trained, which explores that period's env once more into its cluster and never
    changes; its steps count in ``env_steps``; the snapshot travels in the checkpoint. With one
    cluster and the cluster's policy as every start, training is the uniform run's exactly."""
    common = ("method=llirl", "env=navigation/puddle", "method.zeta=0", "method.start=cluster",
              "seed=1", "schedule.num_periods=3")  # fmt: skip
    r, s = run(tmp_path / "frozen", *common, "method.explore=frozen")
    u, s_u = run(tmp_path / "uniform", *common)
    assert np.array_equal(np.load(tmp_path / "frozen" / "returns.npy"),
                          np.load(tmp_path / "uniform" / "returns.npy"))  # fmt: skip
    hook = r.method.inference
    snapshot = hook.behaviour.snapshot_state()
    assert snapshot is not None and u.method.inference.behaviour.snapshot is None
    live = r.actor.state_dict()
    assert any(not torch.equal(live[k], v) for k, v in snapshot.items())  # it stopped learning
    explored = [sum(rec["explore_steps"] for rec in x.method.records) for x in (r, u)]
    assert 0 < hook.snapshot_steps <= 16 * 100
    assert s["env_steps"] - s_u["env_steps"] == explored[0] - explored[1] + hook.snapshot_steps
    restored = ClusterInferenceHook(
        r.method.mixture, r.method.library, r.actor,
        EpisodeCollector(r.env, ExplorationPolicy(hook.behaviour.uniform, r.actor,
                                                  mode="frozen")),
        model="g2",
    )  # fmt: skip
    restored.load_state_dict(hook.state_dict())
    assert all(torch.equal(restored.behaviour.snapshot_state()[k], v) for k, v in snapshot.items())
    assert restored.snapshot_steps == hook.snapshot_steps


@pytest.mark.parametrize("variant", ["llirl_holdout", "llirl_literal", "llirl_trunk"])
def test_every_named_variant_runs_as_its_page_says(tmp_path, variant):
    """Each variant of docs/methods/llirl.md ("Named variants") through the real config."""
    r, s = run(tmp_path, f"method={variant}", "schedule.num_periods=3")
    assert s["status"] == "complete"
    starts = {rec["start"] for rec in r.method.records}
    if variant == "llirl_trunk":
        assert r.method.library.shared  # the trunk and log_std stay in the live actor
        assert isinstance(r.method.mixture, EnvModelMixture)
    else:  # the paper's MLP models, window 4, always the cluster's own policy
        assert isinstance(r.method.mixture, MLPEnvMixture)
        assert r.method.window == 4 and starts == {"cluster"}
    if variant == "llirl_literal":
        assert r.method.mixture.candidate_fit_epochs == 0  # the candidate as initialised


def test_the_mixture_family_is_a_config_group_with_its_own_keys(tmp_path):
    """``method/mixture=mlp`` picks the MLPs (with the default ``ess`` evidence, whose first
    period has no models to measure), ``method.mixture.<key>`` sets a family's own setting, and
    the shared settings stay ``method.<key>``."""
    r, s = run(tmp_path / "mlp", "method=llirl", "method/mixture=mlp", *SMALL_MLP,
               "method.mixture.sigma=0.3", "method.zeta=0.5")  # fmt: skip
    assert s["status"] == "complete" and isinstance(r.method.mixture, MLPEnvMixture)
    assert r.method.mixture.sigma == 0.3 and r.method.mixture.prior.zeta == 0.5
    assert [m.hidden for m in r.method.mixture.models] == [(32, 32)] * s["num_clusters"]
    r = build_run(compose_config(*TINY, "method=llirl", "method.mixture.num_features=32"),
                  tmp_path / "conj")  # fmt: skip
    assert isinstance(r.method.mixture, EnvModelMixture)
    assert r.method.mixture.features.num_features == 32


def test_llirl_takes_a_family_name_or_a_factory():
    """By hand: a family's name (its own defaults) or a callable such as a partial of a
    family; anything else is refused."""
    import functools

    from llirl.methods import LLIRL
    from llirl.methods.llirl import _family

    assert _family("mlp") is MLPEnvMixture
    factory = functools.partial(EnvModelMixture, num_features=32)
    assert LLIRL(mixture=factory).family is factory
    with pytest.raises(ValueError, match="mixture"):
        LLIRL(mixture="gp")
    with pytest.raises(TypeError, match="mixture"):
        LLIRL(mixture=3)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("override", "says"),
    [("method.mixture=mlp", "method/mixture=mlp"),
     ("method.num_features=128", "method.mixture.num_features=128"),
     ("method.noise_dof=inf", "method.mixture.noise_dof=inf"),
     ("method.sigma=0.3", "method/mixture=mlp method.mixture.sigma=0.3"),
     ("method.model_hidden=[32,32]", "method/mixture=mlp method.mixture.hidden=[32,32]"),
     ("method/mixture=gp", "valid: conjugate, mlp")],
)  # fmt: skip
def test_the_keys_that_moved_to_the_mixture_group_are_refused_naming_the_new_ones(override, says):
    """The command line's check: the environment models' keys were ``method.<key>``."""
    from llirl.commandline import check_group_choices
    from llirl.errors import ConfigError
    from tests.conftest import ROOT

    with pytest.raises(ConfigError) as info:
        check_group_choices(["method=llirl", override], ROOT / "conf")
    assert says in str(info.value)
    check_group_choices(
        ["method=llirl", "method/mixture=mlp", "method.mixture.sigma=0.3"], ROOT / "conf"
    )  # the new forms pass


def test_records_of_a_checkpoint_of_the_previous_format_are_read(tmp_path):
    """Format 2 held the records and the evaluation's rows as dicts and lists; format 3 as
    tensors (one chunk each): either loads into the same records."""
    from llirl.storage import from_json_tensor

    first, _ = run(tmp_path / "a", "method=llirl", "eval.every=1")
    state = first.state_dict()["trainer"]
    method, evaluation = state["method"], state["evaluation"]
    records = [from_json_tensor(r) for r in method["records"]]
    assert records == first.method.records and all(isinstance(r, dict) for r in records)
    old = {**method, "records": records}
    old_eval = {**evaluation, "rows": [r.tolist() for r in evaluation["rows"]],
                "records": [from_json_tensor(r) for r in evaluation["records"]]}  # fmt: skip
    second, _ = run(tmp_path / "b", "method=llirl", "eval.every=1")
    second.method.load_state_dict(old)
    second.evaluation.load_state_dict(old_eval)
    assert second.method.records == first.method.records
    assert np.array_equal(second.evaluation.rows, first.evaluation.rows, equal_nan=True)
    assert second.evaluation.records == first.evaluation.records
    reloaded = second.state_dict()["trainer"]["method"]["records"]
    assert all(torch.equal(a, b) for a, b in zip(reloaded, method["records"], strict=True))


def test_auto_gives_every_shipped_env_what_its_config_set_before_the_settings_moved():
    """``llirl.rundir.ENV_SETTINGS_BEFORE`` (what each shipped env config made LLIRL take, by
    which saved runs are read as ``auto``) is what :func:`fit_to_env` gives those envs in this
    release: the move changed no run."""
    import dataclasses
    import math

    from llirl.envs import DMControlVelocityEnv, LocomotionEnv, NavigationEnv
    from llirl.methods.env_fit import fit_to_env
    from llirl.rundir import ENV_SETTINGS_BEFORE

    envs = {f"navigation/{v}": NavigationEnv(v, batch_size=2) for v in ("goal", "puddle", "both")}
    for name in ENV_SETTINGS_BEFORE:
        if name.startswith("locomotion/"):
            envs[name] = DMControlVelocityEnv if "/dmc_" in name else LocomotionEnv
    assert set(envs) == set(ENV_SETTINGS_BEFORE)
    for name, env in envs.items():
        fit = dataclasses.asdict(fit_to_env(env))
        fit.pop("target_spread")  # added after the move, not moved (ADDED_SETTINGS back-fills it)
        before = dict(ENV_SETTINGS_BEFORE[name])
        for key in ("noise_dof",):  # inf compares equal to inf; 4 to 4.0
            assert math.isclose(fit.pop(key), before.pop(key)), name
        assert fit == before, name
