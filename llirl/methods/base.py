"""The interface every lifelong method implements.

The lifelong loop (:mod:`llirl.trainer.lifelong`) is the same for every method: the schedule sets
the period's task, a collector gathers ``m`` episodes per iteration, the learner updates the one
active policy. What differs between methods is what happens at the period boundaries, which
policy the period starts from and what is kept when it ends, and any pre-training before the run.
A method expresses that through the calls below; the :class:`~llirl.trainer.hooks.PeriodClock`
makes them at the right moments.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch
from omegaconf import DictConfig
from tensordict.nn import TensorDictModuleBase
from torchrl.trainers import TrainerHookBase

from llirl.envs.batched import BatchedTaskEnv

if TYPE_CHECKING:
    from llirl.trainer.lifelong import LifelongRun


class LifelongMethod:
    """Base class of the methods; every call has a do-nothing default.

    A subclass overrides what it needs:

    - :meth:`make_actor`: the policy to train, when it is not the Gaussian MLP.
    - :meth:`setup`: once, after the run is built and before training; call
      ``super().setup(run)`` to keep :attr:`run`.
    - :meth:`on_period_start`: the period's task is set; load the policy the period starts from
      into ``run.actor`` (and reset or swap optimiser state).
    - :meth:`on_period_end`: the period's training is over; keep what the method keeps.
    - :meth:`hooks`: extra torchrl ``TrainerHookBase`` objects to register on the trainer.
    - :meth:`state_dict` / :meth:`load_state_dict`: everything it keeps between periods, so
      that a checkpoint taken after a period restores it exactly.
    - :meth:`summary`: the method's fields of ``summary.json``.
    """

    #: The name used in ``summary.json`` and in ``method=`` on the command line.
    name: str = "base"

    def __init__(self) -> None:
        self._run: LifelongRun | None = None

    @property
    def run(self) -> LifelongRun:
        if self._run is None:
            raise RuntimeError(f"{type(self).__name__}.setup(run) has not been called")
        return self._run

    def setup(self, run: LifelongRun) -> None:
        self._run = run

    def on_period_start(self, period: int) -> None:
        return None

    def on_period_end(self, period: int) -> None:
        return None

    def make_actor(
        self, env: BatchedTaskEnv, cfg: DictConfig, generator: torch.Generator
    ) -> TensorDictModuleBase | None:
        """The policy this method trains; ``None`` for the Gaussian MLP of ``cfg.policy``."""
        return None

    def hooks(self) -> list[TrainerHookBase]:
        return []

    def state_dict(self) -> dict[str, Any]:
        """What the method keeps between periods, for checkpoints (nothing by default)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        return None

    def summary(self) -> dict[str, Any]:
        """``num_clusters`` and ``assignments``; ``None`` for methods without clusters."""
        return {"num_clusters": None, "assignments": None}
