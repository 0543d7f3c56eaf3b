"""One lifelong run: ``python -m pipelines.lifelong [hydra overrides]``.

Composes the configuration from ``conf/``, builds the run through the library, trains it with a
progress bar, and prints the result. The run directory is Hydra's output directory
(``hydra.run.dir=...``); it receives ``summary.json``, ``returns.npy``, ``config.yaml``,
``checkpoint.pt`` and the logger's files. ``resume=true`` with the same ``hydra.run.dir``
continues an interrupted run after its last finished period.

SIGINT or SIGTERM stops the run after the current iteration: the last finished period's
checkpoint is kept, ``summary.json`` says ``"interrupted"`` with the command that resumes, and
the exit status is 130 (SIGINT) or 143 (SIGTERM). A second signal stops at once.

The command holds the run directory's lock (``run.lock``) from before it reads anything there
until it ends: a second command on the same directory is refused at once (exit status 3, naming
the pid and host of the first). A bad setting, or ``resume=true`` with no intact checkpoint, exits
with 2; a checkpoint that cannot be written (a full disk) stops the run with 1. Each says why in
one line. What a run promises is in docs/reliability.md.
"""

from __future__ import annotations

import json
import shlex
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import NoReturn

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from llirl.config import check_group_choices, differing_keys
from llirl.errors import CheckpointWriteError, ConfigError, NoIntactCheckpointError, RunInterrupted
from llirl.rundir import (
    CONFIG_FILE,
    PRETRAIN_FILE,
    SUMMARY_FILE,
    RunDirInUse,
    atomic_write_bytes,
    hold_run_dir,
)
from llirl.trainer import LifelongRun, build_run

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def _resume_command(run_dir: Path) -> str:
    """The command that continues this run: its own overrides (in a sweep, this job's), then
    ``resume=true`` and its directory."""
    task = HydraConfig.get().overrides.task
    overrides = [str(a) for a in task if not str(a).startswith(("resume=", "hydra.run.dir="))]
    args = ["python", "-m", "pipelines.lifelong", *overrides, "resume=true",
            f"hydra.run.dir={run_dir}"]  # fmt: skip
    return " ".join(shlex.quote(a) for a in args)


def _is_complete(summary_path: Path) -> bool:
    """Whether ``summary.json`` says ``complete`` (an unreadable one does not)."""
    try:
        return json.loads(summary_path.read_text()).get("status") == "complete"
    except (OSError, ValueError, AttributeError):
        return False


def _prepare(cfg: DictConfig, run_dir: Path) -> LifelongRun | None:
    """Builds the run, or resumes it; ``None`` when a resumed run is already complete.

    A run started afresh (no ``resume``, or nothing to resume) removes what a run before it left
    in the directory (:meth:`~llirl.trainer.LifelongRun.start_over`: checkpoints, run files,
    logged steps), so that it is never resumed, later, from the state of the run it replaces and
    no file mixes the two; a resumed run with no period finished keeps the pre-training's
    progress (MAML's meta-training) and continues it.
    """
    saved_path = run_dir / CONFIG_FILE
    if cfg.get("resume") and saved_path.is_file():
        saved = OmegaConf.load(saved_path)
        assert isinstance(saved, DictConfig)
        diff = differing_keys(saved, cfg)
        if diff:
            raise ConfigError(
                "resume",
                f"the configuration differs from the run's saved one in: {', '.join(diff)}",
            )
        if _is_complete(run_dir / SUMMARY_FILE):
            print(f"{run_dir} is already complete; nothing to do")
            return None
    run = build_run(cfg, run_dir)
    resumed = bool(cfg.get("resume")) and run.resume()  # with nothing to resume, starts over
    if resumed:
        print(f"resuming {run_dir} after period {run.state.periods_done}", file=sys.stderr)
    elif not cfg.get("resume"):
        run.start_over()
    elif (run_dir / PRETRAIN_FILE).is_file():  # kept by resume()
        print(f"no period of {run_dir} finished; continuing its pre-training", file=sys.stderr)
    else:
        print(f"nothing to resume in {run_dir}; starting the run", file=sys.stderr)
    if not resumed:
        atomic_write_bytes(saved_path, OmegaConf.to_yaml(cfg).encode())
    run.resume_command = _resume_command(run_dir)
    return run


def _stop(message: object, status: int, exc: Exception | None = None) -> NoReturn:
    """Ends the command with one line on stderr and ``status``.

    In a sweep, ``exc`` (a refusal that concerns this job's directory alone: in use, no intact
    checkpoint, a full disk) is raised instead: Hydra records the job as failed, the sweep's
    other jobs go on, and the sweep reports the failure when it ends.
    """
    print(f"error: {message}", file=sys.stderr)
    if exc is not None and HydraConfig.get().mode == RunMode.MULTIRUN:
        raise exc
    sys.exit(status)


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> float | None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        with hold_run_dir(run_dir):
            try:
                run = _prepare(cfg, run_dir)
            except ConfigError as exc:
                _stop(exc, 2)
            except NoIntactCheckpointError as exc:
                _stop(exc, 2, exc)
            if run is None:
                return None
            return _train(cfg, run, run_dir)
    except RunDirInUse as exc:
        _stop(exc, 3, exc)


def _train(cfg: DictConfig, run: LifelongRun, run_dir: Path) -> float | None:
    """Trains ``run`` with a progress bar and the signal handlers; prints the result."""
    state = run.state
    bar = tqdm(
        total=state.num_periods * state.iterations,
        initial=state.periods_done * state.iterations,
        desc=f"{run.method.name} on {run.env_name}",
        unit="it",
        disable=not cfg.get("progress", True),
        dynamic_ncols=True,
    )

    def on_iteration(metrics: dict[str, float]) -> None:
        bar.update(1)
        bar.set_postfix(
            period=f"{int(metrics['lifelong/period']) + 1}/{state.num_periods}",
            ret=f"{metrics['train/return']:.2f}",
            refresh=False,
        )

    received: list[int] = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if received:  # a second signal: stop now
            raise KeyboardInterrupt
        received.append(signum)
        run.request_stop()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        summary = run.train(on_iteration)
    except (RunInterrupted, KeyboardInterrupt):
        bar.close()
        print(f"interrupted; resume with: {run.resume_command}", file=sys.stderr)
        sys.exit(128 + (received[0] if received else signal.SIGINT))
    except CheckpointWriteError as exc:
        bar.close()
        _stop(f"{exc}\nresume with: {run.resume_command}", 1, exc)
    finally:
        bar.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
        if run.logger is not None:  # W&B marks the run finished, TensorBoard writes its events
            run.logger.close()
    print(
        f"{summary['method']} on {summary['env']} (seed {summary['seed']}): "
        f"mean return {summary['mean_return']:.2f} +- {summary['se_return']:.2f} over "
        f"{summary['num_periods']} periods; jumpstart {summary['jumpstart_return']:.2f}, "
        f"final {summary['final_return']:.2f}; {summary['env_steps']} env steps in "
        f"{summary['wall_time_s']:.1f} s; status {summary['status']}; written to {run_dir}"
    )
    return summary["mean_return"]


def cli() -> None:
    """Checks the group names on the command line, then hands over to Hydra."""
    try:
        check_group_choices(sys.argv[1:], CONF_DIR)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    main()


if __name__ == "__main__":
    cli()
