"""The two torchrl ``Trainer`` hooks LLIRL is made of.

:class:`ClusterInferenceHook` acts when a period starts: it explores the new environment with
the uniform policy, asks the :class:`~llirl.mixture.EnvModelMixture` which cluster the data comes
from (creating one if the data calls for it), and loads that cluster's policy into the actor the
learner trains. :class:`PolicyWriteBackHook` acts when the period ends and copies the trained
policy back into the library. Both listen to the trainer's
:class:`~llirl.trainer.hooks.PeriodClock`, so they work on any torchrl ``Trainer`` that has one.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from typing import Any, Literal

import torch
from torch import nn
from torchrl.trainers import Trainer, TrainerHookBase

from llirl.collectors.episodes import EpisodeCollector
from llirl.errors import NumericalError
from llirl.methods.library import PolicyLibrary
from llirl.mixture.mixture import EnvModelMixture, InferenceResult
from llirl.mixture.models import build_windows
from llirl.trainer.hooks import PeriodClock
from llirl.trainer.state import LifelongState

NewPolicyInit = Literal["from_best", "from_last", "random"]
NEW_POLICY_INITS: tuple[str, ...] = ("from_best", "from_last", "random")


class ClusterInferenceHook(TrainerHookBase):
    """Period start: explore, infer the cluster, start from that cluster's policy.

    Args:
        mixture: the environment-model mixture.
        library: the policy library (one entry per cluster).
        actor: the live policy the learner trains; it must support ``load_state_dict`` and,
            for ``new_policy_init="random"``, ``reset_parameters(generator)``.
        explorer: a collector running the uniform exploration policy on the same environment.

    Keyword Args:
        model: the environment-model form, ``"g1"``, ``"g2"`` or ``"g3"``.
        window: ``h``, steps per model sample. Defaults to ``4``.
        explore_batches: exploration batches (of ``m`` episodes) per period. Defaults to ``1``.
        new_policy_init: the policy of a new cluster (with the optimiser state it was trained
            with, when copied): a copy of the old cluster with the highest
            posterior (``"from_best"``), of the policy trained last (``"from_last"``), or fresh
            weights (``"random"``). Defaults to ``"from_best"``.
        optimizer: the learner's optimiser, whose state follows the policies (see
            :class:`PolicyLibrary`).
        state: the run's state, whose ``env_steps`` the exploration steps are added to.
        generator: the generator of fresh policy weights.
        on_result: called with ``(period, result, record)`` after each inference.
    """

    def __init__(
        self,
        mixture: EnvModelMixture,
        library: PolicyLibrary,
        actor: nn.Module,
        explorer: EpisodeCollector,
        *,
        model: str,
        window: int = 4,
        explore_batches: int = 1,
        new_policy_init: NewPolicyInit = "from_best",
        optimizer: torch.optim.Optimizer | None = None,
        state: LifelongState | None = None,
        generator: torch.Generator | None = None,
        on_result: Callable[[int, InferenceResult, dict[str, Any]], None] | None = None,
    ) -> None:
        if new_policy_init not in NEW_POLICY_INITS:
            raise ValueError(
                f"new_policy_init must be one of {NEW_POLICY_INITS}, got {new_policy_init!r}"
            )
        if explore_batches < 1:
            raise ValueError(f"explore_batches must be >= 1, got {explore_batches}")
        self.mixture, self.library, self.actor, self.explorer = mixture, library, actor, explorer
        self.model, self.window, self.explore_batches = model, int(window), int(explore_batches)
        self.new_policy_init = new_policy_init
        self.optimizer, self.state, self.generator = optimizer, state, generator
        self.on_result = on_result
        self.assignments: list[int] = []

    def register(self, trainer: Trainer, name: str = "cluster_inference") -> None:
        trainer.register_module(name, self)
        PeriodClock.of(trainer).add_listener(self)

    def explore(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
        """Runs the exploration batches; returns ``(X, Y, episode ids, env steps)``."""
        xs, ys, eps, steps = [], [], [], 0
        for b in range(self.explore_batches):
            batch = self.explorer.rollout()
            steps += int(batch.get(("collector", "mask")).sum())
            x, y, ep = build_windows(batch, self.model, self.window)
            xs.append(x)
            ys.append(y)
            eps.append(ep + b * batch.shape[0])
        return torch.cat(xs), torch.cat(ys), torch.cat(eps), steps

    def _new_policy(
        self, result: InferenceResult
    ) -> tuple[dict[str, torch.Tensor], dict[str, Any] | None]:
        """A new cluster's policy and the optimiser state its learner continues from.

        A copied policy brings its optimiser state along (Adam's moments, for PPO), so the new
        cluster's learner continues exactly as the source's would; fresh weights start fresh.
        """
        if not len(self.library) or self.new_policy_init == "from_last":
            live = None if self.optimizer is None else self.optimizer.state_dict()
            return self.actor.state_dict(), live
        if self.new_policy_init == "from_best":
            # in log space: the old clusters' posteriors may all underflow next to the new one's
            best = int(torch.tensor(result.initial_log_posterior[: len(self.library)]).argmax())
            return self.library.policies[best], self.library.optimizer_states[best]
        fresh = copy.deepcopy(self.actor)
        reset: Callable[[torch.Generator | None], None] = fresh.reset_parameters  # type: ignore[assignment]
        reset(self.generator)
        return fresh.state_dict(), None

    def on_period_start(self, period: int) -> None:
        start = time.perf_counter()
        x, y, episodes, steps = self.explore()
        try:
            result = self.mixture.infer(x, y, episodes)
        except NumericalError as exc:
            raise NumericalError(exc.quantity, period + 1) from exc
        while len(self.library) < self.mixture.num_clusters:
            self.library.add(*self._new_policy(result))
        self.library.load(result.cluster, self.actor, self.optimizer)
        self.assignments.append(result.cluster)
        if self.state is not None:
            self.state.env_steps += steps
        record = {
            "period": period + 1,
            "cluster": result.cluster + 1,
            "num_clusters": result.num_clusters,
            "expanded": result.expanded,
            "log_prior": result.log_prior,
            "log_likelihood": result.log_likelihood,
            "initial_log_posterior": result.initial_log_posterior,
            "initial_posterior": result.initial_posterior,
            "posterior": result.posterior,
            "updated_log_likelihood": result.updated_log_likelihood,
            "em_steps": result.em_steps,
            "num_samples": result.num_samples,
            "explore_steps": steps,
            "inference_s": round(time.perf_counter() - start, 4),
        }
        if self.on_result is not None:
            self.on_result(period, result, record)

    def on_period_end(self, period: int) -> None:
        return None

    def state_dict(self) -> dict[str, Any]:
        return {
            "assignments": list(self.assignments),
            "generator": None if self.generator is None else self.generator.get_state(),
            "explorer": self.explorer.state_dict(),
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.assignments = list(state_dict["assignments"])
        if self.generator is not None and state_dict.get("generator") is not None:
            self.generator.set_state(state_dict["generator"])
        self.explorer.load_state_dict(state_dict["explorer"])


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
