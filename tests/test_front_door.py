"""The command line's front door: every mistake refused in one line before work starts, no run
replaced unless asked, the run's lines in its log, strict JSON."""

from __future__ import annotations

import json
import math

import pytest

from llirl.commandline import normalize_overrides, precheck
from llirl.errors import ConfigError
from llirl.rundir import strict_json
from pipelines.lifelong import help_text
from tests.conftest import CONF, TINY
from tests.test_cli import lifelong

QUICK = [*TINY, "eval.every=0", "progress=false"]


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["+train.iteratons=3"], "train.iteratons: no such setting, so +train.iteratons= would be "
         "saved but never read; did you mean train.iterations?"),
        (["train.iteratons=3"], "train.iteratons: no such setting; did you mean train.iterations?"),
        (["+seeed=1"], "seeed: no such setting"),
        (["train.iterations=abc"], "train.iterations: expected an integer, got 'abc'"),
        (["env.horizon=3.5"], "env.horizon: expected an integer, got '3.5'"),
        (["progress=maybe"], "progress: expected true or false, got 'maybe'"),
        (["seed=0,1,abc"], "seed: expected an integer, got 'abc'"),  # every swept value
        (["env=locomotion/hopper_vel", "env.velocity_rang=[0,1]"],
         "env.velocity_rang: no such setting; did you mean env.velocity_range?"),
        (["seed=[1"], "seed: cannot be read in 'seed=[1'"),
        # a node the method lacks is named by the key typed below it
        (["method=ca", "method.mixture.resolution=0.1"],
         "method.mixture.resolution: no such setting"),
        # a sweep over methods meets a setting of one of them: the run, and who has it
        (["method=llirl,ca", "method.zeta=0.1"], "method.zeta: no such setting with "
         "method=ca (method=llirl has it): a sweep runs every combination"),
        (["method=ca,llirl", "seed=0,1", "method.mixture.resolution=0.1,0.2"],
         "method.mixture.resolution: no such setting with method=ca (method=llirl has it)"),
        # a typo no option has is a typo, sweep or not
        (["method=llirl,ca", "method.zetaa=0.1"],
         "method.zetaa: no such setting; did you mean method.zeta?"),
    ],
)  # fmt: skip
def test_precheck_refuses_in_one_line_naming_the_setting(overrides, message):
    with pytest.raises(ConfigError) as info:
        precheck(overrides, CONF, "config")
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


def test_precheck_lets_through_what_hydra_and_the_schemas_know():
    configs = precheck(
        ["+experiment=paper_nav_goal", "++train.iterations=3", "seed=0,1", "hydra.run.dir=x",
         "hydra/launcher=joblib", "method.mixture.noise_dof=inf"], CONF, "config",
    )  # fmt: skip
    assert [c.seed for c in configs] == [0, 1]  # the first values, then each further one
    assert configs[0].train.iterations == 3 and math.isinf(configs[0].method.mixture.noise_dof)


def test_yaml_spelling_of_infinity_works_on_the_command_line():
    assert normalize_overrides(["method.mixture.noise_dof=.inf", "x=-.Inf", "y=.5"]) == [
        "method.mixture.noise_dof=inf", "x=-inf", "y=.5"
    ]  # fmt: skip


def test_strict_json_writes_null_for_nan_and_infinities():
    text = strict_json({"a": float("nan"), "b": [1.0, float("-inf")], "c": (float("inf"),)})
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": [None]}
    assert "NaN" not in text and "Infinity" not in text


def test_help_lists_the_real_choices_and_the_common_keys():
    text = help_text(CONF)
    assert "schema" not in text
    assert "navigation/goal" in text and "method/mixture" in text and "paper_nav_goal" in text
    for key in ("train.iterations", "method.mixture.resolution", "overwrite"):
        assert key in text


def test_typo_and_bad_values_are_refused_before_any_directory_exists(tmp_path):
    run_dir = tmp_path / "run"
    for args, text in (
        (["+train.iteratons=3"], "did you mean train.iterations?"),
        (["train.iterations=abc"], "error: train.iterations: expected an integer, got 'abc'"),
        (["seed=-1"], "error: seed: must be >= 0, got -1"),
    ):
        proc = lifelong(*QUICK, *args, f"hydra.run.dir={run_dir}")
        assert proc.returncode == 2, proc.stderr
        assert text in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert not run_dir.exists()
    proc = lifelong(*QUICK, "schedule.tasks_file=/nonexistent.csv", f"hydra.run.dir={run_dir}")
    assert proc.returncode == 2 and "schedule.tasks_file" in proc.stderr, proc.stderr
    assert not run_dir.exists()  # a refusal after Hydra made the directory removes it again


def test_a_run_directory_is_not_replaced_unless_asked(tmp_path):
    first = lifelong(*QUICK, f"hydra.run.dir={tmp_path}")
    assert first.returncode == 0, first.stderr
    before = (tmp_path / "returns.npy").read_bytes()
    proc = lifelong(*QUICK, "seed=1", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2
    assert (
        f"{tmp_path} holds a run that is complete (llirl on navigation/goal, seed 0, 2 of 2 "
        "periods); start it over with overwrite=true" in proc.stderr
    )
    assert (tmp_path / "returns.npy").read_bytes() == before
    proc = lifelong(*QUICK, "train.iterations=4", "resume=true", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2 and "train.iterations: 3 -> 4" in proc.stderr, proc.stderr
    proc = lifelong(*QUICK, "seed=1", "overwrite=true", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["seed"] == 1
    log = (tmp_path / "lifelong.log").read_text()
    assert "holds a run that is complete" in log and log.count("mean return") == 2


def test_the_report_command_refuses_an_unknown_key_in_one_line(tmp_path):
    from tests.commands import run_python_m

    proc = run_python_m("pipelines.report", f"runs={tmp_path}", "bootstrp=3", timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: bootstrp: no such setting; did you mean bootstrap?"


def test_each_inference_record_says_how_near_the_other_decision_was(tmp_path):
    from llirl.trainer import build_run
    from tests.conftest import compose_config

    cfg = compose_config(*TINY, "eval.every=0", "schedule=recurring", "schedule.num_tasks=2",
                         "schedule.num_periods=4")  # fmt: skip
    build_run(cfg, tmp_path).train()
    records = [json.loads(line) for line in (tmp_path / "clusters.jsonl").read_text().splitlines()]
    assert records[0]["new_cluster_lead"] is None and records[0]["new_cluster_needs"] is None
    for r in records[1:]:  # a new cluster exactly when its lead exceeds what the prior asks
        assert r["expanded"] == (r["new_cluster_lead"] > r["new_cluster_needs"])
