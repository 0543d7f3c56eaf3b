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

import contextlib
import json
import logging
import shlex
import shutil
import signal
import sys
import textwrap
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, NoReturn, cast

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from llirl.commandline import check_group_choices, group_options, normalize_overrides, precheck
from llirl.config import validate_run_config
from llirl.errors import CheckpointWriteError, ConfigError, NoIntactCheckpointError, RunInterrupted
from llirl.rundir import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    LOCK_FILE,
    PRETRAIN_FILE,
    SUMMARY_FILE,
    RunDirInUse,
    atomic_write_bytes,
    differing_settings,
    hold_run_dir,
)

if TYPE_CHECKING:  # the trainer (torch, torchrl) is imported once the command line is checked,
    # so that a refusal or --help answers in about a second
    from llirl.trainer import LifelongRun

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
#: What Hydra puts into a run directory before the command runs: a directory holding no more was
#: made by this command, and a refusal removes it again.
HYDRA_FILES = frozenset({".hydra", "lifelong.log", LOCK_FILE})

log = logging.getLogger(__name__)
#: The progress bar's line: the period and the latest return right after the run's name, so that
#: a narrow terminal cuts the bar, not them.
BAR_FORMAT = "{desc}{postfix} {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}]"


def _say(message: str, *, err: bool = True) -> None:
    """Prints one of the command's lines and writes it to the run's log (``lifelong.log``)."""
    print(message, file=sys.stderr if err else sys.stdout)
    log.info(message)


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
        plain = [OmegaConf.to_container(c, resolve=True) for c in (saved, cfg)]
        diff = differing_settings(*cast(list[dict[str, Any]], plain))
        if diff:
            changes = "; ".join(f"{k}: {old!r} -> {new!r}" for k, (old, new) in diff.items())
            raise ConfigError(
                "resume",
                f"the configuration differs from the run's saved one (saved -> now): {changes}; "
                "resume with the saved settings, or start over with overwrite=true",
            )
        if _is_complete(run_dir / SUMMARY_FILE):
            _say(f"{run_dir} is already complete; nothing to do", err=False)
            return None
    elif not cfg.get("resume") and not cfg.get("overwrite"):
        _refuse_to_replace(run_dir)
    from llirl.trainer import build_run

    run = build_run(cfg, run_dir)
    resumed = bool(cfg.get("resume")) and run.resume()  # with nothing to resume, starts over
    if resumed:
        _say(f"resuming {run_dir} after period {run.state.periods_done}")
    elif not cfg.get("resume"):
        run.start_over()
    elif (run_dir / PRETRAIN_FILE).is_file():  # kept by resume()
        _say(f"no period of {run_dir} finished; continuing its pre-training")
    else:
        _say(f"nothing to resume in {run_dir}; starting the run")
    if not resumed:
        atomic_write_bytes(saved_path, OmegaConf.to_yaml(cfg).encode())
    run.resume_command = _resume_command(run_dir)
    return run


def _remove_made(run_dir: Path) -> None:
    """Removes what Hydra and the lock put into ``run_dir``, then the directory if that leaves
    it empty (never the working directory itself)."""
    shutil.rmtree(run_dir / ".hydra", ignore_errors=True)
    for name in HYDRA_FILES - {".hydra"}:
        (run_dir / name).unlink(missing_ok=True)
    if run_dir.resolve() != Path.cwd().resolve():
        with contextlib.suppress(OSError):  # something else is in it after all: leave it
            run_dir.rmdir()


def _refuse_to_replace(run_dir: Path) -> None:
    """Refuses to start a run afresh in a directory that holds one, naming what it holds.

    Raises:
        ConfigError: ``run_dir`` holds a run's summary, checkpoint or configuration.
    """
    summary_path = run_dir / SUMMARY_FILE
    if not any((run_dir / f).is_file() for f in (SUMMARY_FILE, CHECKPOINT_FILE, CONFIG_FILE)):
        return
    try:
        summary = json.loads(summary_path.read_text())
        held = (
            f"a run that is {summary['status']} "
            f"({summary['method']} on {summary['env']}, seed {summary['seed']}, "
            f"{summary['periods_done']} of {summary['num_periods']} periods)"
        )
    except (OSError, ValueError, KeyError, TypeError):
        held = "a run (no readable summary.json)"
    ways = (
        "start it over with overwrite=true"
        if _is_complete(summary_path)
        else "continue it with resume=true, or start it over with overwrite=true"
    )
    raise ConfigError(
        "hydra.run.dir", f"{run_dir} holds {held}; {ways}, or choose another hydra.run.dir"
    )


