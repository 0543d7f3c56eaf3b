"""Robust: one policy trained with domain randomisation, restarted at every period.

The universal MLP policy is pre-trained on batches whose every row runs its own task, drawn
fresh from the task distribution at every reset (``TaskSchedule``'s randomising mode); each
period then starts again from it and adapts with the same budget as LLIRL. Its input is the
current observation only, so it cannot tell the environments apart.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from llirl.collectors.episodes import EpisodeCollector
from llirl.methods.pretrained import PretrainedRestart
from llirl.trainer.pretraining import train_policy

if TYPE_CHECKING:
    from llirl.trainer.lifelong import LifelongRun


class Robust(PretrainedRestart):
    """Domain-randomised universal policy, restarted and adapted every period."""

    name = "robust"

    def pretrain(self, run: LifelongRun, generator: torch.Generator) -> int:
        from llirl.trainer.lifelong import instantiate_node

        optimizer = instantiate_node(
            run.cfg.learner.optimizer, "learner.optimizer", params=run.actor.parameters()
        )
        max_norm = run.cfg.learner.get("max_grad_norm")
        run.schedule.set_randomize(True)
        try:
            return train_policy(
                EpisodeCollector(run.env, run.actor),
                run.loss,
                optimizer,
                self.pretrain_iterations,
                max_grad_norm=None if max_norm is None else float(max_norm),
                advantage=run.advantage,
                epochs=run.epochs,
            )
        finally:
            run.schedule.set_randomize(False)
