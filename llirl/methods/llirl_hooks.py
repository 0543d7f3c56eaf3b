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
from collections.abc import Callable, Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.collectors import BaseCollector
from torchrl.trainers import Trainer, TrainerHookBase

from llirl.choices import NewPolicyInit, check_settings
from llirl.collectors.episodes import EpisodeCollector
from llirl.collectors.layout import MASK_KEY
from llirl.errors import NumericalError
from llirl.methods.library import OptimizerShare, PolicyLibrary
from llirl.methods.start_rule import (
    AUTO,
    START_CANDIDATES,
    PolicyComparison,
    StartRule,
    start_settings,
)
from llirl.mixture.mixture import InferenceResult, Mixture
from llirl.mixture.windows import check_model, exploration_windows
from llirl.periods.hooks import PeriodClock
from llirl.periods.state import LifelongState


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
        inferred = time.perf_counter()
        begin, start_returns, compare_steps = self._choose_start(result.cluster, last)
        compared = time.perf_counter()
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
            "inference_s": round(inferred - start, 4),  # exploration and inference
            "start_s": round(compared - inferred, 4),  # the start comparison's rollouts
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
