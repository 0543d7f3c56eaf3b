"""Metric logging: the same names and steps through the CSV, TensorBoard and W&B loggers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from llirl.errors import RunInterrupted
from llirl.periods import metrics as names
from llirl.periods.metrics import METRICS, flat_hparams
from llirl.trainer import build_run
from tests.commands import run_python_m
from tests.conftest import ROOT, compose_config

PERIODS, ITERATIONS = 2, 3
#: A tiny LLIRL run: the sizes of ``TINY`` with a small environment model; the logger is chosen
#: by each test.
RUN = [f"schedule.num_periods={PERIODS}", f"train.iterations={ITERATIONS}", "train.episodes=4",
       "method=llirl", "progress=false"]  # fmt: skip
ITERATION_STEPS = list(range(PERIODS * ITERATIONS))
PERIOD_STEPS = [p * ITERATIONS for p in range(PERIODS)]
ALL_METRICS = [m.name for m in METRICS]


def expected_steps(name: str) -> list[int]:
    return ITERATION_STEPS if name in names.ITERATION_METRICS else PERIOD_STEPS


def csv_steps(run_dir: Path, name: str) -> list[int]:
    path = run_dir / "logs" / "scalars" / f"{name}.csv"
    header, *rows = path.read_text().splitlines()
    assert header == "step,value", path  # one header row, even after a resume
    return [int(float(line.split(",")[0])) for line in rows]


def test_metric_names_are_unique_prefixed_and_documented():
    assert len(set(ALL_METRICS)) == len(ALL_METRICS)
    assert all(n.split("/")[0] in ("train", "lifelong", "time") for n in ALL_METRICS)
    docs = (ROOT / "docs" / "configuration.md").read_text()
    assert all(f"`{n}`" in docs for n in ALL_METRICS)


def test_flat_hparams_keeps_scalars_and_writes_lists_as_text():
    flat = flat_hparams({"a": {"b": 1, "c": [2, 3], "d": None}, "e": "x", "f": True})
    assert flat == {"a.b": 1, "a.c": "[2, 3]", "a.d": None, "e": "x", "f": True}


def interrupt_in_the_second_period(run_dir: Path, *overrides: str):
    """Builds the tiny run and stops it at the first iteration of its second period."""
    run = build_run(compose_config(*RUN, *overrides), run_dir)

    def stop(metrics: dict[str, float]) -> None:
        if metrics[names.LIFELONG_PERIOD] == 1:
            run.request_stop()

    with pytest.raises(RunInterrupted):
        run.train(stop)
    return run


def test_csv_logs_every_metric_once_per_step(tmp_path):
    run = build_run(compose_config(*RUN, "logger=csv"), tmp_path)
    run.train()
    for name in ALL_METRICS:
        assert csv_steps(tmp_path, name) == expected_steps(name), name
    hparams = (tmp_path / "logs" / "texts" / "hparams0.txt").read_text()
    assert "method.name: llirl" in hparams and "train.iterations: 3" in hparams
    # the timings are wall-clock seconds: positive, and a period outlasts its iterations
    rows = (tmp_path / "logs" / "scalars" / f"{names.TIME_PERIOD}.csv").read_text().splitlines()[1:]
    period_s = [float(r.split(",")[1]) for r in rows]
    rows = (
        (tmp_path / "logs" / "scalars" / f"{names.TIME_ITERATION}.csv").read_text().splitlines()[1:]
    )
    iteration_s = [float(r.split(",")[1]) for r in rows]
    assert all(t > 0 for t in iteration_s + period_s)
    assert period_s[0] >= sum(iteration_s[:ITERATIONS])


def test_every_iteration_of_a_period_is_on_disk_when_its_checkpoint_is_written(
    tmp_path, monkeypatch
):
    """A run killed right after a checkpoint has logged every iteration the checkpoint holds."""
    import llirl.trainer.store as store

    seen: list[int] = []
    save = store.save_checkpoint

    def recording_save(run_dir, state, **kwargs):
        seen.append(len(csv_steps(run_dir, names.TRAIN_RETURN)))
        save(run_dir, state, **kwargs)

    monkeypatch.setattr(store, "save_checkpoint", recording_save)
    build_run(compose_config(*RUN, "logger=csv"), tmp_path).train()
    assert seen == [ITERATIONS * (p + 1) for p in range(PERIODS)]


def test_resumed_run_logs_each_step_once(tmp_path):
    """Stopped in the middle of the second period, then resumed: no CSV row appears twice."""
    interrupt_in_the_second_period(tmp_path, "logger=csv")
    assert csv_steps(tmp_path, names.LIFELONG_NUM_CLUSTERS) == PERIOD_STEPS  # period 2 started
    resumed = build_run(compose_config(*RUN, "logger=csv", "resume=true"), tmp_path)
    assert resumed.resume()
    assert resumed.train()["status"] == "complete"
    for name in ALL_METRICS:
        assert csv_steps(tmp_path, name) == expected_steps(name), name


def test_tensorboard_writes_event_files_with_the_metric_names(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = build_run(compose_config(*RUN, "logger=tensorboard"), tmp_path)
    run.train()
    run.logger.close()
    logs = tmp_path / "logs"
    assert list(logs.glob("events.out.tfevents.*"))
    events = EventAccumulator(str(logs))
    events.Reload()
    assert set(events.Tags()["scalars"]) >= set(ALL_METRICS)
    for name in ALL_METRICS:
        assert [e.step for e in events.Scalars(name)] == expected_steps(name), name
    returns = [e.value for e in events.Scalars(names.TRAIN_RETURN)]
    assert returns == pytest.approx(run.state.returns.reshape(-1).tolist())
    # the configuration as hparams: torchrl writes them into a sub-folder of the log folder
    assert list(logs.glob("*/events.out.tfevents.*"))


def test_resumed_tensorboard_run_shows_each_step_once(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = interrupt_in_the_second_period(tmp_path, "logger=tensorboard")
    run.logger.close()
    resumed = build_run(compose_config(*RUN, "logger=tensorboard", "resume=true"), tmp_path)
    assert resumed.resume()
    resumed.train()
    resumed.logger.close()
    events = EventAccumulator(str(tmp_path / "logs"))
    events.Reload()
    for name in ALL_METRICS:
        assert [e.step for e in events.Scalars(name)] == expected_steps(name), name
    returns = [e.value for e in events.Scalars(names.TRAIN_RETURN)]
    assert returns == pytest.approx(resumed.state.returns.reshape(-1).tolist())


def wandb_env(tmp_path: Path) -> dict[str, str]:
    """An environment in which W&B works offline, silently, and only inside ``tmp_path``."""
    home = tmp_path / "wandb_home"
    env = {k: v for k, v in os.environ.items() if not k.startswith("WANDB_")}
    return env | {
        "WANDB_MODE": "offline",
        "WANDB_DIR": str(home / "dir"),
        "WANDB_CACHE_DIR": str(home / "cache"),
        "WANDB_CONFIG_DIR": str(home / "config"),
        "WANDB_DATA_DIR": str(home / "data"),
        "WANDB_ARTIFACT_DIR": str(home / "artifacts"),
        "WANDB_SILENT": "true",
        "WANDB_CONSOLE": "off",
        "WANDB_DISABLE_GIT": "true",
        "WANDB_DISABLE_CODE": "true",
        "WANDB_ERROR_REPORTING": "false",
        "WANDB_X_DISABLE_STATS": "true",
        "HYDRA_FULL_ERROR": "0",
    }


def test_wandb_offline_run_writes_its_files_under_the_run_dir(tmp_path):
    pytest.importorskip("wandb")
    run_dir = tmp_path / "run"
    proc = run_python_m("pipelines.lifelong", *RUN, "logger=wandb", "logger.group=tests",
                        "logger.tags=[tiny]", f"hydra.run.dir={run_dir}", env=wandb_env(tmp_path),
                        timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    offline = list((run_dir / "wandb").glob("offline-run-*"))
    assert len(offline) == 1
    records = list(offline[0].glob("run-*.wandb"))
    assert len(records) == 1
    # The run's record log is protobuf, whose strings are stored as they are: every metric name
    # and the logged configuration are in it.
    data = records[0].read_bytes()
    for name in [*ALL_METRICS, "navigation/goal", "tests", "tiny"]:
        assert name.encode() in data, name


def test_a_missing_logger_package_is_a_config_error(tmp_path, monkeypatch):
    import torchrl.record.loggers.wandb as torchrl_wandb

    from llirl.errors import ConfigError

    monkeypatch.setattr(torchrl_wandb, "_has_wandb", False)
    with pytest.raises(ConfigError, match=r"logger.*pip install"):
        build_run(compose_config(*RUN, "logger=wandb"), tmp_path)
    assert not list(tmp_path.iterdir())  # nothing written
