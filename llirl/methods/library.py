"""The policy library of LLIRL: one policy, and optionally its optimiser state, per cluster."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn


def _clone(state: dict[str, Any]) -> dict[str, Any]:
    return {k: v.detach().clone() if isinstance(v, torch.Tensor) else copy.deepcopy(v)
            for k, v in state.items()}  # fmt: skip


#: The optimiser's state of each of a module's parameters, in ``module.parameters()`` order
#: (``None`` where it has none yet): a module's share of an optimiser that may hold others too.
OptimizerShare = list[dict[str, Any] | None]


def _parameters_in(module: nn.Module, optimizer: torch.optim.Optimizer) -> list[nn.Parameter]:
    """``module``'s parameters, checked to be trained by ``optimizer``."""
    trained = {id(p) for group in optimizer.param_groups for p in group["params"]}
    params = list(module.parameters())
    missing = [name for name, p in module.named_parameters() if id(p) not in trained]
    if missing:
        raise ValueError(
            f"the optimiser does not train the library's module parameters {missing}: build "
            "it over (at least) the module the library swaps"
        )
    return params


def _under(name: str, prefix: str) -> bool:
    """Whether ``state_dict`` entry ``name`` is ``prefix`` or lies in the module ``prefix``."""
    return name == prefix or name.startswith(prefix + ".")


def as_names(value: Sequence[str], setting: str) -> list[str]:
    """``value`` as a list of entry names; a lone string (which would iterate as characters) is
    refused naming ``setting``."""
    if isinstance(value, str):
        raise TypeError(f"{setting} must be a list of names, got the string {value!r}")
    return [str(name) for name in value]


def check_entries(names: Sequence[str], module: nn.Module | dict[str, Any], setting: str) -> None:
    """Refuses ``names`` (entries or module prefixes) that match nothing in ``module``'s
    ``state_dict`` (or in a ``state_dict`` given as it is), naming ``setting`` and listing the
    entries it has: the one check behind the method's settings and the library's ``shared``."""
    entries = list(module.state_dict() if isinstance(module, nn.Module) else module)
    unknown = [p for p in names if not any(_under(n, p) for n in entries)]
    if unknown:
        raise ValueError(
            f"{setting}: {unknown} match no entry of the policy's state_dict; it has {entries}; "
            "name entries of that list or the modules they lie in (their common prefixes)"
        )


def _copy_state(state: dict[str, Any] | None) -> dict[str, Any] | None:
    return None if state is None else _clone(state)


