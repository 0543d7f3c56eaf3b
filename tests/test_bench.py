"""The benchmark runs end to end on tiny settings and prints every figure it promises."""

from __future__ import annotations

import re

import pytest

from tests.commands import run_python_m
from tests.conftest import ROOT


def test_bench_prints_every_timing(tmp_path):
    proc = run_python_m(
        "pipelines.bench", "bench.rounds=1", "bench.iterations=1", "bench.inference_periods=2",
        "bench.baseline_iterations=1", "train.episodes=4", "bench.locomotion=[halfcheetah]",
        "bench.locomotion_rounds=1", "bench.ppo_iterations=1",
        cwd=tmp_path, env={"PYTHONPATH": str(ROOT), "PATH": ""}, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert re.search(r"policy iteration .* ratio \d+\.\d\d", out)
    assert "LLIRL period-start inference over 2 periods" in out and "start comparison ran in" in out
    assert "Adaptive policy iteration" in out and "MAML meta-iteration" in out
    assert re.search(r"halfcheetah \(m=4\): batched env .* ratio \d+\.\d\d; PPO iteration", out)


@pytest.mark.parametrize(
    ("arg", "said"),
    [
        ("bench.iteratons=3", "error: bench.iteratons: no such setting; did you mean bench.itera"),
        ("bench.rounds=x", "error: bench.rounds: Value 'x' of type 'str' could not be converted"),
        ("bench.locomotion=[dog]", "error: bench.locomotion: unknown robot 'dog'"),
    ],
)
def test_a_bad_bench_setting_is_refused_in_one_line(arg, said):
    from pipelines.bench import bench_settings

    with pytest.raises(SystemExit) as refused:
        bench_settings([arg, "seed=1"])
    assert said in str(refused.value)
    assert bench_settings(["bench.rounds=2", "seed=1"])[1] == ["seed=1"]


def test_the_bench_command_refuses_before_any_timing(tmp_path):
    proc = run_python_m("pipelines.bench", "bench.iteratons=3", cwd=tmp_path,
                        env={"PYTHONPATH": str(ROOT), "PATH": ""}, timeout=120)  # fmt: skip
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "error: bench.iteratons: no such setting" in proc.stderr
    assert list(tmp_path.iterdir()) == []