def _stop(message: object, status: int, exc: Exception | None = None) -> NoReturn:
    """Ends the command with one line on stderr and ``status``.

    In a sweep, ``exc`` (a refusal that concerns this job's directory alone: in use, no intact
    checkpoint, a full disk) is raised instead: Hydra records the job as failed, the sweep's
    other jobs go on, and the sweep reports the failure when it ends.
    """
    _say(f"error: {message}")
    if exc is not None and HydraConfig.get().mode == RunMode.MULTIRUN:
        raise exc
    sys.exit(status)


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> float | None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    made_here = {p.name for p in run_dir.iterdir()} <= HYDRA_FILES
    refusal: ConfigError | NoIntactCheckpointError
    try:
        with hold_run_dir(run_dir):
            try:
                run = _prepare(cfg, run_dir)
            except (ConfigError, NoIntactCheckpointError) as exc:
                refusal = exc
            else:
                return None if run is None else _train(cfg, run, run_dir)
    except RunDirInUse as exc:
        _stop(exc, 3, exc)
    if made_here:  # a refused run leaves no directory behind
        _remove_made(run_dir)
    _stop(refusal, 2, refusal if isinstance(refusal, NoIntactCheckpointError) else None)


class _Progress:
    """The progress bars: the run's iterations (with the period and the latest return), and
    the pre-training's while a method pre-trains (Robust, Adaptive, MAML)."""

    def __init__(self, run: LifelongRun, *, enabled: bool) -> None:
        state = self.state = run.state
        self.bar = tqdm(
            total=state.num_periods * state.iterations,
            initial=state.periods_done * state.iterations,
            desc=f"{run.method.name} on {run.env_name}",
            unit="it",
            disable=not enabled,
            dynamic_ncols=True,
            bar_format=BAR_FORMAT,
            postfix=f"period {state.periods_done + 1}/{state.num_periods}",
        )
        self.pre: tqdm | None = None

    def iteration(self, metrics: dict[str, float]) -> None:
        self.bar.update(1)
        self.bar.set_postfix_str(
            f"period {int(metrics['lifelong/period']) + 1}/{self.state.num_periods}, "
            f"return {metrics['train/return']:.2f}",
            refresh=False,
        )

    def pretraining(self, done: int, total: int) -> None:
        if self.pre is None:
            self.pre = tqdm(total=total, initial=done - 1, desc="pre-training", unit="it",
                            disable=self.bar.disable, dynamic_ncols=True, leave=False)  # fmt: skip
        self.pre.update(done - self.pre.n)
        if done >= total:
            self.pre.close()

    def close(self) -> None:
        for bar in (self.pre, self.bar):
            if bar is not None:
                bar.close()


def _train(cfg: DictConfig, run: LifelongRun, run_dir: Path) -> float | None:
    """Trains ``run`` with a progress bar and the signal handlers; prints the result."""
    progress = _Progress(run, enabled=bool(cfg.get("progress", True)))
    run.on_pretrain = progress.pretraining
    received: list[int] = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if received:  # a second signal: stop now
            raise KeyboardInterrupt
        received.append(signum)
        run.request_stop()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        summary = run.train(progress.iteration)
    except (RunInterrupted, KeyboardInterrupt):
        progress.close()
        _say(f"interrupted; resume with: {run.resume_command}")
        sys.exit(128 + (received[0] if received else signal.SIGINT))
    except CheckpointWriteError as exc:
        progress.close()
        _stop(f"{exc}\nresume with: {run.resume_command}", 1, exc)
    finally:
        progress.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
        if run.logger is not None:  # W&B marks the run finished, TensorBoard writes its events
            run.logger.close()
    _say(
        f"{summary['method']} on {summary['env']} (seed {summary['seed']}): "
        f"mean return {summary['mean_return']:.2f} +- {summary['se_return']:.2f} over "
        f"{summary['num_periods']} periods; jumpstart {summary['jumpstart_return']:.2f}, "
        f"final {summary['final_return']:.2f}; {summary['env_steps']} env steps in "
        f"{summary['wall_time_s']:.1f} s; status {summary['status']}; written to {run_dir}",
        err=False,
    )
    return summary["mean_return"]


