"""The lifelong loop: builds a run from a configuration and trains it on torchrl's ``Trainer``.

Data flow of one run: configuration -> batched environment wrapped in :class:`TaskSchedule` ->
(each period) the method picks the starting policy -> :class:`EpisodeCollector` gathers ``m``
complete episodes per iteration -> the learner's loss and optimiser step (the ``Trainer``'s own
optimisation loop) -> the iteration's return is recorded -> at the period's end the method keeps
what it keeps and the run files are rewritten. The periods come from
:class:`~llirl.trainer.hooks.PeriodClock`, so every method runs through the same loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torchrl.envs import TransformedEnv
from torchrl.record.loggers import Logger
from torchrl.trainers import DefaultOptimizationStepper, Trainer

from llirl.collectors.episodes import EpisodeCollector
from llirl.config import resolve_num_periods, validate_run_config
from llirl.envs.batched import BatchedTaskEnv
from llirl.envs.tasks import load_tasks_file
from llirl.errors import ConfigError, NumericalError, RunInterrupted
from llirl.methods.base import LifelongMethod
from llirl.policies.gaussian import GaussianMLPActor
from llirl.seeding import make_generator, seed_everything
from llirl.trainer.checkpoint import (
    global_rng_state,
    load_checkpoint,
    rewind_logs,
    save_checkpoint,
    set_global_rng_state,
)
from llirl.trainer.hooks import IterationRecorder, PeriodClock
from llirl.trainer.metrics import log_run_config
from llirl.trainer.results import return_metrics, write_returns, write_summary
from llirl.trainer.state import LifelongState
from llirl.transforms.task_schedule import TaskSchedule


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


#: Keys of an environment node that are not constructor arguments.
ENV_META_KEYS = ("name", "model", "explore_episodes")


@dataclass
class LifelongRun:
    """Everything a lifelong run is made of, built by :func:`build_run`.

    Methods receive this object in :meth:`LifelongMethod.setup` and reach the pieces they need
    through it: the environment and its schedule, the active actor and its optimiser, the state,
    and the run's random generators.
    """

    cfg: DictConfig
    run_dir: Path
    env: TransformedEnv
    schedule: TaskSchedule
    actor: Any
    loss: torch.nn.Module
    optimizer: torch.optim.Optimizer
    collector: EpisodeCollector
    trainer: Trainer
    state: LifelongState
    method: LifelongMethod
    logger: Logger | None
    generators: dict[str, torch.Generator]
    env_name: str
    #: The learner's advantage estimator (PPO's linear baseline), ``None`` for REINFORCE.
    advantage: Any = None
    #: Optimisation epochs over each batch (the learner's ``epochs``; 1 for REINFORCE).
    epochs: int = 1
    wall_time_s: float = 0.0
    #: The command that resumes this run, written into unfinished summaries.
    resume_command: str | None = None
    _stop_requested: bool = False

    @property
    def base_env(self) -> BatchedTaskEnv:
        base = self.env.base_env
        assert isinstance(base, BatchedTaskEnv)
        return base

    # --------------------------------------------------------------------------- results
    def summary(self, status: str, error: str | None = None) -> dict[str, Any]:
        """The contents of ``summary.json`` for the run as it stands."""
        summary: dict[str, Any] = {
            "method": self.method.name,
            "env": self.env_name,
            "seed": int(self.cfg.seed),
            "num_periods": self.state.num_periods,
            "iterations": self.state.iterations,
            "episodes": int(self.cfg.train.episodes),
            **return_metrics(self.state.returns),
            **self.method.summary(),
            "tasks": self.schedule.tasks.tolist(),
            "env_steps": int(self.state.env_steps),
            "wall_time_s": round(self.wall_time_s, 3),
            "periods_done": self.state.periods_done,
            "status": status,
        }
        if error is not None:
            summary["error"] = error
        if status != "complete" and self.resume_command:
            summary["resume_command"] = self.resume_command
        return summary

    def write_files(self, status: str, error: str | None = None) -> dict[str, Any]:
        summary = self.summary(status, error)
        write_returns(self.run_dir, self.state.returns)
        write_summary(self.run_dir, summary)
        return summary

    # ---------------------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        """Everything the run needs to continue after the last finished period."""
        st = self.state
        return {
            "progress": {
                "periods_done": st.periods_done,
                "env_steps": st.env_steps,
                "returns": st.returns.copy(),
                "wall_time_s": self.wall_time_s,
            },
            "schedule": self.schedule.state_dict(),
            "actor": self.actor.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "collector": self.collector.state_dict(),
            "generators": {name: g.get_state() for name, g in self.generators.items()},
            "global_rng": global_rng_state(),
            "method": self.method.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        progress = state["progress"]
        st = self.state
        st.periods_done = int(progress["periods_done"])
        st.period, st.iteration = min(st.periods_done, st.num_periods - 1), 0
        st.env_steps = int(progress["env_steps"])
        st.returns[...] = progress["returns"]
        self.wall_time_s = float(progress["wall_time_s"])
        self.schedule.load_state_dict(state["schedule"])
        self.actor.load_state_dict(state["actor"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.collector.load_state_dict(state["collector"])
        for name, g in self.generators.items():
            g.set_state(state["generators"][name])
        set_global_rng_state(state["global_rng"])
        self.method.load_state_dict(state["method"])

    def resume(self) -> bool:
        """Restores the last checkpoint of ``run_dir``; ``False`` when there is none yet.

        The interrupted period is run again from its start, so its log rows are dropped first
        (CSV files are cut; TensorBoard is told to purge every event from that step on).
        """
        state = load_checkpoint(self.run_dir)
        if state is None:
            return False
        self.load_state_dict(state)
        rewind_logs(self.logger, self.run_dir, self.state.periods_done * self.state.iterations)
        return True

    def request_stop(self) -> None:
        """Asks the run to stop after the current iteration (what SIGINT and SIGTERM do)."""
        self._stop_requested = True

    # -------------------------------------------------------------------------- training
    def train(
        self, on_iteration: Callable[[dict[str, float]], None] | None = None
    ) -> dict[str, Any]:
        """Runs the remaining periods and returns the final summary (also written to ``run_dir``).

        After every period the run files and a checkpoint are written atomically, so a run
        killed at any moment can be resumed (:meth:`resume`) from its last finished period.

        Args:
            on_iteration: called with each iteration's metrics (a progress bar, say).

        Raises:
            RunInterrupted: :meth:`request_stop` was called; ``summary.json`` says
                ``"interrupted"``.
            Whatever else stops the run; ``summary.json`` then says ``"failed"``.
        """
        if self.state.complete:
            return self.write_files("complete")
        recorder = self.trainer_module("iteration_recorder")
        recorder.on_record = on_iteration
        start = time.perf_counter() - self.wall_time_s
        clock = PeriodClock.of(self.trainer)
        self._stop_requested = False

        run = self

        class _Checkpointer:
            def on_period_start(self, period: int) -> None:
                return None

            def on_period_end(self, period: int) -> None:
                for name, p in run.actor.named_parameters():
                    if not bool(torch.isfinite(p).all()):
                        raise NumericalError(f"policy parameter {name}", period + 1)
                run.wall_time_s = time.perf_counter() - start
                save_checkpoint(run.run_dir, run.state_dict())
                run.write_files("running")

        def stop_if_asked() -> None:
            if self._stop_requested:
                raise RunInterrupted("stopped on request")

        clock.add_listener(_Checkpointer())
        self.trainer.register_op("post_steps", stop_if_asked)
        self.write_files("running")
        try:
            self.trainer.train()
        except (KeyboardInterrupt, RunInterrupted):
            self.wall_time_s = time.perf_counter() - start
            self.write_files("interrupted")
            raise
        except BaseException as exc:
            self.wall_time_s = time.perf_counter() - start
            self.write_files("failed", error=f"{type(exc).__name__}: {exc}")
            raise
        self.wall_time_s = time.perf_counter() - start
        status = "complete" if self.state.complete else "incomplete"
        return self.write_files(status)

    def trainer_module(self, name: str) -> Any:
        return self.trainer._modules[name]


def _resolve_tasks(
    cfg: DictConfig, env: BatchedTaskEnv, generator: torch.Generator
) -> torch.Tensor:
    tasks_file = OmegaConf.select(cfg, "schedule.tasks_file", default=None)
    if tasks_file:
        tasks = load_tasks_file(tasks_file, env.task_dim)
        return tasks[: resolve_num_periods(cfg, tasks.shape[0])]
    num_periods = resolve_num_periods(cfg, None)
    return env.task_sampler().sample(num_periods, generator)


def build_logger(cfg: DictConfig, run_dir: Path) -> Logger | None:
    """The run's torchrl logger (``cfg.logger``), writing under ``run_dir``.

    Every logger gets ``log_dir=run_dir``, so its files stay with the run (``logs/`` for CSV and
    TensorBoard, ``wandb/`` for W&B), and the run configuration as hyper-parameters. The metric
    names are those of :mod:`llirl.trainer.metrics`, whichever the logger.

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


