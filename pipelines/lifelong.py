"""One lifelong run: ``python -m pipelines.lifelong [hydra overrides]``.

Composes the configuration from ``conf/``, builds the run through the library, trains it with a
progress bar, and prints the result. The run directory is Hydra's output directory
(``hydra.run.dir=...``); it receives ``summary.json``, ``returns.npy``, ``config.yaml`` and the
logger's files.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from llirl.config import check_group_choices
from llirl.errors import ConfigError
from llirl.trainer import build_run


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> float | None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        run = build_run(cfg, run_dir)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    OmegaConf.save(cfg, run_dir / "config.yaml")
    state = run.state
    bar = tqdm(
        total=state.num_periods * state.iterations,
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

    try:
        summary = run.train(on_iteration)
    finally:
        bar.close()
    print(
        f"{summary['method']} on {summary['env']} (seed {summary['seed']}): "
        f"mean return {summary['mean_return']:.2f} +- {summary['se_return']:.2f} over "
        f"{summary['num_periods']} periods; jumpstart {summary['jumpstart_return']:.2f}, "
        f"final {summary['final_return']:.2f}; {summary['env_steps']} env steps in "
        f"{summary['wall_time_s']:.1f} s; status {summary['status']}; written to {run_dir}"
    )
    return summary["mean_return"]


CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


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
