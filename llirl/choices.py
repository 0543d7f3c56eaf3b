"""The allowed values of the methods' settings, choices and ranges, in one leaf module.

The mixtures, the hooks, the exploration policy and the config validation all read them from
here, so that a choice added or a range changed in one place holds everywhere: the command line
refuses a bad value with a ``ConfigError`` naming ``method.<name>``, a constructor called from
Python with a ``ValueError`` naming ``<name>``, both with the same text.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

MixtureKind = Literal["conjugate", "mlp"]
LikelihoodMode = Literal["ess", "episode", "sum", "mean"]
CandidateInit = Literal["copy_best", "random"]
ModelOptimizer = Literal["adam", "sgd"]
ExploreMode = Literal["uniform", "policy", "mixed", "frozen", "env"]
StartMode = Literal["cluster", "compare"]
DistanceRule = Literal["shared", "joint", "fits"]
NewPolicyInit = Literal["from_best", "from_last", "random"]

#: A setting the method decides from what the environment says of itself
#: (:mod:`llirl.methods.env_fit`).
AUTO = "auto"

MIXTURES: tuple[str, ...] = ("conjugate", "mlp")
LIKELIHOODS: tuple[str, ...] = ("ess", "episode", "sum", "mean")
CANDIDATE_INITS: tuple[str, ...] = ("copy_best", "random")
MODEL_OPTIMIZERS: tuple[str, ...] = ("adam", "sgd")
EXPLORE_MODES: tuple[str, ...] = ("uniform", "policy", "mixed", "frozen", "env")
START_MODES: tuple[str, ...] = ("cluster", "compare")
DISTANCE_RULES: tuple[str, ...] = ("shared", "joint", "fits")
NEW_POLICY_INITS: tuple[str, ...] = ("from_best", "from_last", "random")
#: The task sequences of ``schedule.kind`` and the orders of ``schedule.order``.
SCHEDULE_KINDS: tuple[str, ...] = ("iid", "recurring", "cyclic", "blocks", "drift")
SCHEDULE_ORDERS: tuple[str, ...] = ("random", "cyclic")


@dataclass
class SequenceSpec:
    """The settings of a generated task sequence (``schedule.*``; see
    :mod:`llirl.envs.sequences`). The run config's schedule schema builds on it, so its fields
    and defaults live here only."""

    kind: str = "iid"
    num_tasks: int = 3
    jitter: float = 0.0
    order: str = "random"
    block: int = 5
    step: float = 0.05


@dataclass(frozen=True)
class Range:
    """A numeric setting's allowed values: ``test(value)`` holds; ``text`` says it in words."""

    test: Callable[[float], bool]
    text: str
    integer: bool = False
    #: ``None`` is allowed too (an automatic choice)
    nullable: bool = False
    #: ``inf`` is allowed too (a limit: a new cluster every period, Gaussian noise)
    infinite: bool = False
    #: ``"auto"`` is allowed too (decided from the environment)
    automatic: bool = False


