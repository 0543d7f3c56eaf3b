"""Tables and figures from run directories: ``python -m pipelines.report runs=... out=...``.

``python -m pipelines.report 'runs=[multirun/2026-12-12/10-00-00,outputs/x]' out=reports/nav``
(one directory: ``runs=outputs/x``). Each directory is a run (it holds ``summary.json``) or is
searched for runs at any depth. The keys are those of ``conf/report.yaml``; the files written are
described in ``docs/report.md``. Bad input stops the command with one line naming the setting,
exit status 2, before anything is written.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from llirl.commandline import precheck
from llirl.errors import ConfigError
from llirl.report import ReportSettings, build_report


@hydra.main(version_base="1.3", config_path="../conf", config_name="report")
def main(cfg: DictConfig) -> None:
    logging.basicConfig(format="%(levelname)s: %(message)s", level=logging.WARNING)
    try:
        report = build_report(ReportSettings.from_config(cfg))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    print(report.table)
    removed = ""
    if report.removed:
        removed = f"; removed {len(report.removed)} that an earlier report wrote there"
    print(f"{report.num_runs} runs; wrote {len(report.files)} files to {report.out}{removed}")


def cli() -> None:
    """Refuses an override Hydra cannot apply (an unknown key, a value it cannot read) in one
    line with exit status 2, as the settings' own checks do, then hands over to Hydra."""
    overrides = [a for a in sys.argv[1:] if not a.startswith("-") and "=" in a]
    if "--help" not in sys.argv and "-h" not in sys.argv:
        try:
            precheck(overrides, Path(__file__).resolve().parents[1] / "conf", "report")
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            sys.exit(2)
    main()


if __name__ == "__main__":
    cli()
