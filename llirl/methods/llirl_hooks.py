"""The two torchrl ``Trainer`` hooks LLIRL is made of.

:class:`ClusterInferenceHook` acts when a period starts: it explores the new environment with
the uniform policy, asks the :class:`~llirl.mixture.EnvModelMixture` which cluster the data comes
from (creating one if the data calls for it), and loads that cluster's policy into the actor the
learner trains. :class:`PolicyWriteBackHook` acts when the period ends and copies the trained
policy back into the library. Both listen to the trainer's
:class:`~llirl.periods.hooks.PeriodClock`, so they work on any torchrl ``Trainer`` that has one.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.collectors import BaseCollector
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.trainers import Trainer, TrainerHookBase

from llirl.choices import NewPolicyInit, check_settings
from llirl.collectors.episodes import EpisodeCollector, episode_returns
from llirl.collectors.layout import MASK_KEY, as_episodes, require_keys
from llirl.envs.batched import BatchedTaskEnv
from llirl.errors import NumericalError
from llirl.methods.library import OptimizerShare, PolicyLibrary
from llirl.methods.start_rule import START_CANDIDATES, StartRule
from llirl.mixture.mixture import InferenceResult, Mixture
from llirl.mixture.models import build_windows, check_model, window_keys
from llirl.periods.hooks import PeriodClock
from llirl.periods.state import LifelongState
from llirl.policies.exploration import sampling_from
from llirl.policies.gaussian import SideBySide


def exploration_windows(
    draw: Callable[[], TensorDictBase],
    batches: int,
    model: str,
    window: int,
    *,
    action_bounds: tuple[float, float] | None = None,
    state_change: bool = True,
    mask_key: NestedKey = MASK_KEY,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
    """``batches`` exploration batches from ``draw()`` as the mixture's data: ``(X, Y, episode
    of each row, env steps)``, episodes numbered across the batches."""
    xs, ys, eps, steps, offset = [], [], [], 0, 0
    for _ in range(batches):
        batch = draw()
        require_keys(batch, window_keys(model), "the exploration batch")
        episodes = as_episodes(batch, mask_key=mask_key)
        steps += int(episodes.get(MASK_KEY).sum())
        x, y, ep = build_windows(
            episodes, model, window, action_bounds=action_bounds, state_change=state_change
        )
        xs.append(x)
        ys.append(y)
        eps.append(ep + offset)
        offset += episodes.shape[0]
    return torch.cat(xs), torch.cat(ys), torch.cat(eps), steps


class PolicyComparison:
    """Measures how well policies start on the new environment: the episode returns of one
    batch of ``m`` episodes each, run on a scratch copy of the actor, every candidate's batch
    with the same random numbers.

    Common random numbers: the candidates' action noise is drawn from one seed (a fresh one per
    comparison, from ``generator``) and the env's initial states from one state of its
    generator, so that two candidates' returns, episode by episode, differ by what the policies
    do rather than by the luck of a batch (see :mod:`~llirl.methods.start_rule`). An actor
    without a ``generator`` of its own draws from the global stream, which is seeded the same
    way for each candidate and put back afterwards.

    Args:
        env: the (batched) environment of the period.
        actor: the live actor; a copy of it runs the candidates, the actor itself is not touched.

    Keyword Args:
        generator: the generator of the comparisons' seeds; a stream of its own, so that
            comparing policies does not move the exploration's (and with uniform exploration the
            clusters stay independent of the learner). ``None``: the global stream.
        max_steps: the episode length cap; needed for an env other than the project's (see
            :class:`~llirl.collectors.EpisodeCollector`).
        make_env: ``make_env(rows)``, a fresh env of the run's kind with ``rows`` rows. Given
            (``method=llirl`` gives it), the candidates run side by side in one rollout of one
            block of ``m`` rows each (:class:`~llirl.policies.gaussian.SideBySide`; the env's
            :attr:`~llirl.envs.BatchedTaskEnv.replicas` gives each block the same initial
            states): the same random numbers, and the same returns (to float rounding), as
            one batch per candidate, for about the cost of one on small envs. Used where it
            applies (a :class:`~llirl.envs.BatchedTaskEnv` with reset-only transforms, an actor
            that :meth:`~llirl.policies.gaussian.SideBySide.supports`); one batch per
            candidate otherwise.
    """

    def __init__(
        self,
        env: Any,
        actor: nn.Module,
        *,
        generator: torch.Generator | None = None,
        max_steps: int | None = None,
        make_env: Callable[[int], BatchedTaskEnv] | None = None,
    ) -> None:
        self.scratch = copy.deepcopy(actor)
        self.collector = EpisodeCollector(env, self.scratch, max_steps=max_steps)
        self.generator = generator
        self.make_env = make_env
        self._wide: dict[int, EpisodeCollector] = {}  # by number of candidates, built once

    def _env_generator(self) -> torch.Generator | None:
        env = self.collector.env
        base = env.base_env if isinstance(env, TransformedEnv) else env
        return getattr(base, "generator", None) if isinstance(base, BatchedTaskEnv) else None

    def returns(
        self, policies: Mapping[str, dict[str, torch.Tensor]]
    ) -> tuple[dict[str, torch.Tensor], int]:
        """``({name: episode returns [m]}, env steps of all batches)``: one batch with each
        policy's weights, in the mapping's order, all on the same random numbers."""
        seed = int(torch.randint(2**62, (1,), generator=self.generator))
        device = self.collector.env.device or "cpu"
        wide = self._side_by_side(len(policies))
        if wide is not None:
            return self._returns_side_by_side(wide, policies, seed, device)
        env_generator = self._env_generator()
        env_state = None if env_generator is None else env_generator.get_state()
        out: dict[str, torch.Tensor] = {}
        steps = 0
        for name, policy in policies.items():
            if env_generator is not None and env_state is not None:
                env_generator.set_state(env_state)
            self.scratch.load_state_dict(policy)
            noise = torch.Generator(device=device).manual_seed(seed)
            with sampling_from(self.scratch, noise), torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)  # what draws from the global stream draws the same
                batch = self.collector.rollout()
            out[name] = episode_returns(batch).double()
            steps += int(batch.get(MASK_KEY).sum())
        return out, steps

    def _side_by_side(self, count: int) -> EpisodeCollector | None:
        """The collector of one rollout of ``count`` candidates side by side, ``None`` where
        that does not apply (see ``make_env``)."""
        if self.make_env is None or count < 2 or self.collector._fast_env is None:
            return None
        if not SideBySide.supports(self.scratch):
            return None
        wide = self._wide.get(count)
        if wide is None:
            rows = count * self.collector.num_rows
            env = self.make_env(rows)
            if not isinstance(env, BatchedTaskEnv) or env.num_rows != rows:
                raise ValueError(f"make_env({rows}) must return a BatchedTaskEnv of {rows} rows")
            env.replicas = count
            wide = self._wide[count] = EpisodeCollector(
                env, self.scratch, max_steps=self.collector.max_steps
            )
        return wide

    def _returns_side_by_side(
        self,
        wide: EpisodeCollector,
        policies: Mapping[str, dict[str, torch.Tensor]],
        seed: int,
        device: torch.device | str,
    ) -> tuple[dict[str, torch.Tensor], int]:
        """:meth:`returns` in one rollout: the period's env's task and generator lent to the
        wide env, whose blocks start where the period's env would."""
        base = self.collector._fast_env
        env = wide._fast_env
        assert base is not None and isinstance(env, BatchedTaskEnv)
        env.set_task(base.task.repeat(len(policies), 1))
        env.set_generator(self._env_generator())
        noise = torch.Generator(device=device).manual_seed(seed)
        wide.policy = SideBySide(self.scratch, list(policies.values()), noise)  # type: ignore[arg-type]
        try:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                batch = wide.rollout()
        finally:
            env.set_generator(None)
        m, out = self.collector.num_rows, {}
        for b, name in enumerate(policies):
            # each block's batch cut where its own rollout would have stopped: a float sum
            # over more (masked) steps would round differently
            block = batch[b * m : (b + 1) * m]
            length = int(block.get(MASK_KEY).sum(-1).max())
            out[name] = episode_returns(block[:, :length]).double()
        return out, int(batch.get(MASK_KEY).sum())

    def state_dict(self) -> dict[str, Any]:
        generator = None if self.generator is None else self.generator.get_state()
        return {"collector": self.collector.state_dict(), "generator": generator}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.collector.load_state_dict(state["collector"])
        if self.generator is not None and state.get("generator") is not None:
            self.generator.set_state(state["generator"])


