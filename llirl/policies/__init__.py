"""Policies: the Gaussian MLP actor, the uniform and the waypoint exploration policies."""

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
    from llirl.policies.waypoints import WaypointExplorer

_EXPORTS = {
    "GaussianMLPActor": "llirl.policies.gaussian",
    "RecurrentGaussianActor": "llirl.policies.recurrent",
    "UniformPolicy": "llirl.policies.gaussian",
    "WaypointExplorer": "llirl.policies.waypoints",
    "diagonal_normal_log_prob": "llirl.policies.gaussian",
    "mlp": "llirl.policies.gaussian",
}
__all__ = [
    "GaussianMLPActor",
    "RecurrentGaussianActor",
    "UniformPolicy",
    "WaypointExplorer",
    "diagonal_normal_log_prob",
    "mlp",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
