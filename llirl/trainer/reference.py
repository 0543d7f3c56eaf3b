"""LLIRL's period loop written out top to bottom: the reference implementation.

``method=llirl`` runs as torchrl ``Trainer`` hooks (:class:`~llirl.methods.ClusterInferenceHook`
at a period's start, :class:`~llirl.methods.PolicyWriteBackHook` at its end), which is what lets
users put LLIRL on their own trainers. This module is the same algorithm as one function a
reader can follow, in the style of a single-file implementation, on the same pieces: the
environment and its :class:`~llirl.transforms.TaskSchedule`, the episode collector, the mixture
of environment models, the policy library, the start rule and the loss, with no hook and no
``Trainer``. It gives the same ``returns.npy`` and cluster assignments as ``method=llirl``, bit
for bit (``tests/test_reference.py``), so it documents the hooks and checks them at once.

Left out, because they do not change what is learnt: checkpoints and resuming, the logger, the
continual evaluation (``eval.every``), the timings.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import torch
from omegaconf import DictConfig
from torchrl.envs import TransformedEnv

from llirl.choices import ExploreMode
from llirl.collectors.episodes import EpisodeCollector, episode_returns
from llirl.errors import ConfigError
from llirl.methods.env_fit import fit_to_env
from llirl.methods.library import PolicyLibrary
from llirl.methods.llirl import LLIRL, actor_entries, env_explorer
from llirl.methods.start_rule import START_CANDIDATES, PolicyComparison, StartRule
from llirl.mixture.windows import exploration_windows, input_dim, output_dim
from llirl.policies.exploration import ExplorationPolicy
from llirl.policies.gaussian import UniformPolicy
from llirl.seeding import make_generator
from llirl.trainer.build import build_env, build_parts
from llirl.transforms import TaskSchedule


@dataclass
class ReferenceResult:
    """What the reference loop learnt: ``returns`` ``[T, iterations]`` (as ``returns.npy``),
    each period's cluster (0-based) and start (``"cluster"``, ``"last"`` or ``"graft"``)."""

    returns: np.ndarray
    assignments: list[int]
    starts: list[str]


def run_llirl(cfg: DictConfig) -> ReferenceResult:
    """Runs LLIRL on the composed configuration ``cfg`` (``method=llirl`` or one of its
    variants) and returns what it learnt."""
    p = _build(cfg)
    returns = np.full((p.num_periods, p.iterations), np.nan)
    assignments: list[int] = []
    starts: list[str] = []
    for period in range(p.num_periods):
        p.schedule.set_period(period)  # the environment changes, unannounced to the agent

        # 1. explore the new environment; 2. infer its cluster (a new one if the data say so)
        x, y, episodes, _ = exploration_windows(
            p.explorer.rollout, p.batches, p.kind, p.method.window,
            action_bounds=p.bounds, state_change=p.method.state_change,
        )  # fmt: skip
        result = p.mixture.infer(x, y, episodes)
        last = p.library.active  # the cluster whose policy the actor holds (None at first)
        while len(p.library) < p.mixture.num_clusters:  # a new cluster gets a policy
            p.library.add(*_new_policy(p, result))

        # 3. the start: the cluster's policy, unless one batch of each candidate on common
        #    random numbers says the policy trained last (or their graft) is clearly better
        begin = _choose_start(p, result.cluster, last)
        if begin == "cluster":
            p.library.load(result.cluster, p.actor, p.optimizer)
        elif begin == "graft":
            p.library.load(result.cluster, p.actor, p.optimizer, keep=p.graft)
        else:  # go on with the live policy; the cluster receives it at the period's end
            p.library.active = result.cluster
        assignments.append(result.cluster)
        starts.append(begin)

        # 4. train the policy on this environment: the learner's iterations
        for iteration in range(p.iterations):
            batch = p.collector.rollout()  # m whole episodes
            if p.advantage is not None:
                batch = p.advantage(batch)
            returns[period, iteration] = float(episode_returns(batch).mean())
            for _ in range(p.epochs):
                losses = p.loss(batch)
                total = sum(v for k, v in losses.items() if k.startswith("loss"))
                cast(torch.Tensor, total).backward()
                if p.max_norm is not None:
                    torch.nn.utils.clip_grad_norm_(p.params, p.max_norm)
                p.optimizer.step()
                p.optimizer.zero_grad()

        # 5. write the trained policy (and its optimiser state) back into its cluster
        p.library.store(p.actor, p.optimizer)
    return ReferenceResult(returns=returns, assignments=assignments, starts=starts)


