"""Typed schemas of the configuration groups, registered in Hydra's ConfigStore.

Each YAML file of ``conf/`` starts from one of these schemas (``defaults: [<name>_schema]``), so
Hydra refuses a value of the wrong type (``train.episodes=abc``) or a key that does not exist
(``method.zetta=2``) while composing, naming the key. The ranges of the values are checked by
:func:`llirl.config.validate_run_config` before any work.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional, Union

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from llirl.choices import SequenceSpec

# Hydra's structured configs need ``typing.Optional`` / ``List`` at runtime on Python 3.10, so
# the annotations below avoid the ``X | None`` spelling.


@dataclass
class ScheduleSchema(SequenceSpec):
    num_periods: Optional[int] = None  # noqa: UP045
    tasks_file: Optional[str] = None  # noqa: UP045
    label_column: bool = False


@dataclass
class EvalSchema:
    every: int = 10
    probe: int = 5
    tasks: Optional[int] = 50  # noqa: UP045
    episodes: Optional[int] = None  # noqa: UP045


@dataclass
class TrainSchema:
    iterations: int = 100
    episodes: int = 16


@dataclass
class CheckpointSchema:
    keep: int = 2


@dataclass
class PolicySchema:
    hidden: list[int] = field(default_factory=lambda: [200, 200])
    init_std: float = 1.0


@dataclass
class RunSchema:
    env: Any = MISSING
    method: Any = MISSING
    learner: Any = MISSING
    logger: Any = MISSING
    seed: int = 0
    device: str = "cpu"
    threads: Optional[int] = 1  # noqa: UP045
    schedule: ScheduleSchema = field(default_factory=ScheduleSchema)
    eval: EvalSchema = field(default_factory=EvalSchema)
    train: TrainSchema = field(default_factory=TrainSchema)
    policy: PolicySchema = field(default_factory=PolicySchema)
    checkpoint: CheckpointSchema = field(default_factory=CheckpointSchema)
    progress: bool = True
    resume: bool = False
    overwrite: bool = False


@dataclass
class NavigationEnvSchema:
    _target_: str = "llirl.envs.NavigationEnv"
    name: str = MISSING
    variant: str = MISSING
    horizon: int = 100


@dataclass
class LocomotionEnvSchema:
    _target_: str = "llirl.envs.LocomotionEnv"
    name: str = MISSING
    robot: str = MISSING
    horizon: int = 100
    velocity_range: Optional[list[float]] = None  # noqa: UP045


@dataclass
class DMControlEnvSchema:
    _target_: str = "llirl.envs.DMControlVelocityEnv"
    name: str = MISSING
    domain: str = MISSING
    horizon: int = 100
    velocity_range: list[float] = MISSING
    alive_bonus: float = 0.0
    velocity_coef: float = 1.0


@dataclass
class CASchema:
    """Types of ``conf/method/ca.yaml``, which holds every default (no value here)."""

    _target_: str = MISSING
    name: str = MISSING


@dataclass
class LLIRLSchema:
    """Types of ``conf/method/llirl.yaml``, which holds every default (no value here); the
    environment models' own settings are the ``method/mixture`` group's (``mixture``)."""

    _target_: str = MISSING
    name: str = MISSING
    mixture: Any = MISSING
    zeta: float = MISSING
    normalise: bool = MISSING
    likelihood: str = MISSING
    temperature: float = MISSING
    hard_counts: bool = MISSING
    window: int = MISSING
    model: str = MISSING
    state_change: bool = MISSING
    explore_episodes: Union[int, str] = MISSING  # noqa: UP007
    explore: str = MISSING
    new_policy_init: str = MISSING
    start: str = MISSING
    start_margin: float = MISSING
    start_cluster_margin: Optional[float] = MISSING  # noqa: UP045
    keep_optimizer_state: bool = MISSING
    shared: list[str] = MISSING
    graft: list[str] = MISSING


@dataclass
class ConjugateMixtureSchema:
    """Types of ``conf/method/mixture/conjugate.yaml`` (every default is there)."""

    _target_: str = MISSING
    _partial_: bool = MISSING
    num_features: int = MISSING
    lengthscale: Optional[float] = MISSING  # noqa: UP045
    prior_precision: Optional[Union[float, int, str]] = MISSING  # noqa: UP007, UP045
    min_sigma: float = MISSING
    noise_dof: Optional[Union[float, int, str]] = MISSING  # noqa: UP007, UP045
    resolution: float = MISSING
    target_spread: Optional[Union[float, int, str]] = MISSING  # noqa: UP007, UP045
    resolution_clusters: int = MISSING
    distance: str = MISSING
    candidates: int = MISSING


@dataclass
class MLPMixtureSchema:
    """Types of ``conf/method/mixture/mlp.yaml`` (every default is there)."""

    _target_: str = MISSING
    _partial_: bool = MISSING
    hidden: list[int] = MISSING
    sigma: float = MISSING
    model_lr: float = MISSING
    model_optimizer: str = MISSING
    model_batch_size: int = MISSING
    model_epochs: int = MISSING
    em_steps: int = MISSING
    em_tol: float = MISSING
    candidate_init: str = MISSING
    candidate_fit_epochs: int = MISSING
    holdout: float = MISSING


#: The schema of each environment-model family of the ``method/mixture`` group.
MIXTURE_SCHEMAS: dict[str, type] = {"conjugate": ConjugateMixtureSchema, "mlp": MLPMixtureSchema}


@dataclass
class RobustSchema:
    """Types of ``conf/method/robust.yaml``, which holds every default (no value here)."""

    _target_: str = MISSING
    name: str = MISSING
    pretrain_iterations: int = MISSING
    pretrain_cache: bool = MISSING
    pretrain_cache_dir: Optional[str] = MISSING  # noqa: UP045


@dataclass
class AdaptiveSchema(RobustSchema):
    """Types of ``conf/method/adaptive.yaml``, which holds every default (no value here)."""

    _target_: str = MISSING
    name: str = MISSING
    history: int = MISSING
    embed: int = MISSING
    hidden: int = MISSING


@dataclass
class MAMLSchema(RobustSchema):
    """Types of ``conf/method/maml.yaml``, which holds every default (no value here)."""

    _target_: str = MISSING
    name: str = MISSING
    meta_batch: int = MISSING
    inner_lr: float = MISSING
    inner_steps: int = MISSING
    inner_max_grad_norm: Optional[float] = MISSING  # noqa: UP045
    first_order: bool = MISSING
    outer_lr: float = MISSING
    pretrain_checkpoint_s: float = MISSING


@dataclass
class ReinforceLossSchema:
    _target_: str = "llirl.objectives.ReinforceLoss"
    gamma: float = 0.99
    normalize_returns: bool = False


@dataclass
class OptimizerSchema:
    _target_: str = "torch.optim.SGD"
    lr: float = 0.02


@dataclass
class ReinforceSchema:
    name: str = "reinforce"
    gamma: float = 0.99
    max_grad_norm: Optional[float] = 1.0  # noqa: UP045
    loss: ReinforceLossSchema = field(default_factory=ReinforceLossSchema)
    optimizer: OptimizerSchema = field(default_factory=OptimizerSchema)


@dataclass
class PPOLossSchema:
    _target_: str = "llirl.objectives.MaskedPPOLoss"
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.0


@dataclass
class AdvantageSchema:
    _target_: str = "llirl.objectives.LinearBaselineAdvantage"
    gamma: float = 0.99
    lmbda: float = 1.0
    reg_coeff: float = 1e-5
    normalize: bool = True


@dataclass
class AdamSchema:
    _target_: str = "torch.optim.Adam"
    lr: float = 1e-3


@dataclass
class PPOSchema:
    name: str = "ppo"
    gamma: float = 0.99
    epochs: int = 5
    max_grad_norm: Optional[float] = 1.0  # noqa: UP045
    loss: PPOLossSchema = field(default_factory=PPOLossSchema)
    advantage: AdvantageSchema = field(default_factory=AdvantageSchema)
    optimizer: AdamSchema = field(default_factory=AdamSchema)


@dataclass
class LoggerSchema:
    _target_: Optional[str] = None  # noqa: UP045
    exp_name: str = "logs"


@dataclass
class TensorboardLoggerSchema(LoggerSchema):
    _target_: Optional[str] = "torchrl.record.loggers.TensorboardLogger"  # noqa: UP045


@dataclass
class WandbLoggerSchema(LoggerSchema):
    _target_: Optional[str] = "torchrl.record.loggers.WandbLogger"  # noqa: UP045
    offline: bool = True
    project: str = "llirl"
    entity: Optional[str] = None  # noqa: UP045
    group: Optional[str] = None  # noqa: UP045
    tags: list[str] = field(default_factory=list)
    id: Optional[str] = None  # noqa: UP045
    log_env_packages: bool = False
    settings: dict[str, Any] = field(default_factory=dict)


def register_schemas() -> None:
    """Stores the schemas: ``run_schema``, ``env/navigation_schema``, ``method/ca_schema``,
    ``method/llirl_schema``, ``learner/reinforce_schema``, ``logger/logger_schema``,
    ``logger/tensorboard_schema``, ``logger/wandb_schema``."""
    cs = ConfigStore.instance()
    cs.store(name="run_schema", node=RunSchema)
    cs.store(group="env", name="navigation_schema", node=NavigationEnvSchema)
    cs.store(group="env", name="locomotion_schema", node=LocomotionEnvSchema)
    cs.store(group="env", name="dmc_schema", node=DMControlEnvSchema)
    cs.store(group="method", name="ca_schema", node=CASchema)
    cs.store(group="method", name="llirl_schema", node=LLIRLSchema)
    for family, schema in MIXTURE_SCHEMAS.items():
        cs.store(group="method/mixture", name=f"{family}_schema", node=schema)
    cs.store(group="method", name="robust_schema", node=RobustSchema)
    cs.store(group="method", name="adaptive_schema", node=AdaptiveSchema)
    cs.store(group="method", name="maml_schema", node=MAMLSchema)
    cs.store(group="learner", name="reinforce_schema", node=ReinforceSchema)
    cs.store(group="learner", name="ppo_schema", node=PPOSchema)
    cs.store(group="logger", name="logger_schema", node=LoggerSchema)
    cs.store(group="logger", name="tensorboard_schema", node=TensorboardLoggerSchema)
    cs.store(group="logger", name="wandb_schema", node=WandbLoggerSchema)


def folder_name(text: str) -> str:
    """``text`` as one folder's name: ``/`` (of a group choice such as ``env=navigation/goal``)
    becomes ``.``, so that a sweep's job folder is ``env-navigation.goal_seed-0`` and not a
    folder ``env-navigation`` holding ``goal_seed-0``. The ``folder_name`` resolver of
    ``conf/config.yaml``'s ``hydra.sweep.subdir``."""
    return text.replace("/", ".")


register_schemas()
OmegaConf.register_new_resolver("folder_name", folder_name, replace=True)
