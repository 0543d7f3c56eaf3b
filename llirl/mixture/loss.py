"""The M-step objective of the mixture as a torchrl ``LossModule``.

``loss_nll = sum_l w_l * mean_i -log N(y_i; g_l(x_i), sigma^2 I)``: the posterior-weighted
negative log-likelihood of eq. 18, per sample so that the step size does not depend on how many
windows a period yields. Being a ``LossModule``, it trains through the same loss and optimiser
machinery as the policy losses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.objectives import LossModule


class MixtureMStepLoss(LossModule):
    """Posterior-weighted Gaussian NLL of a list of environment models.

    Args:
        models: the mixture's models (an ``nn.ModuleList``; it may grow after construction).

    Keyword Args:
        sigma: the likelihood's constant standard deviation. Defaults to ``0.25``.

    The input tensordict holds ``"x"`` ``[N, in_dim]``, ``"y"`` ``[N, out_dim]`` and
    ``"weight"`` ``[L]``; models with weight 0 are not evaluated.
    """

    @dataclass
    class _AcceptedKeys:
        x: NestedKey = "x"
        y: NestedKey = "y"
        weight: NestedKey = "weight"

    default_keys = _AcceptedKeys
    models: nn.ModuleList

    def __init__(self, models: nn.ModuleList, *, sigma: float = 0.25) -> None:
        super().__init__()
        if not sigma > 0:
            raise ValueError(f"sigma must be > 0, got {sigma}")
        self.models = models
        self.sigma = float(sigma)

    @property
    def in_keys(self) -> list[NestedKey]:
        keys = self.tensor_keys
        return [keys.x, keys.y, keys.weight]

    @property
    def out_keys(self) -> list[NestedKey]:
        return ["loss_nll"]

    def sample_log_likelihood(
        self, model: nn.Module, x: torch.Tensor, y: torch.Tensor
    ) -> torch.Tensor:
        """``log N(y_i; g(x_i), sigma^2 I)`` for every sample, ``[N]``."""
        err = (model(x) - y).pow(2).sum(-1)
        dim = y.shape[-1]
        return -err / (2 * self.sigma**2) - 0.5 * dim * math.log(2 * math.pi * self.sigma**2)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        x, y = tensordict.get(keys.x), tensordict.get(keys.y)
        weight = tensordict.get(keys.weight)
        total = x.new_zeros(())
        for i, model in enumerate(self.models):
            w = float(weight[i])
            if w > 0:
                total = total - w * self.sample_log_likelihood(model, x, y).mean()
        return TensorDict({"loss_nll": total}, batch_size=[])
