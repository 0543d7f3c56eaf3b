"""Losses of the learners: REINFORCE, PPO's clipped surrogate, and the linear feature baseline."""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.objectives.baseline import (
        LinearBaselineAdvantage,
        LinearFeatureBaseline,
        baseline_features,
        generalized_advantage,
    )
    from llirl.objectives.ppo import MaskedPPOLoss
    from llirl.objectives.reinforce import (
        ReinforceLoss,
        discounted_reward_to_go,
        reinforce_objective,
    )

_EXPORTS = {
    "LinearBaselineAdvantage": "llirl.objectives.baseline",
    "LinearFeatureBaseline": "llirl.objectives.baseline",
    "MaskedPPOLoss": "llirl.objectives.ppo",
    "ReinforceLoss": "llirl.objectives.reinforce",
    "baseline_features": "llirl.objectives.baseline",
    "discounted_reward_to_go": "llirl.objectives.reinforce",
    "generalized_advantage": "llirl.objectives.baseline",
    "reinforce_objective": "llirl.objectives.reinforce",
}
__all__ = [
    "LinearBaselineAdvantage",
    "LinearFeatureBaseline",
    "MaskedPPOLoss",
    "ReinforceLoss",
    "baseline_features",
    "discounted_reward_to_go",
    "generalized_advantage",
    "reinforce_objective",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