#: The hook's ``comparison`` and ``graft`` default: what ``method=llirl`` uses, where it applies.
AUTO = "auto"


def default_comparison(
    explorer: Any, actor: nn.Module, generator: torch.Generator | None
) -> PolicyComparison | None:
    """``method=llirl``'s start comparison for a hand-built hook: one batch per candidate on the
    explorer's env (an :class:`~llirl.collectors.EpisodeCollector`'s, or a torchrl collector's,
    with the collector's episode length). ``None`` (every period starts from the cluster's
    policy) when the explorer shows no env, or an unbatched one: a batch of one episode has no
    standard error to judge "clearly better" by."""
    env = getattr(explorer, "env", None)
    if not isinstance(env, EnvBase) or env.batch_size.numel() < 2 or len(env.batch_size) > 1:
        return None
    if isinstance(explorer, EpisodeCollector):
        return PolicyComparison(env, actor, generator=generator, max_steps=explorer.max_steps)
    frames = int(getattr(explorer, "requested_frames_per_batch", 0) or 0)
    steps = frames // env.batch_size.numel()
    return PolicyComparison(env, actor, generator=generator, max_steps=steps) if steps else None


def default_graft(actor: nn.Module) -> tuple[str, ...]:
    """``method=llirl``'s graft, ``[trunk, log_std]``, for an actor that names its trunk
    (``trunk()``, as :class:`~llirl.policies.GaussianMLPActor`) and has a ``log_std``; none
    for any other actor."""
    trunk = getattr(actor, "trunk", None)
    if not callable(trunk) or "log_std" not in actor.state_dict():
        return ()
    return (*trunk(), "log_std")


