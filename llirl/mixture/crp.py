"""The Chinese-restaurant-process prior over environment clusters (paper, eqs. 13-14).

At period ``t`` (1-based) with ``L`` clusters, the prior of cluster ``l <= L`` is
``n_l / (t - 1 + zeta)`` and that of a new cluster ``L + 1`` is ``zeta / (t - 1 + zeta)``, where
``n_l`` is the sum of the posteriors of cluster ``l`` over the past periods (eq. 14; or the number
of periods assigned to it, with hard counts). The first period always opens cluster 1.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

from llirl.choices import check_settings


class CRPPrior(nn.Module):
    """CRP prior with soft (posterior-sum) or hard (assignment-count) table sizes.

    Args:
        zeta: the concentration, ``>= 0``; ``0`` never opens a second cluster and ``inf``
            opens one every period (the two limits of the paper's Remark 1).

    Keyword Args:
        hard_counts: count each period once for its chosen cluster instead of adding its
            posterior. Defaults to ``False`` (eq. 14).

    Examples:
        >>> crp = CRPPrior(zeta=1.0)
        >>> crp.observe(torch.tensor([1.0]))          # period 1 opens cluster 1
        >>> crp.log_prior().exp().tolist()            # period 2: [1/2, 1/2]
        [0.5, 0.5]
    """

    counts: torch.Tensor

    def __init__(self, zeta: float = 1.0, *, hard_counts: bool = False) -> None:
        super().__init__()
        check_settings(zeta=zeta)  # also refuses NaN
        self.zeta = float(zeta)
        self.hard_counts = bool(hard_counts)
        self.register_buffer("counts", torch.zeros(0, dtype=torch.float64))
        self.periods_seen = 0

    @property
    def num_clusters(self) -> int:
        return int(self.counts.numel())

    def log_prior(self) -> torch.Tensor:
        """Log-prior over the ``L`` clusters and a new one, ``[L + 1]`` (float64).

        Before the first period there is no cluster and the new one has probability 1.
        """
        if self.periods_seen == 0:
            return torch.zeros(1, dtype=torch.float64)
        if math.isinf(self.zeta):
            old = torch.full((self.num_clusters,), -math.inf, dtype=torch.float64)
            return torch.cat([old, torch.zeros(1, dtype=torch.float64)])
        total = self.periods_seen + self.zeta
        new = torch.tensor([self.zeta], dtype=torch.float64)
        # log(0) = -inf: an empty cluster, or zeta = 0, has no prior mass.
        return torch.log(torch.cat([self.counts, new]) / total)

    def observe(self, posterior: torch.Tensor) -> None:
        """Adds one period's posterior, over ``L`` clusters (or ``L + 1`` after an expansion)."""
        posterior = torch.as_tensor(posterior, dtype=torch.float64).flatten()
        if posterior.numel() not in (self.num_clusters, self.num_clusters + 1):
            raise ValueError(
                f"posterior over {posterior.numel()} clusters, the prior has {self.num_clusters}"
            )
        if not bool(torch.isfinite(posterior).all()) or bool((posterior < 0).any()):
            raise ValueError(f"posterior must be finite and non-negative, got {posterior.tolist()}")
        if self.hard_counts:
            hard = torch.zeros_like(posterior)
            hard[int(posterior.argmax())] = 1.0
            posterior = hard
        else:
            posterior = posterior / posterior.sum()
        if posterior.numel() > self.num_clusters:
            self.counts = torch.cat([self.counts, torch.zeros(1, dtype=torch.float64)])
        self.counts = self.counts + posterior
        self.periods_seen += 1

    def get_extra_state(self) -> dict[str, Any]:
        return {"periods_seen": self.periods_seen}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.periods_seen = int(state["periods_seen"])

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        key = prefix + "counts"
        if key in state_dict:  # the number of clusters may differ from this instance's
            self.counts = state_dict[key].clone()
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