def _new_policy(p: Any, result: Any) -> tuple[dict[str, torch.Tensor], Any]:
    """A new cluster's policy and optimiser state: the live ones for the first cluster (and
    ``from_last``), the most probable old cluster's (``from_best``), or fresh weights."""
    if not len(p.library) or p.method.new_policy_init == "from_last":
        return p.actor.state_dict(), p.library.share(p.actor, p.optimizer)
    if p.method.new_policy_init == "from_best":
        best = int(torch.tensor(result.initial_log_posterior[: len(p.library)]).argmax())
        return p.library.policies[best], p.library.optimizer_states[best]
    fresh = copy.deepcopy(p.actor)
    fresh.reset_parameters(p.fresh)
    return fresh.state_dict(), None


def _choose_start(p: Any, cluster: int, last: int | None) -> str:
    """``"cluster"``, ``"last"`` or ``"graft"``: the start rule on one batch of each candidate
    that differs from the live policy (none to compare: the cluster's)."""
    if p.compare is None or last is None:
        return "cluster"
    live = p.actor.state_dict()
    candidates = {"cluster": p.library.policy(cluster, p.actor)}
    if p.graft:
        candidates["graft"] = p.library.policy(cluster, p.actor, keep=p.graft)
    candidates = {n: c for n, c in candidates.items()
                  if not all(torch.equal(c[k], live[k]) for k in live)}  # fmt: skip
    if not candidates:
        return "cluster"
    policies = {"last": live, **candidates}
    paired, _ = p.compare.returns({n: policies[n] for n in START_CANDIDATES if n in policies})
    return p.rule.choose(paired)


@dataclass
class _Pieces:
    """Everything the loop uses, built as ``build_run`` and ``LLIRL.setup`` build it."""

    method: LLIRL
    schedule: TaskSchedule
    collector: EpisodeCollector
    actor: Any
    loss: torch.nn.Module
    advantage: Any
    optimizer: torch.optim.Optimizer
    params: list[torch.nn.Parameter]
    epochs: int
    max_norm: float | None
    num_periods: int
    iterations: int
    kind: str
    batches: int
    bounds: tuple[float, float]
    mixture: Any
    library: PolicyLibrary
    explorer: EpisodeCollector
    compare: PolicyComparison | None
    graft: list[str]
    rule: StartRule
    fresh: torch.Generator


def _build(cfg: DictConfig) -> _Pieces:
    """The pieces: ``build_run``'s (:func:`~llirl.trainer.build.build_parts`), then LLIRL's
    made as ``LLIRL.setup`` makes them, in its order (the random streams follow it)."""
    parts = build_parts(cfg)
    method, seed, info, device = parts.method, parts.seed, parts.info, parts.device
    if not isinstance(method, LLIRL):
        raise ConfigError("method", f"the reference loop is LLIRL's, got {type(method).__name__}")
    env, tasks, schedule, gens = parts.env, parts.tasks, parts.schedule, parts.generators
    actor, loss, advantage, optimizer = parts.actor, parts.loss, parts.advantage, parts.optimizer
    world = TransformedEnv(env, schedule)  # the env whose task the schedule sets
    num_periods, iterations = int(tasks.shape[0]), int(cfg.train.iterations)
    collector = EpisodeCollector(world, actor, total_batches=num_periods * iterations)

    fit = fit_to_env(env)  # what LLIRL's "auto" settings are on this env
    kind, explore, batches = method.env_settings(fit)
    width = input_dim(kind, env.obs_dim, env.act_dim, getattr(env, "reward_input_dim", 0))
    dims = (method.window * width, method.window * output_dim(kind, env.obs_dim))
    mixture = method.build_mixture(dims, fit, kind, device, seed)
    library = PolicyLibrary(keep_optimizer_state=method.keep_optimizer_state,
                            shared=actor_entries("shared", method.shared, actor))  # fmt: skip
    uniform = UniformPolicy(env.action_low, env.action_high, env.act_dim,
                            generator=gens["explore"])  # fmt: skip
    own = env_explorer(env, gens["explore"], "method.explore") if explore == "env" else None
    behaviour = ExplorationPolicy(
        uniform, actor, mode=cast(ExploreMode, explore), generator=gens["explore"], own=own
    )
    compare = None
    if method.start == "compare":
        compare = PolicyComparison(
            world, actor, generator=make_generator(seed, "compare", device),
            make_env=lambda rows: build_env(cfg, rows, torch.Generator(), device),
        )  # fmt: skip
    return _Pieces(
        method=method, schedule=schedule, collector=collector, actor=actor, loss=loss,
        advantage=advantage, optimizer=optimizer,
        params=[q for group in optimizer.param_groups for q in group["params"]],
        epochs=int(cfg.learner.get("epochs", 1)), max_norm=info.max_grad_norm,
        num_periods=num_periods, iterations=iterations, kind=kind,
        batches=batches,
        bounds=(float(env.action_low), float(env.action_high)), mixture=mixture,
        library=library, explorer=EpisodeCollector(world, behaviour), compare=compare,
        graft=actor_entries("graft", method.graft, actor), rule=method.start_rule,
        fresh=make_generator(seed, "library", device),
    )  # fmt: skip
