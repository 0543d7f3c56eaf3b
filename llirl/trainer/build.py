"""Builds a :class:`~llirl.trainer.lifelong.LifelongRun` from a composed configuration.

The one place that reads the raw configuration of a run and turns it into objects: the env and
its schedule, the method, the actor, the learner (loss, advantage, optimiser) on a torchrl
``Trainer``, the period hooks, the logger. A leaf module: nothing in the package imports it but
``llirl.trainer``'s exports, so the builders can depend on everything and nothing depends on them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torchrl.envs import TransformedEnv
from torchrl.record.loggers import Logger
from torchrl.trainers import DefaultOptimizationStepper, Trainer

from llirl.choices import SequenceSpec
from llirl.collectors.episodes import EpisodeCollector
from llirl.config import resolve_num_periods, validate_run_config
from llirl.envs.batched import BatchedTaskEnv
from llirl.envs.sequences import generate_tasks
from llirl.envs.tasks import load_tasks_file
from llirl.errors import ConfigError
from llirl.methods.base import LifelongMethod, RunInfo
from llirl.periods.evaluation import EvaluationHook
from llirl.periods.hooks import IterationRecorder, PeriodClock
from llirl.periods.metrics import log_run_config
from llirl.periods.state import LifelongState
from llirl.policies.gaussian import GaussianMLPActor
from llirl.seeding import make_generator, seed_everything
from llirl.trainer.checkpoint import DEFAULT_KEEP
from llirl.trainer.lifelong import LifelongRun, RunFactories, RunPersister
from llirl.trainer.store import RunStore
from llirl.transforms.task_schedule import TaskSchedule

#: The ``schedule`` keys that describe a generated sequence (:class:`SequenceSpec`).
SEQUENCE_KEYS = tuple(f.name for f in dataclasses.fields(SequenceSpec))
#: Keys of an environment node that are not constructor arguments: the name it is reported by.
ENV_META_KEYS = ("name",)


def instantiate_node(
    node: DictConfig, key: str, *, exclude: tuple[str, ...] = ("name",), **kwargs: Any
) -> Any:
    """``hydra.utils.instantiate`` on a config group node, leaving out its descriptive keys.

    Args:
        node: the group's node (``cfg.env``, ``cfg.method``, ...).
        key: its name, for error messages.
        exclude: keys that describe the node rather than configure the object (``name``; for
            an environment also ``model``, the environment-model form LLIRL reads).
        **kwargs: constructor arguments filled in at build time (sizes, devices).
    """
    container = OmegaConf.to_container(node, resolve=True)
    assert isinstance(container, dict)
    if not container.get("_target_"):
        raise ConfigError(key, "has no _target_ to build")
    for meta in exclude:
        container.pop(meta, None)
    return instantiate(container, **kwargs)


def build_logger(cfg: DictConfig, run_dir: Path) -> Logger | None:
    """The run's torchrl logger (``cfg.logger``), writing under ``run_dir``.

    Every logger gets ``log_dir=run_dir``, so its files stay with the run (``logs/`` for CSV and
    TensorBoard, ``wandb/`` for W&B), and the run configuration as hyper-parameters. The metric
    names are those of :mod:`llirl.periods.metrics`, whichever the logger.

    Returns:
        The logger, or ``None`` for ``logger=none`` (no ``_target_``).

    Raises:
        ConfigError: the logger's package is not installed (``wandb``, ``tensorboard``).
    """
    node = OmegaConf.select(cfg, "logger", default=None)
    if node is None or not node.get("_target_"):
        return None
    try:
        logger = instantiate_node(node, "logger", log_dir=str(run_dir))
    except InstantiationException as exc:
        if not isinstance(exc.__cause__, ImportError):
            raise
        raise ConfigError(
            "logger",
            f"{node._target_} needs a package that is missing ({exc.__cause__}); "
            "install it with pip install -e '.[wandb]'",
        ) from exc
    log_run_config(logger, cfg)
    return logger


def build_env(
    cfg: DictConfig, batch_size: int, generator: torch.Generator, device: torch.device
) -> BatchedTaskEnv:
    """The env of ``cfg.env`` with ``batch_size`` rows, its random states from ``generator``."""
    env = instantiate_node(
        cfg.env, "env", exclude=ENV_META_KEYS, batch_size=batch_size, device=device
    )
    if not isinstance(env, BatchedTaskEnv):
        raise ConfigError("env", f"must build a BatchedTaskEnv, got {type(env).__name__}")
    env.set_generator(generator)
    return env


def build_tasks(
    cfg: DictConfig, env: BatchedTaskEnv, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The run's task sequence and its labels: the rows of ``schedule.tasks_file`` (its last
    column the labels with ``schedule.label_column``), or the sequence ``schedule.kind``
    generates (see :mod:`llirl.envs.sequences`)."""
    schedule = cfg.schedule
    tasks_file = schedule.get("tasks_file")
    if tasks_file:
        with_labels = bool(schedule.get("label_column", False))
        rows = load_tasks_file(tasks_file, env.task_dim + int(with_labels))
        rows = rows[: resolve_num_periods(cfg, rows.shape[0])]
        if not with_labels:
            return rows, None
        labels = rows[:, -1]
        if not bool((labels == labels.round()).all()) or bool((labels < 0).any()):
            raise ConfigError(
                "schedule.label_column", "the tasks file's last column must hold integers >= 0"
            )
        return rows[:, :-1].contiguous(), labels.long()
    spec = SequenceSpec(**{k: schedule[k] for k in SEQUENCE_KEYS if k in schedule})
    return generate_tasks(spec, env.task_sampler(), resolve_num_periods(cfg, None), generator)


