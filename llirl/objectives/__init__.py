"""Losses of the learners."""

from llirl.objectives.reinforce import ReinforceLoss, discounted_reward_to_go

__all__ = ["ReinforceLoss", "discounted_reward_to_go"]
