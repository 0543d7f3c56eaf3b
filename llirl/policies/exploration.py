"""The behaviour policy of LLIRL's period-start exploration.

The paper explores every new environment with a uniform policy. That sees the reward and the
dynamics everywhere a little, and on tasks that differ only where the agent actually goes (a
puddle across the path to the goal) it sees almost nothing that tells them apart. Exploring with
the policy trained last sees exactly the places that matter for the agent, and a mix sees both.
But the policy trained last changes from period to period, and data gathered by a different
behaviour looks like a different environment. The frozen explorer keeps one behaviour for the
whole run: the policy as the first period left it (heading where that task's reward was), a
snapshot that never trains again, so that what differs between periods' data is the task.
An environment that knows where its tasks differ can name its own explorer instead
(``explore="env"``: its ``exploration_policy(generator)``, for navigation a
:class:`~llirl.policies.waypoints.WaypointExplorer` over the task region), the same in every
period.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from llirl.choices import EXPLORE_MODES, ExploreMode
from llirl.policies.gaussian import UniformPolicy


@contextmanager
def sampling_from(actor: Any, generator: torch.Generator | None) -> Iterator[None]:
    """Lets ``actor`` draw its noise from ``generator`` for a while, so that exploring does not
    move the random stream the learner's own rollouts draw from."""
    if generator is None or not hasattr(actor, "generator"):
        yield
        return
    own = actor.generator
    setattr(actor, "generator", generator)  # noqa: B010  (a module attribute, not a submodule)
    try:
        yield
    finally:
        setattr(actor, "generator", own)  # noqa: B010


class ExplorationPolicy(TensorDictModuleBase):
    """Uniform actions, the live actor's actions, or uniform on the first half of the rows and
    the actor's on the rest.

    Args:
        uniform: the uniform policy (it has its own generator).
        actor: the live policy, as the learner left it at the end of the last period; it needs
            a ``sample(observation) -> (action, log_prob)`` method.

    Keyword Args:
        mode: ``"uniform"`` (the paper), ``"policy"``, ``"mixed"``, ``"frozen"`` (uniform until
            :meth:`freeze`, then a fixed snapshot of the actor) or ``"env"`` (``own``).
            Defaults to ``"uniform"``.
        own: the environment's own explorer (``mode="env"``), a policy with a
            ``sample(observation)`` method (and ``begin_rollout(rows, device)`` if it keeps
            state across steps).
        generator: the generator the actor (or its snapshot) samples from while exploring.
    """

    def __init__(
        self,
        uniform: UniformPolicy,
        actor: Any,
        *,
        mode: ExploreMode = "uniform",
        generator: torch.Generator | None = None,
        own: Any = None,
    ) -> None:
        super().__init__()
        if mode not in EXPLORE_MODES:
            raise ValueError(f"explore must be one of {EXPLORE_MODES}, got {mode!r}")
        if mode == "env" and not callable(getattr(own, "sample", None)):
            raise TypeError("explore='env' needs the env's own explorer (own=) with sample()")
        if mode not in ("uniform", "env") and not callable(getattr(actor, "sample", None)):
            raise TypeError(f"explore={mode!r} needs an actor with a sample(observation) method")
        self.uniform, self.mode, self.generator = uniform, mode, generator
        self.own = own
        object.__setattr__(self, "actor", actor)  # not a child: the learner owns its weights
        object.__setattr__(self, "snapshot", None)  # the frozen explorer, once taken
        self.in_keys, self.out_keys = list(uniform.in_keys), list(uniform.out_keys)

    @property
    def awaits_freeze(self) -> bool:
        """Whether this is a frozen explorer that has not taken its snapshot yet."""
        return self.mode == "frozen" and self.snapshot is None

    def freeze(self, weights: dict[str, torch.Tensor] | None = None) -> None:
        """Takes the snapshot: a copy of the actor with its current weights (or ``weights``, a
        ``state_dict`` of it, when restoring a run), kept apart from the learner for good."""
        snapshot = copy.deepcopy(self.actor)
        if weights is not None:
            snapshot.load_state_dict(weights)
        snapshot.requires_grad_(False)
        object.__setattr__(self, "snapshot", snapshot)

    def snapshot_state(self) -> dict[str, torch.Tensor] | None:
        """The snapshot's weights (for a checkpoint), ``None`` before :meth:`freeze`."""
        return None if self.snapshot is None else dict(self.snapshot.state_dict())

    def begin_rollout(self, rows: int, device: torch.device | str = "cpu") -> None:
        """Passes the start of a batch on to the env's own explorer (``mode="env"``)."""
        begin = getattr(self.own, "begin_rollout", None)
        if self.mode == "env" and callable(begin):
            begin(rows, device)

    @torch.no_grad()
    def sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.mode == "env":
            return self.own.sample(observation)
        if self.mode == "uniform" or self.awaits_freeze:
            return self.uniform.sample(observation)
        actor = self.actor if self.snapshot is None else self.snapshot
        with sampling_from(actor, self.generator):
            action, log_prob = actor.sample(observation)
        if self.mode == "mixed":
            rows = observation.shape[0] // 2
            u_action, u_log_prob = self.uniform.sample(observation[:rows])
            action = torch.cat([u_action.to(action), action[rows:]])
            log_prob = torch.cat([u_log_prob.to(log_prob), log_prob[rows:]])
        return action, log_prob

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action, log_prob = self.sample(tensordict.get(self.in_keys[0]))
        tensordict.set(self.out_keys[0], action)
        tensordict.set(self.out_keys[1], log_prob)
        return tensordict
