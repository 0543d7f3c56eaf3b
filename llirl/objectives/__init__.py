"""Losses of the learners: REINFORCE, PPO's clipped surrogate, and the linear feature baseline."""

from llirl.objectives.baseline import (
    LinearBaselineAdvantage,
    LinearFeatureBaseline,
    baseline_features,
    generalized_advantage,
)
from llirl.objectives.ppo import MaskedPPOLoss
from llirl.objectives.reinforce import ReinforceLoss, discounted_reward_to_go, reinforce_objective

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
