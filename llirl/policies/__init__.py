"""Policies: the Gaussian MLP actor and the uniform exploration policy."""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.policies.gaussian import (
        GaussianMLPActor,
        UniformPolicy,
        diagonal_normal_log_prob,
        mlp,
    )
    from llirl.policies.recurrent import RecurrentGaussianActor

_EXPORTS = {
    "GaussianMLPActor": "llirl.policies.gaussian",
    "RecurrentGaussianActor": "llirl.policies.recurrent",
    "UniformPolicy": "llirl.policies.gaussian",
    "diagonal_normal_log_prob": "llirl.policies.gaussian",
    "mlp": "llirl.policies.gaussian",
}
__all__ = [
    "GaussianMLPActor",
    "RecurrentGaussianActor",
    "UniformPolicy",
    "diagonal_normal_log_prob",
    "mlp",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
