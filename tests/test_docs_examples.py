"""The scripts the docs show run as written."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import ROOT

EXAMPLES = sorted((ROOT / "docs" / "examples").glob("*.py"))
#: What each example prints once its own checks (asserts in the script) have passed.
CLAIMS = {
    "plain_torchrl.py": "periods done: 3 of 3",
    "llirl_on_torchrl.py": "clusters per period: [1, 2, 1, 2]",
    "llirl_on_stock_parts.py": "never rewound",
}


def _run(script, *args):
    proc = subprocess.run(
        [sys.executable, str(script), *args], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_every_example_has_its_claim_checked():
    assert sorted(CLAIMS) == [p.name for p in EXAMPLES]


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs_and_its_claims_hold(script):
    assert CLAIMS[script.name] in _run(script)


@pytest.mark.parametrize("kind", ["serial", pytest.param("parallel", marks=pytest.mark.slow)])
def test_stock_parts_example_on_batched_envs(kind):
    """A SerialEnv / ParallelEnv of 4 Pendulums, the task carried in the reset tensordict."""
    out = _run(ROOT / "docs" / "examples" / "llirl_on_stock_parts.py", kind)
    assert "cluster per period:  [1, 2, 3, 2, 1, 3, 2]" in out
