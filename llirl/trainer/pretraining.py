"""A plain policy-gradient loop for pre-training universal policies outside the lifelong loop."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from tensordict import TensorDictBase

from llirl.collectors.episodes import EpisodeCollector
from llirl.errors import NumericalError


def train_policy(
    collector: EpisodeCollector,
    loss_module: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    iterations: int,
    *,
    max_grad_norm: float | None = None,
    advantage: Callable[[TensorDictBase], TensorDictBase] | None = None,
    epochs: int = 1,
) -> int:
    """Runs ``iterations`` collect-and-update steps; returns the environment steps taken.

    The same update as the lifelong loop's (the advantage estimator on each batch when the
    learner has one, then ``epochs`` optimiser steps on the summed ``loss_*`` entries with the
    gradient-norm clip), without periods, hooks or logging.
    """
    steps = 0
    params = [p for group in optimizer.param_groups for p in group["params"]]
    for it in range(iterations):
        batch: TensorDictBase = collector.rollout()
        steps += int(batch.get(("collector", "mask")).sum())
        if advantage is not None:
            batch = advantage(batch)
        for _ in range(epochs):
            losses = loss_module(batch)
            loss = sum(v for k, v in losses.items() if str(k).startswith("loss"))
            assert isinstance(loss, torch.Tensor)
            if not math.isfinite(float(loss.detach())):
                raise NumericalError("pre-training loss", iteration=it + 1)
            optimizer.zero_grad()
            loss.backward()
            if max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
            optimizer.step()
    return steps
