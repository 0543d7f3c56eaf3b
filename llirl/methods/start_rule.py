"""Which policy a period starts from: LLIRL's start rule, one object with one tie rule.

At a period's start LLIRL (``start: compare``) runs one batch of ``m`` episodes with each
candidate policy on the new environment and compares their returns:

- ``"last"``: the policy trained last, which CA would carry on with;
- ``"cluster"``: the inferred cluster's own policy;
- ``"graft"``: the cluster's policy with some entries (by default its output layer on the trunk
  trained last) taken from the last one, when a graft is configured.

The candidates' batches share their random numbers (the same action noise and initial states,
see :class:`~llirl.methods.llirl_hooks.PolicyComparison`), so the difference of two candidates'
returns, episode by episode, shows the difference the policies make with much less of the
noise of one batch. The running policy goes on unless a candidate is clearly better: its mean
return higher by more than ``margin`` standard errors of that paired difference. The one tie
rule: in doubt the policy that is running goes on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import torch

#: The start candidates, in the order their batches are drawn.
StartChoice = Literal["cluster", "last", "graft"]
START_CANDIDATES: tuple[StartChoice, ...] = ("cluster", "last", "graft")


def paired_lead(a: torch.Tensor, b: torch.Tensor) -> tuple[float, float]:
    """``(mean of a - b, its standard error)`` over paired episodes (``[m]`` returns each, the
    same random numbers row by row); the error is 0 for one episode."""
    if a.shape != b.shape or a.dim() != 1 or not a.numel():
        raise ValueError(
            f"paired returns need two [m] tensors of one size, got {list(a.shape)} and "
            f"{list(b.shape)}"
        )
    diff = a.double() - b.double()
    se = float(diff.std() / math.sqrt(diff.numel())) if diff.numel() > 1 else 0.0
    return float(diff.mean()), se


@dataclass(frozen=True)
class StartRule:
    """The start of a period from the candidates' episode returns.

    The running policy (``"last"``) goes on unless the graft beats it clearly; the cluster's own
    policy, whose trunk has missed the periods since it was stored (and which on a new cluster
    is only a copy of another environment's), then has to beat clearly whichever of the two
    is kept.

    Args:
        margin: "clearly better" is higher by more than this many standard errors of the paired
            difference. Defaults to ``1.0``; ``0`` takes any strictly higher mean.
    """

    margin: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"margin must be finite and >= 0, got {self.margin}")

    def better(self, a: torch.Tensor, b: torch.Tensor) -> bool:
        """Whether returns ``a`` beat the paired ``b`` clearly (strictly, beyond the margin)."""
        lead, se = paired_lead(a, b)
        return lead > self.margin * se

    def choose(self, returns: Mapping[str, torch.Tensor]) -> StartChoice:
        """The start among the candidates' paired returns; ``returns`` holds ``"last"`` and any
        of ``"cluster"`` and ``"graft"`` (a candidate equal to the running policy is left out:
        it is the last policy)."""
        if "last" not in returns or set(returns) - set(START_CANDIDATES):
            raise ValueError(
                f"returns must hold 'last' and any of {START_CANDIDATES}, got {sorted(returns)}"
            )
        keep: StartChoice = "last"
        graft = returns.get("graft")
        if graft is not None and self.better(graft, returns["last"]):
            keep = "graft"
        own = returns.get("cluster")
        if own is not None and self.better(own, returns[keep]):
            return "cluster"
        return keep


__all__ = ["START_CANDIDATES", "StartChoice", "StartRule", "paired_lead"]