def start_settings(
    comparison: PolicyComparison | str | None,
    graft: Sequence[str] | str,
    explorer: Any,
    actor: nn.Module,
    generator: torch.Generator | None,
) -> tuple[PolicyComparison | None, tuple[str, ...]]:
    """The hook's ``(comparison, graft)``, each ``"auto"`` replaced by ``method=llirl``'s."""
    if isinstance(comparison, str) and comparison != AUTO:
        raise ValueError(
            f"comparison must be a PolicyComparison, None or {AUTO!r}, got {comparison!r}"
        )
    if isinstance(graft, str) and graft != AUTO:
        raise ValueError(f"graft must be a list of actor entries or {AUTO!r}, got {graft!r}")
    if isinstance(comparison, str):
        comparison = default_comparison(explorer, actor, generator)
    return comparison, default_graft(actor) if isinstance(graft, str) else tuple(graft)


def new_cluster_margin(result: InferenceResult) -> dict[str, float | None]:
    """How near the period came to the other decision, in nats, from the candidates' prior and
    likelihood (the new-cluster candidate is the last entry of each list).

    ``new_cluster_lead``: the new candidate's log-likelihood minus that of the best kept
    cluster (the kept one with the highest prior plus log-likelihood); ``new_cluster_needs``:
    the lead the prior asks of it, that cluster's log prior minus the new candidate's. The
    candidate wins the inference's first step exactly when its lead exceeds what it needs.
    Both are ``None`` in the first period, which has no kept cluster.
    """
    prior, likelihood = result.log_prior, result.log_likelihood
    if len(likelihood) < 2:
        return {"new_cluster_lead": None, "new_cluster_needs": None}
    best = max(range(len(likelihood) - 1), key=lambda k: prior[k] + likelihood[k])
    return {
        "new_cluster_lead": likelihood[-1] - likelihood[best],
        "new_cluster_needs": prior[best] - prior[-1],
    }


