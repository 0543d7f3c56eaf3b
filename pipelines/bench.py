"""Speed of one policy iteration of the lifelong loop against a plain PyTorch loop.

``python -m pipelines.bench [bench.iterations=N bench.rounds=R ...] [run overrides]``

The ``bench.*`` settings are the benchmark's own (:class:`BenchSettings`, with what each does);
every other argument is an override of the run configuration (``conf/config.yaml``), composed
after :data:`RUN_OVERRIDES` (CA, CSV logging, no evaluation, no output folder).

Both sides do the same work in the same process: ``m`` episodes of ``H`` steps of the navigation
task with the 2 x 200 Gaussian MLP policy, then one REINFORCE update (SGD, gradient-norm clip).
The project's side is a real run built by :func:`llirl.trainer.build_run` (collector, ``Trainer``,
hooks, logger, run files); the reference is a bare loop over tensors with no tensordict and no
torchrl. Rounds alternate between the two so that machine noise hits both alike; the medians of
the per-iteration times and their ratio are printed. Then, in units of the project's (CA) policy
iteration: the cost of LLIRL's period-start inference (exploration and EM) over a run of
``bench.inference_periods`` periods, and of its start comparison (the rollouts of up to three
candidate policies, at the periods that run it), one Adaptive policy iteration and one MAML
meta-iteration.

For each robot of ``bench.locomotion``: control steps per second of the batched
:class:`~llirl.envs.LocomotionEnv` at ``m`` rows against a plain loop of ``mujoco.mj_step`` over
``m`` ``MjData`` doing the same control steps (same states, controls and rows; the physics' own
cost), and the time of one PPO policy iteration (``m`` episodes of ``H`` steps plus the update)
through the real loop.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import hydra
import torch
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, ValidationError

from llirl.commandline import did_you_mean
from llirl.envs.locomotion import ROBOTS, LocomotionEnv, Robot
from llirl.envs.navigation import navigation_step
from llirl.policies.gaussian import GaussianMLPActor
from llirl.rundir import CLUSTERS_FILE, Summary
from llirl.trainer import build_run


@dataclass
class BenchSettings:
    """The benchmark's settings (``bench.<name>=`` on its command line)."""

    iterations: int = 20  # iterations timed per round and side
    rounds: int = 5  # alternating rounds; medians are reported
    inference_periods: int = 50  # periods of the LLIRL inference timing (0: skip it)
    baseline_iterations: int = 10  # iterations of the Adaptive and MAML timings (0: skip them)
    #: robots of the MuJoCo timings ([]: skip them)
    locomotion: list[str] = field(default_factory=lambda: ["hopper", "halfcheetah", "ant"])
    locomotion_rounds: int = 10  # episodes (100 control steps of m rows) per robot and side
    ppo_iterations: int = 5  # PPO iterations timed per robot
    #: the evaluation's share is computed at these settings (the run config's defaults); the
    #: timed runs themselves do not evaluate
    eval_every: int = 10
    eval_probe: int = 5


#: The run configuration's overrides before the user's: the policy iteration is timed on CA's
#: plain loop, logged to CSV, with no evaluation, no progress bar and no output folder.
RUN_OVERRIDES: tuple[str, ...] = (
    "method=ca", "logger=csv", "progress=false", "eval.every=0", "hydra/job_logging=disabled",
    "hydra/hydra_logging=disabled", "hydra.output_subdir=null", "hydra.run.dir=.",
)  # fmt: skip


def bench_settings(args: list[str]) -> tuple[BenchSettings, list[str]]:
    """``(the bench.* settings of args, the other arguments)``.

    Raises:
        SystemExit: a ``bench.`` key that is not a setting, or a value of the wrong type (one
            line naming the setting).
    """
    mine = [a.removeprefix("bench.") for a in args if a.startswith("bench.")]
    schema = OmegaConf.structured(BenchSettings)
    try:
        merged = OmegaConf.merge(schema, OmegaConf.from_dotlist(mine))
    except ConfigKeyError as exc:
        fields = list(BenchSettings.__dataclass_fields__)
        hint = did_you_mean("bench", str(exc.key), fields)
        raise SystemExit(f"error: bench.{exc.key}: no such setting{hint}") from None
    except ValidationError as exc:  # a value of the wrong type: one line naming the setting
        raise SystemExit(f"error: bench.{exc.key}: {str(exc).splitlines()[0]}") from None
    settings = OmegaConf.to_object(merged)
    assert isinstance(settings, BenchSettings)
    for robot in settings.locomotion:  # before any timing starts
        if robot not in ROBOTS:
            raise SystemExit(
                f"error: bench.locomotion: unknown robot {robot!r}; valid: {sorted(ROBOTS)}"
            )
    return settings, [a for a in args if not a.startswith("bench.")]


