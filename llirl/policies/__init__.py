"""Policies: the Gaussian MLP actor and the uniform exploration policy."""

from llirl.policies.gaussian import GaussianMLPActor, UniformPolicy, diagonal_normal_log_prob, mlp

__all__ = ["GaussianMLPActor", "UniformPolicy", "diagonal_normal_log_prob", "mlp"]
