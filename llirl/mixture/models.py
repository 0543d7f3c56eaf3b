"""The MLP environment model (the paper's ``g``, 2 x 200 ReLU), the ``mlp`` family's network.

The windowed data it is fitted on, and the model forms (``g1``, ``g2``, ``g3``, ``gr``), are
:mod:`llirl.mixture.windows`'s.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from llirl.policies.gaussian import mlp


class EnvModel(nn.Module):
    """An MLP environment model ``g(x)``; 2 x 200 ReLU by default, as in the paper.

    Args:
        in_dim: input width, ``h * (obs_dim + act_dim)``.
        out_dim: output width, ``h * output_dim(kind)``.

    Keyword Args:
        hidden: hidden layer sizes. Defaults to ``(200, 200)``.
        generator: the generator of the initial weights (Xavier-uniform, zero biases).
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        *,
        hidden: Sequence[int] = (200, 200),
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.in_dim, self.out_dim, self.hidden = int(in_dim), int(out_dim), tuple(hidden)
        self.net = mlp(self.in_dim, self.out_dim, self.hidden, generator=generator)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)