def plain_iterations(cfg: DictConfig, n: int) -> float:
    """Seconds per iteration of a bare-tensor rollout + REINFORCE update on navigation/goal."""
    m, horizon, gamma = int(cfg.train.episodes), int(cfg.env.horizon), float(cfg.learner.gamma)
    actor = GaussianMLPActor(2, 2, hidden=tuple(cfg.policy.hidden))
    opt = torch.optim.SGD(actor.parameters(), lr=float(cfg.learner.optimizer.lr))
    goal = torch.tensor([0.3, -0.2]).expand(m, 2)
    start = time.perf_counter()
    for _ in range(n):
        pos = torch.zeros(m, 2)
        alive = torch.ones(m, dtype=torch.bool)
        obs, acts, rews, masks = [], [], [], []
        with torch.no_grad():
            for _ in range(horizon):
                loc = actor.mean_net(pos)
                action = loc + torch.randn_like(loc) * actor.log_std.exp()
                new_pos, reward, terminated, _ = navigation_step(pos, action, goal, None)
                obs.append(pos)
                acts.append(action)
                rews.append(reward)
                masks.append(alive)
                alive = alive & ~terminated
                pos = new_pos
                if not bool(alive.any()):
                    break
        o, a = torch.stack(obs, 1), torch.stack(acts, 1)
        mask = torch.stack(masks, 1).float()
        r = torch.stack(rews, 1) * mask
        ret = torch.zeros_like(r)
        running = torch.zeros(m)
        for t in range(r.shape[1] - 1, -1, -1):
            running = r[:, t] + gamma * running
            ret[:, t] = running
        loss = -(actor.log_prob(o, a) * ret * mask).sum() / mask.sum()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(actor.parameters(), 1.0)
        opt.step()
    return (time.perf_counter() - start) / n


def timed_period(run_cfg: DictConfig, n: int) -> tuple[float, Summary]:
    """Runs one period of ``n`` iterations of ``run_cfg``; returns (seconds, summary)."""
    run_cfg.schedule.num_periods = 1
    run_cfg.schedule.tasks_file = None
    run_cfg.train.iterations = n
    with tempfile.TemporaryDirectory() as tmp:
        run = build_run(run_cfg, tmp)
        start = time.perf_counter()
        summary = run.train()
        return time.perf_counter() - start, summary


def project_iterations(cfg: DictConfig, n: int) -> float:
    """Seconds per iteration of a one-period run of ``n`` iterations through the real loop."""
    run_cfg = cfg.copy()
    OmegaConf.set_struct(run_cfg, False)
    return timed_period(run_cfg, n)[0] / n


def with_method(cfg: DictConfig, name: str, **settings) -> DictConfig:
    """``cfg`` with the method group switched to ``conf/method/<name>.yaml`` plus ``settings``."""
    run_cfg = cfg.copy()
    OmegaConf.set_struct(run_cfg, False)
    node = OmegaConf.load(Path(__file__).resolve().parents[1] / f"conf/method/{name}.yaml")
    assert isinstance(node, DictConfig)
    node.pop("defaults", None)
    run_cfg.method = OmegaConf.merge(node, settings)
    return run_cfg


def baseline_iterations(cfg: DictConfig, name: str, n: int) -> tuple[float, float]:
    """Seconds per (policy iteration, pre-training iteration) of a baseline, over ``n`` each."""
    run_cfg = with_method(cfg, name, pretrain_iterations=n, pretrain_cache=False)
    total, summary = timed_period(run_cfg, n)
    pretrain = float(summary.get("pretrain_wall_time_s") or 0.0)
    return (total - pretrain) / n, pretrain / n


def llirl_inference(cfg: DictConfig, periods: int) -> tuple[list[float], list[float]]:
    """Seconds of LLIRL's period-start inference (exploration + EM) and of its start comparison,
    each period of ``periods``."""
    run_cfg = with_method(cfg, "llirl")
    run_cfg.schedule.num_periods = periods
    run_cfg.schedule.tasks_file = None
    run_cfg.train.iterations = 1
    with tempfile.TemporaryDirectory() as tmp:
        build_run(run_cfg, tmp).train()
        lines = (Path(tmp) / CLUSTERS_FILE).read_text().splitlines()
        records = [json.loads(line) for line in lines]
        return [r["inference_s"] for r in records], [r["start_s"] for r in records]


