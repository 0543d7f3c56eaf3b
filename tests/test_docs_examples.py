"""The scripts the docs show run as written."""

from __future__ import annotations

import re

import pytest

from tests.commands import run_python_m
from tests.conftest import ROOT

EXAMPLES = sorted((ROOT / "docs" / "examples").glob("*.py"))
#: What each example prints once its own checks (asserts in the script) have passed.
CLAIMS = {
    "plain_torchrl.py": "periods done: 3 of 3",
    "llirl_on_torchrl.py": "clusters per period: [1, 2, 1, 2]",
    "llirl_on_stock_parts.py": "never rewound",
}


def _run(script, *args):
    proc = run_python_m(None, *args, script=script, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_every_example_has_its_claim_checked():
    assert sorted(CLAIMS) == [p.name for p in EXAMPLES]


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs_and_its_claims_hold(script):
    assert CLAIMS[script.name] in _run(script)


@pytest.mark.slow  # the example itself runs in the default suite (above), on one env
@pytest.mark.parametrize("kind", ["serial", "parallel"])
def test_stock_parts_example_on_batched_envs(kind):
    """A SerialEnv / ParallelEnv of 4 Pendulums, the task carried in the reset tensordict."""
    out = _run(ROOT / "docs" / "examples" / "llirl_on_stock_parts.py", kind)
    assert "cluster per period:  [1, 2, 3, 2, 1, 3, 2]" in out


#: The calls the hand-built setup of docs/own_env.md shares with the example it lists.
LISTED_CALLS = ("Trainer", "Collector", "LifelongState", "PeriodClock", "IterationRecorder",
                "PolicyLibrary", "ClusterInferenceHook", "PolicyWriteBackHook")  # fmt: skip


def _calls(text: str, name: str) -> list[str]:
    """Every call ``name(...)`` in ``text``, comments and whitespace dropped."""
    code = re.sub(r"\s+", "", "\n".join(line.split("  #")[0] for line in text.splitlines()))
    calls = []
    for match in re.finditer(rf"(?<![\w.]){name}\(", code):
        depth, end = 0, match.end() - 1
        for end in range(match.end() - 1, len(code)):
            depth += {"(": 1, ")": -1}.get(code[end], 0)
            if depth == 0:
                break
        calls.append(code[match.start() : end + 1].replace(",)", ")"))
    return calls


def test_own_env_listing_builds_the_pieces_as_the_example_does():
    """The page's listing is not run (the example is): its constructions must be the example's."""
    page = (ROOT / "docs" / "own_env.md").read_text()
    listing = page.split("## 5. The whole setup on a stock Trainer")[1].split("```python")[1]
    listing = listing.split("```")[0]
    example = (ROOT / "docs" / "examples" / "llirl_on_stock_parts.py").read_text()
    for name in LISTED_CALLS:
        assert _calls(listing, name), name
        assert set(_calls(listing, name)) <= set(_calls(example, name)), name
