"""Pre-training: a method's policy trained before the first period (Robust's universal policy,
Adaptive's recurrent one, MAML's meta-policy), through a torchrl ``Trainer`` with the run's
learner, as in the lifelong loop but without periods."""

from __future__ import annotations

import logging
from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torchrl.trainers import Trainer

from llirl.collectors.episodes import EpisodeCollector
from llirl.collectors.layout import MASK_KEY, as_episodes
from llirl.errors import NumericalError

log = logging.getLogger(__name__)


def pretrain(
    make_trainer: Callable[[EpisodeCollector, torch.optim.Optimizer], Trainer],
    collector: EpisodeCollector,
    optimizer: torch.optim.Optimizer,
    iterations: int,
    *,
    progress: Callable[[int, int], None],
    stop_if_asked: Callable[[], None],
) -> int:
    """Trains for ``iterations`` batches of ``collector``; returns the env steps taken.

    Args:
        make_trainer: the run's ``Trainer`` factory (its loss, advantage, epochs, clip).
        collector: the batches, of the method's own env and actor.
        optimizer: the actor's optimiser.
        iterations: how many batches.
        progress: called with ``(done, total)`` after each iteration (a progress bar).
        stop_if_asked: called after each iteration; raises to stop (SIGINT stops pre-training
            too).

    Raises:
        NumericalError: the loss is not finite.
    """
    collector.total_batches = int(iterations)
    collector.total_frames = int(iterations) * collector.frames_per_batch
    trainer = make_trainer(collector, optimizer)
    steps, iteration = [0], [0]
    every = max(1, int(iterations) // 10)

    def count(batch: TensorDictBase) -> None:
        steps[0] += int(as_episodes(batch).get(MASK_KEY).sum())
        iteration[0] += 1
        progress(iteration[0], int(iterations))
        if iteration[0] % every == 0 or iteration[0] == iterations:
            log.info("pre-training: %d of %d iterations done, %d env steps", iteration[0],
                     iterations, steps[0])  # fmt: skip

    def check(optim_steps: int, average_losses: TensorDictBase | None) -> None:
        if average_losses is None:
            return
        loss = sum(v for k, v in average_losses.items() if str(k).startswith("loss"))
        if isinstance(loss, torch.Tensor) and not bool(torch.isfinite(loss).all()):
            raise NumericalError("pre-training loss", iteration=iteration[0])

    trainer.register_op("pre_steps_log", count)
    trainer.register_op("post_optim_complete_log", check)
    trainer.register_op("post_steps", stop_if_asked)
    trainer.train()
    return steps[0]


__all__ = ["pretrain"]