def evaluation_share(
    cfg: DictConfig, t_iteration: float, every: int, probe: int
) -> tuple[float, float, int]:
    """``(share, seconds per task evaluation, task evaluations)``: the evaluation's share of a
    paper-protocol LLIRL run (``T`` = 50 periods of 100 iterations) evaluating after every
    ``every``-th period, with ``probe`` probe tasks.

    A task evaluation (LLIRL: exploration, scoring, one batch with the chosen policy) is timed on
    a short run that evaluates after every period; a paper run's count follows from the
    protocol: after every ``every``-th period each task seen so far and each probe, and once the
    initial weights on the probes.
    """
    if every < 1:
        return 0.0, 0.0, 0
    run_cfg = with_method(cfg, "llirl")
    run_cfg.schedule.num_periods, run_cfg.schedule.tasks_file = 4, None
    run_cfg.train.iterations, run_cfg.eval.every, run_cfg.eval.probe = 1, 1, probe
    with tempfile.TemporaryDirectory() as tmp:
        run = build_run(run_cfg, tmp)
        run.train()
        hook = run.evaluation
        per_task = hook.seconds / max(hook.task_evaluations, 1)
    periods, iterations = 50, 100
    evaluated = [p for p in range(1, periods + 1) if p % every == 0 or p == periods]
    count = sum(p + probe for p in evaluated) + probe
    cost = count * per_task
    return cost / (cost + periods * iterations * t_iteration), per_task, count


def locomotion_rates(robot: Robot, m: int, horizon: int, rounds: int) -> tuple[float, float]:
    """Control steps per second (batched env, plain ``mj_step`` loop) over ``rounds`` episodes.

    Each round resets the batched environment, runs ``horizon`` control steps with fixed random
    actions, and records which rows were still running at each step; the plain loop then repeats
    exactly those (row, step) pairs from the same initial states with the same controls.
    """
    import mujoco

    env = LocomotionEnv(robot, batch_size=m, horizon=horizon)
    env.set_generator(torch.Generator().manual_seed(0))
    g = torch.Generator().manual_seed(1)
    spec, model = ROBOTS[robot], env.model
    datas = [mujoco.MjData(model) for _ in range(m)]
    post = spec.contact_forces
    ours_time = plain_time = 0.0
    ours_steps = 0
    for _ in range(rounds):
        actions = torch.rand(horizon, m, env.act_dim, generator=g) * 2 - 1
        controls = actions.double().numpy()
        env.reset_rows()
        for d, src in zip(datas, env.datas, strict=True):
            d.qpos[:], d.qvel[:] = src.qpos, src.qvel
            mujoco.mj_forward(model, d)
        finished = torch.zeros(m, dtype=torch.bool)
        active: list[list[int]] = []
        start = time.perf_counter()
        for t in range(horizon):
            active.append((~finished).nonzero().flatten().tolist())
            _, _, terminated, truncated = env.advance(actions[t])
            finished |= terminated | truncated
            if bool(finished.all()):  # where the collector stops too
                break
        ours_time += time.perf_counter() - start
        ours_steps += sum(len(rows) for rows in active)
        start = time.perf_counter()
        for t, rows in enumerate(active):
            ctrl = controls[t]
            for i in rows:
                d = datas[i]
                d.ctrl[:] = ctrl[i]
                mujoco.mj_step(model, d, spec.frame_skip)
                if post:
                    mujoco.mj_rnePostConstraint(model, d)
        plain_time += time.perf_counter() - start
    return ours_steps / ours_time, ours_steps / plain_time


def ppo_iteration(cfg: DictConfig, robot: str, n: int) -> tuple[float, float]:
    """(seconds, env steps) per PPO policy iteration (CA), one period on ``locomotion/<robot>_vel``.

    Hopper and Ant episodes of an untrained policy end early, so their iterations hold fewer than
    ``m x 100`` steps; HalfCheetah's never do.
    """
    root = Path(__file__).resolve().parents[1] / "conf"
    name = f"{robot}_vel"
    run_cfg = cfg.copy()
    OmegaConf.set_struct(run_cfg, False)
    for group, path in (("env", f"env/locomotion/{name}.yaml"), ("learner", "learner/ppo.yaml")):
        node = OmegaConf.load(root / path)
        assert isinstance(node, DictConfig)
        node.pop("defaults", None)
        run_cfg[group] = node
    run_cfg.logger = {"_target_": None}
    seconds, summary = timed_period(run_cfg, n)
    return seconds / n, summary["env_steps"] / n