class PolicyLibrary:
    """Stores ``theta_l`` for every cluster ``l`` and swaps them in and out of the live actor.

    The actor that the learner trains is one module; at a period's start the library loads the
    chosen cluster's weights into it (:meth:`load`), and at the period's end it copies them back
    (:meth:`store`). :attr:`active` is the cluster whose policy is in the actor.

    The module swapped is whatever is passed as ``actor``: the policy alone, or several modules
    (``nn.ModuleList([actor, critic])``) that should follow the clusters together. Only that
    module's share of the optimiser's state moves with it: an optimiser that also trains a
    critic the library does not swap keeps the critic's state (Adam's moments and step count)
    exactly as the learner left it.

    Parameters named in ``shared`` are not swapped: one copy of them lives in the actor and
    goes on learning in every period, whichever cluster is active (a trunk shared by per-cluster
    heads, or one exploration noise for the whole library), together with its optimiser state.
    The rest of each policy is the cluster's own. A ``shared`` name that matches no entry of
    the actor is refused, listing the actor's entries, when the library first meets the actor:
    in :meth:`add`, :meth:`load`, :meth:`policy` or :meth:`store`, or when a
    :class:`~llirl.methods.ClusterInferenceHook` is built with both (as the method refuses it
    in ``setup``).

    Args:
        keep_optimizer_state: store the optimiser's state with each policy and restore it with
            the policy; otherwise the policy's optimiser state is cleared at every load.
            Defaults to ``True``.
        shared: parameter names (``"log_std"``) or module prefixes (``"mean_net.0"``) of the
            actor's ``state_dict`` that all clusters share. Defaults to none (the paper).
    """

    def __init__(self, *, keep_optimizer_state: bool = True, shared: Sequence[str] = ()) -> None:
        self.keep_optimizer_state = bool(keep_optimizer_state)
        self.shared = tuple(as_names(shared, "shared"))
        self.policies: list[dict[str, torch.Tensor]] = []
        self.optimizer_states: list[OptimizerShare | None] = []
        self.active: int | None = None
        #: ``id`` of the module ``shared`` was last checked against (see :meth:`_meet`).
        self._met: int | None = None

    def __len__(self) -> int:
        return len(self.policies)

    def is_shared(self, name: str, keep: Sequence[str] = ()) -> bool:
        """Whether the ``state_dict`` entry ``name`` belongs to the shared part (or to ``keep``,
        entries kept live for one load)."""
        return any(_under(name, p) for p in (*self.shared, *keep))

    def check_shared(self, actor: nn.Module) -> None:
        """Refuses ``shared`` names that match nothing in ``actor``, listing what it has."""
        check_entries(self.shared, actor, "shared")

    def _meet(self, actor: nn.Module) -> None:
        """Checks ``shared`` against ``actor`` the first time the library handles it: a name the
        actor lacks would otherwise share nothing, silently, and every cluster would swap the
        entry the user meant to keep live."""
        if self.shared and self._met != id(actor):
            self.check_shared(actor)
            self._met = id(actor)

    def policy(
        self, cluster: int, actor: nn.Module, keep: Sequence[str] = ()
    ) -> dict[str, torch.Tensor]:
        """Cluster ``cluster``'s policy as :meth:`load` puts it into ``actor``: its own weights,
        and the shared ones (and those in ``keep``) as the actor holds them now."""
        self._meet(actor)
        stored = self.policies[cluster]
        if not (self.shared or keep):
            return stored
        live = actor.state_dict()
        return {k: live[k] if self.is_shared(k, keep) else v for k, v in stored.items()}

    @staticmethod
    def share(actor: nn.Module, optimizer: torch.optim.Optimizer) -> OptimizerShare:
        """A copy of ``actor``'s share of ``optimizer``'s state (see :data:`OptimizerShare`)."""
        return [_copy_state(optimizer.state.get(p)) for p in _parameters_in(actor, optimizer)]

    def add(
        self,
        policy_state: dict[str, torch.Tensor],
        optimizer_state: OptimizerShare | None = None,
    ) -> int:
        """Adds a cluster's policy and the optimiser share it starts with (``None``: fresh, see
        :meth:`share`); returns its index."""
        if optimizer_state is not None and not isinstance(optimizer_state, list):
            raise TypeError(
                "optimizer_state is a module's share of the optimiser state "
                "(PolicyLibrary.share(actor, optimizer)), not an optimiser state_dict"
            )
        if not self.policies:  # the first policy: the actor's entries, before any load
            check_entries(self.shared, policy_state, "shared")
        self.policies.append(_clone(policy_state))
        keep = self.keep_optimizer_state and optimizer_state is not None
        self.optimizer_states.append(
            [_copy_state(s) for s in optimizer_state] if keep and optimizer_state else None
        )
        return len(self.policies) - 1

    def load(
        self,
        cluster: int,
        actor: nn.Module,
        optimizer: torch.optim.Optimizer | None,
        keep: Sequence[str] = (),
    ) -> None:
        """Puts cluster ``cluster``'s policy (and its optimiser share) into the live actor; the
        shared parameters, and those named in ``keep`` for this load, stay as they are, with
        their optimiser state."""
        actor.load_state_dict(self.policy(cluster, actor, keep))
        if optimizer is not None:
            params = _parameters_in(actor, optimizer)
            names = [name for name, _ in actor.named_parameters()]
            saved = self.optimizer_states[cluster] if self.keep_optimizer_state else None
            states = saved if saved is not None else [None] * len(params)
            if len(states) != len(params):
                raise ValueError(
                    f"cluster {cluster}'s optimiser share has {len(states)} parameters, the "
                    f"module {len(params)}"
                )
            for name, param, state in zip(names, params, states, strict=True):
                if self.is_shared(name, keep):
                    continue
                if state is None:
                    optimizer.state.pop(param, None)
                else:
                    optimizer.state[param] = _clone(state)
        self.active = cluster

    def store(self, actor: nn.Module, optimizer: torch.optim.Optimizer | None) -> None:
        """Writes the live actor (and its optimiser share) back to the active cluster."""
        if self.active is None:
            raise RuntimeError("no active cluster: load one before storing")
        self._meet(actor)
        self.policies[self.active] = _clone(actor.state_dict())
        if optimizer is not None and self.keep_optimizer_state:
            self.optimizer_states[self.active] = self.share(actor, optimizer)

    def state_dict(self) -> dict[str, Any]:
        # the stored tensors themselves, as a module's state_dict gives its own: the library
        # replaces a cluster's entries (store, add) and never writes into them, so a checkpoint
        # of a library of L clusters copies nothing (it cloned every policy and deep-copied
        # every optimiser share each period: time and memory growing with L)
        return {
            "policies": [dict(p) for p in self.policies],
            "optimizer_states": [None if s is None else list(s) for s in self.optimizer_states],
            "active": self.active,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policies = [_clone(p) for p in state["policies"]]
        self.optimizer_states = copy.deepcopy(state["optimizer_states"])
        self.active = state["active"]
