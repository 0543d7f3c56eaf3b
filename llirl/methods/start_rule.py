"""Which policy a period starts from: LLIRL's start rule, one object with one tie rule.

At a period's start LLIRL (``start: compare``) runs one batch of ``m`` episodes with each
candidate policy on the new environment and compares their mean returns:

- ``"last"``: the policy trained last, which CA would carry on with;
- ``"cluster"``: the inferred cluster's own policy;
- ``"graft"``: the cluster's policy with some entries (by default its output layer on the trunk
  trained last) taken from the last one, when a graft is configured.

One batch's return is noisy, so a candidate that would change the course of training must be
clearly better: "clearly" is higher by more than ``margin`` combined standard errors. The one tie
rule: in doubt (equal returns, or a lead inside the margin where a margin applies) the policy
that is running goes on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

#: The start candidates, in the order their batches are drawn.
StartChoice = Literal["cluster", "last", "graft"]
START_CANDIDATES: tuple[StartChoice, ...] = ("cluster", "last", "graft")
#: One candidate's score: ``(mean return, standard error)`` of its batch.
Score = tuple[float, float]


@dataclass(frozen=True)
class StartRule:
    """The start of a period from the candidates' scores.

    Without a graft: a revisited cluster starts from the better of its policy and the last one;
    a new cluster's own policy is only a copy of another environment's, so it is taken only when
    it is clearly better.

    With a graft, the last policy and the graft both carry on the trunk that has learned in every
    period, and one batch does not show what that trunk is worth to the rest of the period: the
    better of the two goes on (on a new cluster, the graft only when clearly better), and the
    cluster's own policy, which would set the trunk back, only when it is clearly better than
    that one.

    Args:
        margin: "clearly better" is higher by more than this many combined standard errors,
            ``sqrt(se_a^2 + se_b^2)``. Defaults to ``1.0``.
    """

    margin: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"margin must be finite and >= 0, got {self.margin}")

    def better(self, a: Score, b: Score, *, clearly: bool) -> bool:
        """Whether ``a`` beats ``b``: higher (strictly), by more than the margin if ``clearly``."""
        lead = self.margin * math.hypot(a[1], b[1]) if clearly else 0.0
        return a[0] > b[0] + lead

    def choose(self, scores: dict[str, Score], *, expanded: bool) -> StartChoice:
        """The start among the scored candidates; ``scores`` holds ``"last"`` and any of
        ``"cluster"`` and ``"graft"`` (a candidate equal to the running policy is left out: it
        is the last policy)."""
        if "last" not in scores or set(scores) - set(START_CANDIDATES):
            raise ValueError(f"scores must hold 'last' and any of {START_CANDIDATES}, got {scores}")
        keep: StartChoice = "last"
        graft = scores.get("graft")
        if graft is not None and self.better(graft, scores["last"], clearly=expanded):
            keep = "graft"
        own = scores.get("cluster")
        if own is None:
            return keep
        clearly = expanded or graft is not None
        return "cluster" if self.better(own, scores[keep], clearly=clearly) else keep


__all__ = ["START_CANDIDATES", "Score", "StartChoice", "StartRule"]
