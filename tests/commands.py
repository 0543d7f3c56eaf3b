"""The package's commands run as a user runs them, each in a process of its own, started fast.

``python_m("pipelines.lifelong", *args)`` is ``subprocess.Popen([sys.executable, "-m",
"pipelines.lifelong", *args])`` with the same handle (``pid``, ``poll``, ``wait``,
``communicate``, ``send_signal``, ``kill``, ``returncode``, ``stdout.read()``,
``stderr.read()``), and ``run_python_m`` is ``subprocess.run(..., capture_output=True,
text=True)``. The process is forked from :mod:`tests.zygote`, which has imported torch, torchrl
and Hydra once per test worker, so a command costs its own work and not 5 s of imports;
``python_m(None, *args, script=path)`` is ``python path *args``. What a
command sees is what ``python -m`` gives it (module as ``__main__``, argv, working directory,
environment, ``sys.path``, streams, exit status); tests of what a fresh interpreter imports use
:mod:`subprocess` directly.
"""

from __future__ import annotations

import atexit
import itertools
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Mapping
from pathlib import Path

from tests.conftest import ROOT


class _Zygote:
    """The server process of this test worker and the thread that reads its replies."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.zygote"], cwd=ROOT, stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True, bufsize=1,
        )  # fmt: skip
        self.outputs = Path(tempfile.mkdtemp(prefix="llirl-commands-"))
        self.ids = itertools.count()
        self.send = threading.Lock()
        self.changed = threading.Condition()
        self.pids: dict[int, queue.Queue[int]] = {}
        self.exits: dict[int, int] = {}
        self.gone = False
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            kind, request_id, value = line.split()
            if kind == "pid":
                self.pids[int(request_id)].put(int(value))
            else:
                with self.changed:
                    self.exits[int(request_id)] = int(value)
                    self.changed.notify_all()
        with self.changed:
            self.gone = True
            self.changed.notify_all()

    def start(self, request: dict) -> tuple[int, int]:
        request_id = next(self.ids)
        self.pids[request_id] = queue.Queue()
        assert self.proc.stdin is not None
        with self.send:
            self.proc.stdin.write(json.dumps({**request, "id": request_id}) + "\n")
            self.proc.stdin.flush()
        return request_id, self.pids[request_id].get(timeout=120)

    def exit_code(self, request_id: int, timeout: float | None) -> int | None:
        with self.changed:
            self.changed.wait_for(lambda: request_id in self.exits or self.gone, timeout)
            if request_id not in self.exits and self.gone:
                raise RuntimeError("the command server (tests/zygote.py) ended")
            return self.exits.get(request_id)

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self.outputs, ignore_errors=True)  # the commands' captured streams


_zygote: _Zygote | None = None


def _server() -> _Zygote:
    global _zygote
    if _zygote is None or _zygote.proc.poll() is not None:
        _zygote = _Zygote()
        atexit.register(_zygote.close)
    return _zygote


class _Output:
    """A command's captured stream, read from its file (``proc.stderr.read()``)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def read(self) -> str:
        return self.path.read_text(errors="replace") if self.path.exists() else ""


class Command:
    """The handle of a started command, as :class:`subprocess.Popen`'s."""

    def __init__(self, args: list[str], request_id: int, pid: int, out: Path, err: Path) -> None:
        self.args = args
        self.pid = pid
        self.returncode: int | None = None
        self.stdout = _Output(out)
        self.stderr = _Output(err)
        self._id = request_id

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = _server().exit_code(self._id, timeout=0)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            self.returncode = _server().exit_code(self._id, timeout)
            if self.returncode is None:
                raise subprocess.TimeoutExpired(self.args, timeout or 0)
        return self.returncode

    def communicate(self, timeout: float | None = None) -> tuple[str, str]:
        self.wait(timeout)
        return self.stdout.read(), self.stderr.read()

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def python_m(
    module: str | None,
    *args: str,
    script: Path | str | None = None,
    cwd: Path | str = ROOT,
    env: Mapping[str, str] | None = None,
    umask: int | None = None,
    start_new_session: bool = False,
) -> Command:
    """Starts ``python -m module *args`` (see the module's docstring)."""
    server = _server()
    out, err = (Path(tempfile.mkstemp(dir=server.outputs, suffix=s)[1]) for s in (".out", ".err"))
    request = {
        "module": module, "script": None if script is None else str(script),
        "argv": list(args), "cwd": str(cwd),
        "env": dict(os.environ if env is None else env), "out": str(out), "err": str(err),
        "umask": umask, "new_session": start_new_session,
    }  # fmt: skip
    request_id, pid = server.start(request)
    command = [str(script)] if script is not None else ["-m", str(module)]
    return Command([sys.executable, *command, *args], request_id, pid, out, err)


def run_python_m(
    module: str | None, *args: str, timeout: float | None = None, **kwargs
) -> subprocess.CompletedProcess:
    """Runs ``python -m module *args`` to its end: ``subprocess.run`` with ``capture_output``
    and ``text``; on a timeout the command is killed and :class:`subprocess.TimeoutExpired`
    raised."""
    command = python_m(module, *args, **kwargs)
    try:
        out, err = command.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        command.kill()
        command.wait()
        raise
    return subprocess.CompletedProcess(command.args, command.returncode, out, err)