#: The settings of this invocation (:func:`main` sets them before Hydra composes the run).
SETTINGS = BenchSettings()


def inference_line(cfg: DictConfig, periods: int, t_ours: float) -> str:
    """The bench's line on LLIRL's period-start inference over ``periods`` periods, in CA policy
    iterations of ``t_ours`` seconds."""
    times, starts = llirl_inference(cfg, periods)
    med, worst = statistics.median(times), max(times)
    at = times.index(worst) + 1
    # the first period also chooses the models' lengthscale and prior precision, once a run
    later = max(times[1:]) if len(times) > 1 else worst
    compared = [t for t in starts if t > 0]
    return (
        f"LLIRL period-start inference over {periods} periods: median {1e3 * med:.0f} ms "
        f"({med / t_ours:.1f} CA policy iterations), max {1e3 * worst:.0f} ms "
        f"({worst / t_ours:.1f}, period {at}; after the first period {later / t_ours:.1f}); "
        f"its start comparison ran in {len(compared)} periods: "
        f"median {statistics.median(compared or [0.0]) / t_ours:.1f}, max "
        f"{max(compared or [0.0]) / t_ours:.1f} CA policy iterations"
    )


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def run_bench(cfg: DictConfig) -> float:
    """Prints every timing; returns the policy-iteration ratio."""
    bench = SETTINGS
    if cfg.get("threads") is not None:
        torch.set_num_threads(int(cfg.threads))
    n, rounds = int(bench.iterations), int(bench.rounds)
    project_iterations(cfg, 3)  # warm-up of both paths
    plain_iterations(cfg, 3)
    ours, plain = [], []
    for _ in range(rounds):
        ours.append(project_iterations(cfg, n))
        plain.append(plain_iterations(cfg, n))
    t_ours, t_plain = statistics.median(ours), statistics.median(plain)
    ratio = t_ours / t_plain
    print(
        f"policy iteration (m={cfg.train.episodes}, H={cfg.env.horizon}, {cfg.env.name}, "
        f"{rounds} rounds of {n}): project {1e3 * t_ours:.1f} ms, plain PyTorch "
        f"{1e3 * t_plain:.1f} ms, ratio {ratio:.2f}"
    )
    periods = int(bench.inference_periods)
    if periods:
        print(inference_line(cfg, periods, t_ours))
    share, per_task, count = evaluation_share(cfg, t_ours, bench.eval_every, bench.eval_probe)
    if count:
        print(
            f"evaluation (eval.every={bench.eval_every}, eval.probe={bench.eval_probe}): "
            f"{1e3 * per_task:.0f} ms per task evaluation, {count} in a paper-protocol LLIRL run "
            f"(T=50, 100 iterations): {100 * share:.1f}% of the run"
        )
    n_base = int(bench.baseline_iterations)
    if n_base:
        adaptive, _ = baseline_iterations(cfg, "adaptive", n_base)
        _, meta = baseline_iterations(cfg, "maml", n_base)
        print(
            f"Adaptive policy iteration {1e3 * adaptive:.0f} ms ({adaptive / t_ours:.1f} CA "
            f"policy iterations); MAML meta-iteration "
            f"{1e3 * meta:.0f} ms ({meta / t_ours:.1f} CA policy iterations)"
        )
    m = int(cfg.train.episodes)
    for robot in bench.locomotion:
        ours_rate, plain_rate = locomotion_rates(cast(Robot, robot), m, 100,
                                                 int(bench.locomotion_rounds))  # fmt: skip
        ppo, steps = ppo_iteration(cfg, robot, int(bench.ppo_iterations))
        print(
            f"{robot} (m={m}): batched env {ours_rate:,.0f} control steps/s, plain mj_step loop "
            f"{plain_rate:,.0f}/s, ratio {plain_rate / ours_rate:.2f}; PPO iteration "
            f"({m} episodes of up to 100 steps, {steps:.0f} steps, + update) {1e3 * ppo:.0f} ms"
        )
    return ratio


def main() -> None:
    """The command: the ``bench.*`` settings read apart, the rest handed to Hydra after
    :data:`RUN_OVERRIDES`."""
    global SETTINGS
    SETTINGS, rest = bench_settings(sys.argv[1:])
    sys.argv = [sys.argv[0], *RUN_OVERRIDES, *rest]
    run_bench()


if __name__ == "__main__":
    main()