def build_trainer(
    collector: EpisodeCollector,
    optimizer: torch.optim.Optimizer,
    *,
    loss: torch.nn.Module,
    epochs: int,
    max_grad_norm: float | None,
    advantage: Any = None,
) -> Trainer:
    """A torchrl ``Trainer`` running the learner on ``collector``'s batches: the advantage hook
    on each batch (PPO), ``epochs`` optimiser steps with the gradient-norm clip. The lifelong
    loop and pre-training (Robust) both run through it."""
    trainer = Trainer(
        collector=collector,
        total_frames=collector.total_frames + 1,
        frame_skip=1,
        optim_steps_per_batch=epochs,
        loss_module=loss,
        optimizer=optimizer,
        optimization_stepper=DefaultOptimizationStepper(),
        logger=None,
        clip_grad_norm=max_grad_norm is not None,
        clip_norm=max_grad_norm,
        progress_bar=False,
        save_trainer_file=None,
        log_interval=math.inf,
        auto_log_optim_steps=False,
    )
    if advantage is not None:
        advantage.register(trainer)
    return trainer


def build_actor(
    cfg: DictConfig, method: LifelongMethod, env: BatchedTaskEnv, generator: torch.Generator
) -> Any:
    """The method's own actor, or the Gaussian MLP of ``cfg.policy``."""
    init_std = float(cfg.policy.init_std)
    actor = method.make_actor(env, generator, init_std=init_std) or GaussianMLPActor(
        env.obs_dim,
        env.act_dim,
        hidden=tuple(cfg.policy.hidden),
        init_std=init_std,
        generator=generator,
    )
    return actor.to(env.device)


def run_info(cfg: DictConfig) -> RunInfo:
    """The plain settings methods read (:class:`~llirl.methods.base.RunInfo`)."""
    max_norm = cfg.learner.get("max_grad_norm")
    settings = {
        key: OmegaConf.to_container(cfg[key], resolve=True) for key in ("env", "learner", "policy")
    }
    return RunInfo(
        seed=int(cfg.seed),
        episodes=int(cfg.train.episodes),
        gamma=float(cfg.learner.get("gamma", 0.99)),
        max_grad_norm=None if max_norm is None else float(max_norm),
        settings=settings,
    )


