"""Policies: the Gaussian MLP actor and the uniform exploration policy."""

from llirl.policies.gaussian import GaussianMLPActor, UniformPolicy, diagonal_normal_log_prob, mlp
from llirl.policies.recurrent import RecurrentGaussianActor

__all__ = [
    "GaussianMLPActor",
    "RecurrentGaussianActor",
    "UniformPolicy",
    "diagonal_normal_log_prob",
    "mlp",
]
