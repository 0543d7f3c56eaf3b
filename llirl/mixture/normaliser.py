"""Input and target scales of the environment models, fixed from the first data they see.

The mixture's models read normalised inputs and predict normalised targets, so that one learning
rate, one noise floor and one set of defaults serve rewards of size 1 and velocities of size 10,
and a user's environment whose units nobody chose for a neural network. The statistics are taken
from the first period's data and then frozen: a scale that kept moving would shift every trained
model's predictions by the same amount it moved, and the models judged on the next period would
look worse than they are. Every model shares the one normaliser, so the change of variables adds
the same constant to every model's log-likelihood and leaves the posterior unchanged.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

#: A dimension whose spread in the first data is below this keeps unit scale (it is constant).
MIN_STD = 1e-8


class Normaliser(nn.Module):
    """Per-dimension ``(v - mean) / std`` with statistics frozen after the first :meth:`fit`.

    Args:
        dim: the width of the vectors.
        enabled: ``False`` makes it the identity (the paper's raw units).
    """

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, dim: int, *, enabled: bool = True) -> None:
        super().__init__()
        self.enabled = bool(enabled)
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))
        self.fitted = False

    def fit(self, values: torch.Tensor) -> None:
        """Takes the statistics of ``values`` ``[N, dim]`` if none were taken yet."""
        if self.fitted or not self.enabled or values.shape[0] == 0:
            return
        v = values.detach().to(torch.float64)
        std = v.std(0, correction=0) if v.shape[0] > 1 else torch.zeros(v.shape[-1])
        std = torch.where(std > MIN_STD, std, torch.ones_like(std))
        self.mean = v.mean(0).to(self.mean)
        self.std = std.to(self.std)
        self.fitted = True

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return values
        return (values - self.mean) / self.std

    def get_extra_state(self) -> dict[str, Any]:
        return {"fitted": self.fitted}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.fitted = bool(state["fitted"])