def build_learner(
    cfg: DictConfig, actor: Any, env: BatchedTaskEnv
) -> tuple[
    torch.nn.Module,
    Any,
    torch.optim.Optimizer,
    Callable[[Iterable[torch.nn.Parameter]], torch.optim.Optimizer],
]:
    """``(loss, advantage hook or None, optimiser, optimiser factory)`` of ``cfg.learner``."""
    loss = instantiate_node(cfg.learner.loss, "learner.loss", actor=actor)
    if hasattr(actor, "observation_key") and hasattr(loss.tensor_keys, "observation"):
        loss.set_keys(observation=actor.observation_key)
    advantage = None
    if OmegaConf.select(cfg, "learner.advantage", default=None) is not None:
        advantage = instantiate_node(
            cfg.learner.advantage, "learner.advantage", obs_dim=env.obs_dim
        )

    def make_optimizer(params: Iterable[torch.nn.Parameter]) -> torch.optim.Optimizer:
        return instantiate_node(cfg.learner.optimizer, "learner.optimizer", params=params)

    optimizer = make_optimizer(actor.parameters())
    return loss, advantage, optimizer, make_optimizer


@dataclasses.dataclass
class RunParts:
    """The pieces every run starts from, made by :func:`build_parts` in one order (the random
    streams follow it): ``build_run`` adds the trainer, the logger and the hooks to them, the
    reference loop (:mod:`llirl.trainer.reference`) its own loop."""

    seed: int
    info: RunInfo
    device: torch.device
    generators: dict[str, torch.Generator]
    env: BatchedTaskEnv
    tasks: torch.Tensor
    labels: torch.Tensor | None
    schedule: TaskSchedule
    method: LifelongMethod
    actor: Any
    loss: torch.nn.Module
    advantage: Any
    optimizer: torch.optim.Optimizer
    make_optimizer: Callable[[Iterable[torch.nn.Parameter]], torch.optim.Optimizer]


def build_parts(cfg: DictConfig) -> RunParts:
    """Checks ``cfg``, then makes the env, the task sequence and its schedule, the method, the
    actor and the learner, seeding every stream.

    Raises:
        ConfigError: a setting is out of range, or a tasks file is missing or malformed.
    """
    validate_run_config(cfg)
    seed, info = int(cfg.seed), run_info(cfg)
    if cfg.get("threads") is not None:
        torch.set_num_threads(int(cfg.threads))
    seed_everything(seed)
    device = torch.device(cfg.device)
    # Task draws stay on the CPU (tasks are tiny); action noise is drawn where the actions live.
    generators = {name: make_generator(seed, name) for name in ("tasks", "randomize", "env")}
    generators |= {name: make_generator(seed, name, device) for name in ("policy", "explore")}
    env = build_env(cfg, info.episodes, generators["env"], device)
    tasks, labels = build_tasks(cfg, env, generators["tasks"])
    schedule = TaskSchedule(tasks, sampler=env.task_sampler(), generator=generators["randomize"])
    method = instantiate_node(cfg.method, "method")
    if not isinstance(method, LifelongMethod):
        raise ConfigError("method", f"must build a LifelongMethod, got {type(method).__name__}")
    actor = build_actor(cfg, method, env, generators["policy"])
    loss, advantage, optimizer, make_optimizer = build_learner(cfg, actor, env)
    return RunParts(seed=seed, info=info, device=device, generators=generators, env=env,
                    tasks=tasks, labels=labels, schedule=schedule, method=method, actor=actor,
                    loss=loss, advantage=advantage, optimizer=optimizer,
                    make_optimizer=make_optimizer)  # fmt: skip


