"""The metrics a run logs, by name, and the run configuration as hyper-parameters.

Every logger (``logger=csv``, ``tensorboard``, ``wandb``) receives the same names, so a plot or a
script written against one backend reads the others. Names carry one prefix per concern, as in
torchrl's examples: ``train/`` (the policy learner), ``lifelong/`` (the periods and LLIRL's
clusters), ``time/`` (wall-clock seconds).

Steps: a per-iteration metric is logged at the run's global iteration index,
``period * iterations + iteration`` (0-based; :func:`iteration_step`), and a per-period metric at
the global index of the period's first iteration (:func:`period_step`). Both therefore share one
x-axis, and a resumed run, which drops the CSV rows at or after the first step of the period it
redoes, drops exactly that period's rows of every metric, per-period ones included.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from omegaconf import DictConfig, OmegaConf
from torchrl.record.loggers import Logger

TRAIN_RETURN = "train/return"
TRAIN_LOSS = "train/loss"
TRAIN_GRAD_NORM = "train/grad_norm"
TRAIN_EPISODE_LENGTH = "train/episode_length"
LIFELONG_PERIOD = "lifelong/period"
LIFELONG_NUM_CLUSTERS = "lifelong/num_clusters"
LIFELONG_CLUSTER = "lifelong/cluster"
LIFELONG_POSTERIOR = "lifelong/posterior"
TIME_ITERATION = "time/iteration_s"
TIME_PERIOD = "time/period_s"
TIME_INFERENCE = "time/inference"


@dataclass(frozen=True)
class Metric:
    """One logged metric: its name, how often it is logged, which methods log it, and what it is."""

    name: str
    every: Literal["iteration", "period"]
    meaning: str
    methods: str = "all"


#: Every metric a run logs, in the order the docs list them.
METRICS: tuple[Metric, ...] = (
    Metric(TRAIN_RETURN, "iteration", "mean undiscounted return of the iteration's m episodes"),
    Metric(TRAIN_LOSS, "iteration", "the learner's loss of the iteration's update"),
    Metric(TRAIN_GRAD_NORM, "iteration", "gradient norm of the update, before clipping"),
    Metric(TRAIN_EPISODE_LENGTH, "iteration", "mean episode length (steps) of the iteration"),
    Metric(LIFELONG_PERIOD, "iteration", "the 0-based period the iteration belongs to"),
    Metric(
        TIME_ITERATION,
        "iteration",
        "wall seconds of the iteration: collecting its episodes and the update",
    ),
    Metric(
        TIME_PERIOD,
        "period",
        "wall seconds of the period, from its start (LLIRL's inference included) to its last "
        "update",
    ),
    Metric(LIFELONG_NUM_CLUSTERS, "period", "L, the number of clusters after inference", "llirl"),
    Metric(LIFELONG_CLUSTER, "period", "the chosen cluster l* (1-based)", "llirl"),
    Metric(
        LIFELONG_POSTERIOR,
        "period",
        "posterior of the chosen cluster after inference (after EM)",
        "llirl",
    ),
    Metric(TIME_INFERENCE, "period", "wall seconds of the period-start inference", "llirl"),
)
ITERATION_METRICS: tuple[str, ...] = tuple(m.name for m in METRICS if m.every == "iteration")
PERIOD_METRICS: tuple[str, ...] = tuple(m.name for m in METRICS if m.every == "period")


def iteration_step(period: int, iteration: int, iterations: int) -> int:
    """The logging step of an iteration: its 0-based index over the whole run."""
    return period * iterations + iteration


def period_step(period: int, iterations: int) -> int:
    """The logging step of a per-period metric: the step of the period's first iteration."""
    return period * iterations


HParam = bool | int | float | str | None


def flat_hparams(config: Mapping[Any, Any], prefix: str = "") -> dict[str, HParam]:
    """A nested configuration as ``{"dotted.key": scalar}``.

    TensorBoard's HParams accept only scalars and strings, and the CSV logger writes one
    ``key: value`` line per entry, so lists become their text (``"[200, 200]"``).

    Examples:
        >>> flat_hparams({"method": {"zeta": 1.0, "model_hidden": [32, 32]}, "seed": 0})
        {'method.zeta': 1.0, 'method.model_hidden': '[32, 32]', 'seed': 0}
    """
    out: dict[str, HParam] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out |= flat_hparams(value, f"{name}.")
        elif value is None or isinstance(value, bool | int | float | str):
            out[name] = value
        else:
            out[name] = str(value)
    return out


def log_run_config(logger: Logger, cfg: DictConfig) -> None:
    """Logs the composed run configuration as the run's hyper-parameters.

    W&B keeps a nested configuration (shown as a tree, filterable per key in the runs table), so it
    receives the nested dict; the others receive dotted keys (:func:`flat_hparams`).
    """
    from torchrl.record.loggers.wandb import WandbLogger

    config = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(config, dict)
    if isinstance(logger, WandbLogger):
        logger.log_hparams(config)
    else:
        logger.log_hparams(flat_hparams(config))
