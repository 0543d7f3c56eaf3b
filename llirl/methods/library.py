"""The policy library of LLIRL: one policy, and optionally its optimiser state, per cluster."""

from __future__ import annotations

import copy
from typing import Any

import torch
from torch import nn


def _clone(state: dict[str, Any]) -> dict[str, Any]:
    return {k: v.detach().clone() if isinstance(v, torch.Tensor) else copy.deepcopy(v)
            for k, v in state.items()}  # fmt: skip


class PolicyLibrary:
    """Stores ``theta_l`` for every cluster ``l`` and swaps them in and out of the live actor.

    The actor that the learner trains is one module; at a period's start the library loads the
    chosen cluster's weights into it (:meth:`load`), and at the period's end it copies them back
    (:meth:`store`). :attr:`active` is the cluster whose policy is in the actor.

    Args:
        keep_optimizer_state: store the optimiser's state with each policy and restore it with
            the policy; otherwise the optimiser state is cleared at every load. Defaults to
            ``True``.
    """

    def __init__(self, *, keep_optimizer_state: bool = True) -> None:
        self.keep_optimizer_state = bool(keep_optimizer_state)
        self.policies: list[dict[str, torch.Tensor]] = []
        self.optimizer_states: list[dict[str, Any] | None] = []
        self.active: int | None = None

    def __len__(self) -> int:
        return len(self.policies)

    def add(
        self,
        policy_state: dict[str, torch.Tensor],
        optimizer_state: dict[str, Any] | None = None,
    ) -> int:
        """Adds a cluster's policy and the optimiser state it starts with (``None``: fresh);
        returns its index."""
        self.policies.append(_clone(policy_state))
        keep = self.keep_optimizer_state and optimizer_state is not None
        self.optimizer_states.append(copy.deepcopy(optimizer_state) if keep else None)
        return len(self.policies) - 1

    def load(self, cluster: int, actor: nn.Module, optimizer: torch.optim.Optimizer | None) -> None:
        """Puts cluster ``cluster``'s policy (and optimiser state) into the live actor."""
        actor.load_state_dict(self.policies[cluster])
        if optimizer is not None:
            saved = self.optimizer_states[cluster] if self.keep_optimizer_state else None
            if saved is not None:
                optimizer.load_state_dict(saved)
            else:
                optimizer.state.clear()
        self.active = cluster

    def store(self, actor: nn.Module, optimizer: torch.optim.Optimizer | None) -> None:
        """Writes the live actor (and optimiser state) back to the active cluster."""
        if self.active is None:
            raise RuntimeError("no active cluster: load one before storing")
        self.policies[self.active] = _clone(actor.state_dict())
        if optimizer is not None and self.keep_optimizer_state:
            self.optimizer_states[self.active] = copy.deepcopy(optimizer.state_dict())

    def state_dict(self) -> dict[str, Any]:
        return {
            "policies": [_clone(p) for p in self.policies],
            "optimizer_states": copy.deepcopy(self.optimizer_states),
            "active": self.active,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policies = [_clone(p) for p in state["policies"]]
        self.optimizer_states = copy.deepcopy(state["optimizer_states"])
        self.active = state["active"]
