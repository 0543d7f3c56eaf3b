"""Losses of the learners."""

from llirl.objectives.reinforce import ReinforceLoss, discounted_reward_to_go, reinforce_objective

__all__ = ["ReinforceLoss", "discounted_reward_to_go", "reinforce_objective"]