#: The methods' numeric settings, by name (the same name in every method that has it).
RANGES: dict[str, Range] = {
    "zeta": Range(lambda v: v >= 0, ">= 0 (inf for a new cluster every period)", infinite=True),
    "window": Range(lambda v: v >= 1, ">= 1", integer=True),
    "sigma": Range(lambda v: v > 0 and math.isfinite(v), "finite and > 0"),
    "min_sigma": Range(lambda v: v > 0 and math.isfinite(v), "finite and > 0"),
    "resolution": Range(lambda v: v >= 0 and math.isfinite(v), "finite and >= 0"),
    "target_spread": Range(
        lambda v: v > 0 and math.isfinite(v),
        "finite and > 0 (null: the first period's spread of the targets; auto: from the env)",
        nullable=True,
        automatic=True,
    ),
    "resolution_clusters": Range(lambda v: v >= 0, ">= 0 (0: a fixed resolution)", integer=True),
    "start_margin": Range(lambda v: v >= 0 and math.isfinite(v), "finite and >= 0"),
    "start_cluster_margin": Range(
        lambda v: v >= 0 and math.isfinite(v),
        "finite and >= 0 (null: start_margin)",
        nullable=True,
    ),
    "candidates": Range(lambda v: v >= 0, ">= 0 (0: every cluster)", integer=True),
    "num_features": Range(lambda v: v >= 0, ">= 0", integer=True),
    "lengthscale": Range(lambda v: v > 0 and math.isfinite(v), "finite and > 0", nullable=True),
    "prior_precision": Range(
        lambda v: v > 0 and math.isfinite(v),
        "finite and > 0 (null: the first period's data choose it; auto: from the env)",
        nullable=True,
        automatic=True,
    ),
    "noise_dof": Range(
        lambda v: v > 0,
        "> 0 (inf or null: Gaussian noise; auto: from the env)",
        nullable=True,
        infinite=True,
        automatic=True,
    ),
    "temperature": Range(lambda v: v > 0 and math.isfinite(v), "finite and > 0"),
    "model_lr": Range(lambda v: v > 0 and math.isfinite(v), "finite and > 0"),
    "model_batch_size": Range(lambda v: v >= 1, ">= 1", integer=True),
    "model_epochs": Range(lambda v: v >= 1, ">= 1", integer=True),
    "em_steps": Range(lambda v: v >= 1, ">= 1", integer=True),
    "em_tol": Range(lambda v: v >= 0, ">= 0"),
    "candidate_fit_epochs": Range(lambda v: v >= 0, ">= 0", integer=True),
    "holdout": Range(lambda v: 0 <= v < 1, "in [0, 1)"),
    "explore_episodes": Range(
        lambda v: v >= 1, ">= 1 (or auto: from the env)", integer=True, automatic=True
    ),
    "pretrain_iterations": Range(lambda v: v >= 1, ">= 1", integer=True),
    "history": Range(lambda v: v >= 1, ">= 1", integer=True),
    "embed": Range(lambda v: v >= 1, ">= 1", integer=True),
    "hidden": Range(lambda v: v >= 1, ">= 1", integer=True),
    "meta_batch": Range(lambda v: v >= 1, ">= 1", integer=True),
    "inner_lr": Range(lambda v: v > 0, "> 0"),
    "inner_steps": Range(lambda v: v >= 1, ">= 1", integer=True),
    "outer_lr": Range(lambda v: v > 0, "> 0"),
}
#: The methods' choice settings, by name.
CHOICES: dict[str, tuple[Any, ...]] = {
    "mixture": MIXTURES,
    "likelihood": LIKELIHOODS,
    "explore": (AUTO, *EXPLORE_MODES),
    "candidate_init": CANDIDATE_INITS,
    "model_optimizer": MODEL_OPTIMIZERS,
    "new_policy_init": NEW_POLICY_INITS,
    "start": START_MODES,
    "distance": DISTANCE_RULES,
    "model": (AUTO, "g1", "g2", "g3", "gr"),
}


def check_settings(*, automatic: bool = True, **settings: Any) -> None:
    """Refuses (``ValueError``, naming it) any setting outside :data:`RANGES` / :data:`CHOICES`;
    names in neither are not checked here. ``automatic=False`` refuses ``"auto"`` too (a
    mixture takes numbers: the method decides its ``auto`` settings before building it)."""
    for name, value in settings.items():
        if value == AUTO and not automatic:
            raise ValueError(
                f"{name} must be a value here, got 'auto' (LLIRL decides its auto settings "
                "from the env: llirl.methods.env_fit.fit_to_env)"
            )
        if name in CHOICES and value not in CHOICES[name]:
            raise ValueError(f"{name} must be one of {CHOICES[name]}, got {value!r}")
        limits = RANGES.get(name)
        if limits is None or (value is None and limits.nullable):
            continue
        if value == AUTO and limits.automatic:
            continue
        if value is None or isinstance(value, bool) or not limits.test(float(value)):
            raise ValueError(f"{name} must be {limits.text}, got {value!r}")