def cli() -> None:
    """Checks the command line, then hands over to Hydra.

    Every job's configuration is composed and range-checked first (:func:`~llirl.commandline.
    precheck`), so that a bad setting is refused in one line with exit status 2 before any run
    directory exists. ``--help`` prints the project's own help; ``--hydra-help``, Hydra's.
    """
    sys.argv[1:] = normalize_overrides(sys.argv[1:])
    args = sys.argv[1:]
    if "--help" in args or "-h" in args:
        print(help_text(CONF_DIR))
        sys.exit(0)
    if not any(a in args for a in ("--config-name", "-cn", "--config-path", "-cp",
                                   "--config-dir", "-cd", "--hydra-help")):  # fmt: skip
        overrides = [a for a in args if not a.startswith("-") and ("=" in a or a[:1] == "~")]
        try:
            check_group_choices(overrides, CONF_DIR)
            for cfg in precheck(overrides, CONF_DIR, "config"):
                validate_run_config(cfg)
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            sys.exit(2)
    main()


#: The settings people change most, each with one line of help.
COMMON_KEYS = (
    ("seed", "seeds every random stream of the run (0)"),
    ("schedule.num_periods", "T, the number of periods (50; null: the tasks file's rows)"),
    ("train.iterations", "policy iterations per period (100)"),
    ("train.episodes", "m, episodes per iteration, run as one batch (16)"),
    ("schedule.jitter", "recurring tasks: std of the noise added to each revisit (0)"),
    ("method.zeta", "LLIRL: the CRP concentration; more clusters as it grows (1e-9)"),
    ("method.mixture.resolution", "LLIRL: models this close are one environment (0.15)"),
    ("method.mixture.resolution_clusters", "LLIRL: clusters past which the resolution grows (3)"),
    ("method.mixture.distance", "LLIRL: shared, joint (one model fitted to both) or fits (shared)"),
    ("eval.every", "evaluate on every task seen so far after every n-th period (10; 0: off)"),
    ("hydra.run.dir", "the run directory (default: outputs/<date>/<time>)"),
    ("resume / overwrite", "true: continue the run in hydra.run.dir / start it over"),
)  # fmt: skip


def help_text(conf_dir: Path) -> str:
    """``--help``: the config groups and their options as they are on disk, the common keys,
    examples, and where the docs are."""
    groups = [("env", "env"), ("method", "method"), ("method/mixture", "method/mixture"),
              ("learner", "learner"), ("schedule", "schedule"), ("logger", "logger"),
              ("+experiment", "experiment")]  # fmt: skip
    lines = [
        "python -m pipelines.lifelong [KEY=VALUE ...]   one lifelong run (-m: a sweep of them)",
        "",
        "Config groups (choose one option each: GROUP=OPTION):",
    ]
    for name, group in groups:
        options = " | ".join(group_options(conf_dir, group))
        lines += textwrap.wrap(
            options, 96, initial_indent=f"  {name:<16}", subsequent_indent=" " * 18
        )
    lines += ["", "Settings changed most (KEY=VALUE; the defaults in brackets):"]
    width = max(len(key) for key, _ in COMMON_KEYS) + 2
    lines += [f"  {key:<{width}}{text}" for key, text in COMMON_KEYS]
    lines += [
        "",
        "Examples:",
        "  python -m pipelines.lifelong env=navigation/puddle train.iterations=25 seed=1",
        "  python -m pipelines.lifelong -m hydra/launcher=joblib method=llirl,ca seed=0,1,2",
        "  python -m pipelines.lifelong +experiment=paper_nav_goal method=llirl",
        "",
        "Every key of the composed configuration can be set: --cfg job prints it. A key that",
        "does not exist is refused. The settings, one by one: docs/configuration.md; the",
        "methods: docs/methods/; Hydra's own help: --hydra-help.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    cli()
