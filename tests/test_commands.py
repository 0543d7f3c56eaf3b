"""The tests' command server gives a command what ``python -m`` gives it, measured side by side."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from tests.commands import python_m, run_python_m

#: A script that says what it was given, then ends as its first argument asks.
PROBE = textwrap.dedent(
    """
    import json, os, sys
    print(json.dumps({
        "argv": sys.argv[1:], "cwd": os.getcwd(), "name": __name__, "path0": sys.path[0],
        "probe": os.environ.get("PROBE"), "umask": oct(os.umask(0)),
        "llirl": any(m == "llirl" or m.startswith("llirl.") for m in sys.modules),
    }), flush=True)
    print("to stderr", file=sys.stderr)
    how = sys.argv[1]
    if how == "raise":
        raise RuntimeError("boom")
    if how == "sleep":
        import time
        time.sleep(60)
    sys.exit({"code": 3, "message": "refused", "none": None}[how])
    """
)


@pytest.fixture
def probe(tmp_path):
    (tmp_path / "probe_module.py").write_text(PROBE)
    return tmp_path


def both(probe, *args: str) -> tuple[subprocess.CompletedProcess, subprocess.CompletedProcess]:
    env = {**os.environ, "PROBE": "yes", "PYTHONPATH": str(probe)}
    real = subprocess.run([sys.executable, "-m", "probe_module", *args], cwd=probe, env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    forked = run_python_m("probe_module", *args, cwd=probe, env=env, timeout=120)
    return real, forked


@pytest.mark.parametrize("how", ["code", "message", "none", "raise"])
def test_a_command_sees_and_ends_as_under_python_m(probe, how):
    real, forked = both(probe, how, "x=1")
    assert forked.returncode == real.returncode
    assert forked.stdout == real.stdout  # argv, cwd, __main__, sys.path[0], env, umask alike
    assert '"llirl": false' in forked.stdout  # the project's code is the command's to import
    if how == "raise":
        assert (
            forked.stderr.splitlines()[-1] == real.stderr.splitlines()[-1] == ("RuntimeError: boom")
        )
    else:
        assert forked.stderr == real.stderr


def test_a_signal_reaches_the_command_and_its_status_says_so(probe):
    command = python_m("probe_module", "sleep", cwd=probe,
                       env={**os.environ, "PYTHONPATH": str(probe)})  # fmt: skip
    while '"argv"' not in command.stdout.read():
        assert command.poll() is None, command.stderr.read()
        time.sleep(0.01)
    command.send_signal(signal.SIGTERM)
    assert command.wait(timeout=60) == -signal.SIGTERM
    running = python_m("probe_module", "sleep", cwd=probe,
                       env={**os.environ, "PYTHONPATH": str(probe)})  # fmt: skip
    with pytest.raises(subprocess.TimeoutExpired):
        running.wait(timeout=0.2)
    running.kill()
    assert running.wait(timeout=60) == -signal.SIGKILL