class ClusterInferenceHook(TrainerHookBase):
    """Period start: explore, infer the cluster, start from that cluster's policy.

    Args:
        mixture: the environment-model mixture.
        library: the policy library (one entry per cluster).
        actor: the live policy the learner trains; it must support ``load_state_dict`` and,
            for ``new_policy_init="random"``, ``reset_parameters(generator)``.
        explorer: where the exploration batches come from, on the same environment: an
            :class:`~llirl.collectors.EpisodeCollector` (``rollout()``), any torchrl collector
            (``next()``; give it ``reset_at_each_iter=True`` when it shares the env with the
            training collector), or a callable returning a batch. Any layout a torchrl
            collector writes (see :func:`~llirl.collectors.layout.as_episodes`).

    Keyword Args:
        model: the environment-model form, ``"g1"``, ``"g2"``, ``"g3"`` or ``"gr"`` (the
            reward from ``("next", "reward_input")``; any other name is refused here, as is a
            ``library.shared`` name that ``actor`` lacks).
        window: ``h``, steps per model sample. Defaults to ``1``, as ``method=llirl`` (the paper:
            ``4``).
        explore_batches: exploration batches (of ``m`` episodes) per period. Defaults to ``1``.
        new_policy_init: the policy of a new cluster (with the optimiser state it was trained
            with, when copied): a copy of the old cluster with the highest
            posterior (``"from_best"``), of the policy trained last (``"from_last"``), or fresh
            weights (``"random"``). Defaults to ``"from_best"``.
        comparison: with it, when the chosen cluster's policy is not the one trained last, one
            batch of each is run, on common random numbers, and the period starts from the
            cluster's policy only when its return is clearly higher (see ``start_rule``), else
            goes on with the last one; the cluster still receives
            the trained policy at the period's end. A library should not cost more than it
            gives: the policy CA would continue with stays a candidate. Its episodes count in
            ``env_steps``. ``None``: always the cluster's policy (the paper). Defaults to
            ``"auto"``, as ``method=llirl``: a :class:`PolicyComparison` on the explorer's env
            (see :func:`default_comparison`; none where the explorer has no batched env).
        graft: ``state_dict`` entries (names or module prefixes) of a third candidate of the
            comparison: the cluster's policy with these entries from the policy trained last
            (with ``["mean_net.0", "mean_net.2", "log_std"]``, the cluster's output layer on the
            trunk trained last). ``()``: two candidates. Defaults to ``"auto"``, as
            ``method=llirl``: the actor's trunk and ``log_std`` (see :func:`default_graft`).
        start_rule: how the candidates' paired returns choose the start. Defaults to
            :class:`~llirl.methods.start_rule.StartRule` with a margin of one standard error of
            the paired difference.
        action_bounds: ``(low, high)`` the environment clips actions to; the models see the
            clipped actions (see :func:`~llirl.mixture.build_windows`).
        state_change: ``g2`` / ``g3`` predict the change of state ``s' - s`` (the units the
            mixture's ``resolution`` is measured in); ``False``: the next state (the paper).
        optimizer: the learner's optimiser, whose state follows the policies (see
            :class:`PolicyLibrary`).
        state: the run's state, whose ``env_steps`` the exploration steps are added to.
        generator: the generator of fresh policy weights.
        on_result: called with ``(period, result, record)`` after each inference.
        mask_key: where a padded exploration batch keeps its mask of valid steps.
    """

    def __init__(
        self,
        mixture: Mixture,
        library: PolicyLibrary,
        actor: nn.Module,
        explorer: EpisodeCollector | BaseCollector | Callable[[], TensorDictBase],
        *,
        model: str,
        window: int = 1,
        explore_batches: int = 1,
        new_policy_init: NewPolicyInit = "from_best",
        action_bounds: tuple[float, float] | None = None,
        state_change: bool = True,
        comparison: PolicyComparison | str | None = AUTO,
        graft: Sequence[str] | str = AUTO,
        start_rule: StartRule | None = None,
        optimizer: torch.optim.Optimizer | None = None,
        state: LifelongState | None = None,
        generator: torch.Generator | None = None,
        on_result: Callable[[int, InferenceResult, dict[str, Any]], None] | None = None,
        mask_key: NestedKey = MASK_KEY,
    ) -> None:
        check_settings(new_policy_init=new_policy_init)
        check_model(model)  # a typo fails here, not at the first period
        library.check_shared(actor)  # as does a shared entry the actor lacks
        if explore_batches < 1:
            raise ValueError(f"explore_batches must be >= 1, got {explore_batches}")
        if not (isinstance(explorer, BaseCollector) or callable(explorer)):
            raise TypeError(
                "explorer must be a torchrl collector or a callable returning a batch, got "
                f"{type(explorer).__name__}"
            )
        if getattr(getattr(explorer, "policy", None), "mode", None) == "frozen" and not callable(
            getattr(mixture, "absorb", None)
        ):
            raise TypeError(
                f"a frozen explorer needs a mixture with absorb(x, y, cluster); "
                f"{type(mixture).__name__} has none"
            )
        self.mixture, self.library, self.actor, self.explorer = mixture, library, actor, explorer
        self.model, self.window, self.explore_batches = model, int(window), int(explore_batches)
        self.new_policy_init = new_policy_init
        self.action_bounds, self.state_change = action_bounds, bool(state_change)
        self.comparison, self.graft = start_settings(comparison, graft, explorer, actor, generator)
        self.start_rule = StartRule() if start_rule is None else start_rule
        self.optimizer, self.state, self.generator = optimizer, state, generator
        self.on_result = on_result
        self.mask_key = mask_key
        #: the cluster of each period so far, 0-based as ``InferenceResult.cluster`` and
        #: ``library.active``; the run files (``clusters.jsonl``, ``summary.json``) count from 1
        self.assignments: list[int] = []
        #: the start of each period so far: ``"cluster"``, ``"last"`` or ``"graft"``
        self.starts: list[str] = []
        #: the env steps of a frozen explorer's extra exploration when it took its snapshot
        self.snapshot_steps = 0

    def register(self, trainer: Trainer, name: str = "cluster_inference") -> None:
        trainer.register_module(name, self)
        PeriodClock.of(trainer).add_listener(self)

    def _draw(self) -> TensorDictBase:
        explorer = self.explorer
        if isinstance(explorer, EpisodeCollector):
            return explorer.rollout()
        if isinstance(explorer, BaseCollector):
            return explorer.next()
        return explorer()

    def explore(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
        """Runs the exploration batches; returns ``(X, Y, episode ids, env steps)``."""
        return exploration_windows(
            self._draw,
            self.explore_batches,
            self.model,
            self.window,
            action_bounds=self.action_bounds,
            state_change=self.state_change,
            mask_key=self.mask_key,
        )

    def _new_policy(
        self, result: InferenceResult
    ) -> tuple[dict[str, torch.Tensor], OptimizerShare | None]:
        """A new cluster's policy and the optimiser state its learner continues from.

        A copied policy brings its optimiser state along (Adam's moments, for PPO), so the new
        cluster's learner continues exactly as the source's would; fresh weights start fresh.
        """
        if not len(self.library) or self.new_policy_init == "from_last":
            if self.optimizer is None:
                return self.actor.state_dict(), None
            return self.actor.state_dict(), self.library.share(self.actor, self.optimizer)
        if self.new_policy_init == "from_best":
            # in log space: the old clusters' posteriors may all underflow next to the new one's
            best = int(torch.tensor(result.initial_log_posterior[: len(self.library)]).argmax())
            return self.library.policies[best], self.library.optimizer_states[best]
        fresh = copy.deepcopy(self.actor)
        reset: Callable[[torch.Generator | None], None] = fresh.reset_parameters  # type: ignore[assignment]
        reset(self.generator)
        return fresh.state_dict(), None

    def _choose_start(self, cluster: int, last: int | None) -> tuple[str, list[float] | None, int]:
        """``("cluster" | "last" | "graft", [mean return of the cluster's, of the last policy (,
        of the graft)], env steps)``: one batch with each candidate, on common random numbers,
        the choice by :class:`~llirl.methods.start_rule.StartRule` (the graft: the cluster's
        policy with the ``graft`` entries from the last policy)."""
        if self.comparison is None or last is None:
            return "cluster", None, 0
        live = self.actor.state_dict()
        candidates = {"cluster": self.library.policy(cluster, self.actor)}
        if self.graft:
            candidates["graft"] = self.library.policy(cluster, self.actor, keep=self.graft)
        candidates = {
            name: policy
            for name, policy in candidates.items()
            if not all(torch.equal(policy[k], live[k]) for k in live)
        }
        if not candidates:
            return "cluster", None, 0
        policies = {"last": live, **candidates}
        returns, steps = self.comparison.returns(
            {name: policies[name] for name in START_CANDIDATES if name in policies}
        )
        # a candidate equal to the live policy was not run: its return is the last policy's
        means = [
            float(returns.get("cluster", returns["last"]).mean()),
            float(returns["last"].mean()),
        ]
        if "graft" in returns:
            means.append(float(returns["graft"].mean()))
        return self.start_rule.choose(returns), means, steps

    def on_period_start(self, period: int) -> None:
        start = time.perf_counter()
        x, y, episodes, steps = self.explore()
        try:
            result = self.mixture.infer(x, y, episodes)
        except NumericalError as exc:
            raise NumericalError(exc.quantity, period + 1) from exc
        last = self.library.active  # the cluster whose policy the actor holds, if any
        while len(self.library) < self.mixture.num_clusters:
            self.library.add(*self._new_policy(result))
        begin, start_returns, compare_steps = self._choose_start(result.cluster, last)
        steps += compare_steps
        if begin == "cluster":
            self.library.load(result.cluster, self.actor, self.optimizer)
        elif begin == "graft":
            self.library.load(result.cluster, self.actor, self.optimizer, keep=self.graft)
        else:  # continue the live policy and its optimiser state; the cluster gets it back
            self.library.active = result.cluster
        self.assignments.append(result.cluster)
        self.starts.append(begin)
        if self.state is not None:
            self.state.env_steps += steps
        record = {
            "period": period + 1,
            **result.as_dict(),
            "cluster": result.cluster + 1,  # the run files count from 1
            "start": begin,
            "start_returns": start_returns,
            "explore_steps": steps,
            "inference_s": round(time.perf_counter() - start, 4),
            **new_cluster_margin(result),
        }
        if self.on_result is not None:
            self.on_result(period, result, record)

    @property
    def behaviour(self) -> Any:
        """The exploration's behaviour policy, when the explorer is a collector that has one."""
        return getattr(self.explorer, "policy", None)

    def on_period_end(self, period: int) -> None:
        """A frozen explorer takes its snapshot when the first period ends, and explores that
        period's environment once more with it, so that the cluster it was inferred for has
        seen what the snapshot's behaviour sees before any later period is compared with it
        (the same environment: strictly online). Its steps count in ``env_steps``."""
        behaviour = self.behaviour
        if not getattr(behaviour, "awaits_freeze", False) or not self.assignments:
            return
        behaviour.freeze()
        x, y, _, steps = self.explore()
        self.mixture.absorb(x, y, self.assignments[-1])
        self.snapshot_steps = steps
        if self.state is not None:
            self.state.env_steps += steps

    def _explorer_state(self) -> Any:
        state_dict = getattr(self.explorer, "state_dict", None)
        return None if state_dict is None else state_dict()

    def state_dict(self) -> dict[str, Any]:
        snapshot = getattr(self.behaviour, "snapshot_state", None)
        return {
            "assignments": list(self.assignments),
            "starts": list(self.starts),
            "generator": None if self.generator is None else self.generator.get_state(),
            "explorer": self._explorer_state(),
            "comparison": None if self.comparison is None else self.comparison.state_dict(),
            "snapshot": None if snapshot is None else snapshot(),
            "snapshot_steps": self.snapshot_steps,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.assignments = list(state_dict["assignments"])
        self.starts = list(state_dict.get("starts", []))
        if self.generator is not None and state_dict.get("generator") is not None:
            self.generator.set_state(state_dict["generator"])
        if state_dict.get("explorer") is not None and hasattr(self.explorer, "load_state_dict"):
            self.explorer.load_state_dict(state_dict["explorer"])
        if self.comparison is not None and state_dict.get("comparison") is not None:
            self.comparison.load_state_dict(state_dict["comparison"])
        if state_dict.get("snapshot") is not None:
            self.behaviour.freeze(state_dict["snapshot"])
        self.snapshot_steps = int(state_dict.get("snapshot_steps", 0))


class PolicyWriteBackHook(TrainerHookBase):
    """Period end: the trained policy goes back to its cluster, ``theta^(l*) <- theta*``.

    Args:
        library: the policy library; its ``active`` cluster receives the policy.
        actor: the live policy.
        optimizer: the learner's optimiser (its state is stored with the policy when the
            library keeps optimiser states).
    """

    def __init__(
        self,
        library: PolicyLibrary,
        actor: nn.Module,
        optimizer: torch.optim.Optimizer | None = None,
    ) -> None:
        self.library, self.actor, self.optimizer = library, actor, optimizer

    def register(self, trainer: Trainer, name: str = "policy_write_back") -> None:
        trainer.register_module(name, self)
        PeriodClock.of(trainer).add_listener(self)

    def on_period_start(self, period: int) -> None:
        return None

    def on_period_end(self, period: int) -> None:
        self.library.store(self.actor, self.optimizer)

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None
