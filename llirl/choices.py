"""The allowed values of LLIRL's choice settings, in one leaf module.

The mixture, the hooks, the exploration policy and the config validation all read them from here,
so that a choice added in one place is accepted everywhere.
"""

from __future__ import annotations

from typing import Literal

MixtureKind = Literal["conjugate", "mlp"]
LikelihoodMode = Literal["episode", "sum", "mean"]
CandidateInit = Literal["copy_best", "random"]
ModelOptimizer = Literal["adam", "sgd"]
ExploreMode = Literal["uniform", "policy", "mixed"]
StartMode = Literal["cluster", "compare"]
NewPolicyInit = Literal["from_best", "from_last", "random"]

MIXTURES: tuple[str, ...] = ("conjugate", "mlp")
LIKELIHOODS: tuple[str, ...] = ("episode", "sum", "mean")
CANDIDATE_INITS: tuple[str, ...] = ("copy_best", "random")
MODEL_OPTIMIZERS: tuple[str, ...] = ("adam", "sgd")
EXPLORE_MODES: tuple[str, ...] = ("uniform", "policy", "mixed")
START_MODES: tuple[str, ...] = ("cluster", "compare")
NEW_POLICY_INITS: tuple[str, ...] = ("from_best", "from_last", "random")
