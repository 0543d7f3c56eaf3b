"""Robust: one policy trained with domain randomisation, restarted at every period.

The universal MLP policy is pre-trained on batches whose every row runs its own task, drawn
fresh from the task distribution at every reset (``TaskSchedule``'s randomising mode); each
period then starts again from it and adapts with the same budget as LLIRL. Its input is the
current observation only, so it cannot tell the environments apart.
"""

from __future__ import annotations

import torch

from llirl.collectors.episodes import EpisodeCollector
from llirl.methods.base import RunContext
from llirl.methods.pretrained import PretrainedRestart


class Robust(PretrainedRestart):
    """Domain-randomised universal policy, restarted and adapted every period."""

    name = "robust"

    def pretrain(self, run: RunContext, generator: torch.Generator) -> int:
        optimizer = run.make_optimizer(run.actor.parameters())
        run.schedule.set_randomize(True)
        try:
            collector = EpisodeCollector(run.env, run.actor)
            return run.train_policy(collector, optimizer, self.pretrain_iterations)
        finally:
            run.schedule.set_randomize(False)