def build_run(cfg: DictConfig, run_dir: str | Path) -> LifelongRun:
    """Builds every piece of a run from a composed configuration, checking it first.

    Raises:
        ConfigError: a setting is out of range, or a tasks file is missing or malformed. Nothing
            has been written to ``run_dir`` then.
    """
    p, run_dir = build_parts(cfg), Path(run_dir)
    make_trainer = functools.partial(
        build_trainer,
        loss=p.loss,
        epochs=int(cfg.learner.get("epochs", 1)),
        max_grad_norm=p.info.max_grad_norm,
        advantage=p.advantage,
    )
    state = LifelongState(num_periods=int(p.tasks.shape[0]), iterations=int(cfg.train.iterations))
    tenv = TransformedEnv(p.env, p.schedule)
    collector = EpisodeCollector(tenv, p.actor, total_batches=state.num_periods * state.iterations)
    trainer = make_trainer(collector, p.optimizer)
    logger = build_logger(cfg, run_dir)
    factories = RunFactories(
        env=functools.partial(build_env, cfg, device=p.device),
        optimizer=p.make_optimizer,
        trainer=make_trainer,
    )
    checkpoint_keep = int(OmegaConf.select(cfg, "checkpoint.keep", default=DEFAULT_KEEP))
    run = LifelongRun(
        cfg=cfg, store=RunStore(run_dir, keep=checkpoint_keep), env=tenv, schedule=p.schedule,
        actor=p.actor, loss=p.loss, optimizer=p.optimizer, collector=collector, trainer=trainer,
        state=state, method=p.method, logger=logger, generators=p.generators,
        env_name=str(cfg.env.name), info=p.info, recorder=IterationRecorder(state, logger),
        factories=factories, labels=p.labels,
    )  # fmt: skip
    register_period_protocol(run)
    return run


def build_evaluation(run: LifelongRun) -> EvaluationHook | None:
    """The run's :class:`~llirl.periods.evaluation.EvaluationHook` (``eval.*``), or ``None``
    for ``eval.every=0``."""
    cfg = run.cfg
    every = int(OmegaConf.select(cfg, "eval.every", default=0) or 0)
    if every == 0:
        return None
    device = run.base_env.device
    seed = run.info.seed
    probe = run.base_env.task_sampler().sample(int(cfg.eval.probe), make_generator(seed, "probe"))
    episodes = cfg.eval.get("episodes")
    return EvaluationHook(
        run.state,
        lambda g: build_env(cfg, run.info.episodes, g, device),
        run.actor,
        run.method.evaluation_policy,
        run.schedule.tasks,
        labels=run.labels,
        probe=probe,
        every=every,
        max_tasks=None if cfg.eval.get("tasks") is None else int(cfg.eval.tasks),
        episodes=None if episodes is None else int(episodes),
        generator=make_generator(seed, "eval", device),
        env_generator=make_generator(seed, "eval"),
        run_dir=run.run_dir,
    )


def register_period_protocol(run: LifelongRun) -> None:
    """The period's phases on the run's trainer, each once: ``record`` (the recorder),
    ``method`` (the method, then its hooks), ``persist`` (the evaluation, then the checkpoint
    and run files)."""
    trainer, method = run.trainer, run.method
    clock = PeriodClock(run.state, run.schedule)
    clock.register(trainer)
    run.recorder.register(trainer)  # listens in the record phase
    method.setup(run)
    clock.add_listener(method, phase="method")
    trainer.register_module("method", method)  # the method's state is part of the trainer's
    for hook in method.hooks():
        hook.register(trainer)
    run.evaluation = evaluation = build_evaluation(run)
    if evaluation is not None:  # in the persist phase, before the checkpoint: its state is saved
        evaluation.register(trainer)
    clock.add_listener(RunPersister(run), phase="persist")
    trainer.register_op("post_steps", run.stop_if_asked)


__all__ = [
    "ENV_META_KEYS",
    "RunParts",
    "build_logger",
    "build_parts",
    "build_run",
    "build_trainer",
    "instantiate_node",
]