def build_run(cfg: DictConfig, run_dir: str | Path) -> LifelongRun:
    """Builds every piece of a run from a composed configuration, checking it first.

    Raises:
        ConfigError: a setting is out of range, or a tasks file is missing or malformed. Nothing
            has been written to ``run_dir`` then.
    """
    validate_run_config(cfg)
    run_dir = Path(run_dir)
    seed = int(cfg.seed)
    if cfg.get("threads") is not None:
        torch.set_num_threads(int(cfg.threads))
    seed_everything(seed)
    device = torch.device(cfg.device)
    # Task draws stay on the CPU (tasks are tiny); action noise is drawn where the actions live.
    generators = {name: make_generator(seed, name) for name in ("tasks", "randomize", "env")}
    generators |= {name: make_generator(seed, name, device) for name in ("policy", "explore")}

    m = int(cfg.train.episodes)
    env = instantiate_node(cfg.env, "env", exclude=ENV_META_KEYS, batch_size=m, device=device)
    if not isinstance(env, BatchedTaskEnv):
        raise ConfigError("env", f"must build a BatchedTaskEnv, got {type(env).__name__}")
    env.set_generator(generators["env"])
    tasks = _resolve_tasks(cfg, env, generators["tasks"])
    schedule = TaskSchedule(tasks, sampler=env.task_sampler(), generator=generators["randomize"])
    tenv = TransformedEnv(env, schedule)

    method = instantiate_node(cfg.method, "method")
    if not isinstance(method, LifelongMethod):
        raise ConfigError("method", f"must build a LifelongMethod, got {type(method).__name__}")
    actor = method.make_actor(env, cfg, generators["policy"]) or GaussianMLPActor(
        env.obs_dim,
        env.act_dim,
        hidden=tuple(cfg.policy.hidden),
        init_std=float(cfg.policy.init_std),
        generator=generators["policy"],
    )
    actor = actor.to(device)
    loss = instantiate_node(cfg.learner.loss, "learner.loss", actor=actor)
    if hasattr(actor, "observation_key") and hasattr(loss.tensor_keys, "observation"):
        loss.set_keys(observation=actor.observation_key)
    advantage = None
    if OmegaConf.select(cfg, "learner.advantage", default=None) is not None:
        advantage = instantiate_node(
            cfg.learner.advantage, "learner.advantage", obs_dim=env.obs_dim
        )
    epochs = int(cfg.learner.get("epochs", 1))
    optimizer = instantiate_node(
        cfg.learner.optimizer, "learner.optimizer", params=actor.parameters()
    )

    num_periods, iterations = int(tasks.shape[0]), int(cfg.train.iterations)
    state = LifelongState(num_periods=num_periods, iterations=iterations)
    collector = EpisodeCollector(tenv, actor, total_batches=num_periods * iterations)
    max_grad_norm = cfg.learner.get("max_grad_norm")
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
        clip_norm=None if max_grad_norm is None else float(max_grad_norm),
        progress_bar=False,
        save_trainer_file=None,
        log_interval=math.inf,
        auto_log_optim_steps=False,
    )
    if advantage is not None:
        advantage.register(trainer)
    logger = build_logger(cfg, run_dir)
    clock = PeriodClock(state, schedule)
    clock.register(trainer)
    IterationRecorder(state, logger).register(trainer)

    run = LifelongRun(
        cfg=cfg,
        run_dir=run_dir,
        env=tenv,
        schedule=schedule,
        actor=actor,
        loss=loss,
        optimizer=optimizer,
        collector=collector,
        trainer=trainer,
        state=state,
        method=method,
        logger=logger,
        generators=generators,
        env_name=str(cfg.env.name),
        advantage=advantage,
        epochs=epochs,
    )
    method.setup(run)
    clock.add_listener(method)
    for hook in method.hooks():
        hook.register(trainer)
    return run
