"""A process that imports the heavy third-party packages once and forks one child per command.

Every ``python -m pipelines.lifelong ...`` a test runs would spend about 5 of its 7 seconds
importing torch, tensordict, torchrl and Hydra. This server imports them (never this project: each
command imports its own code, as a fresh interpreter does) and waits for requests. For each it forks
a child that becomes the command as ``python -m module`` (or ``python script.py``) makes it: its own
working directory, environment, ``sys.path``, standard streams (files), umask, the module (or
script) run as ``__main__`` by :mod:`runpy`, its exit status the command's. The child is a real
process: signals sent to its pid reach the command. It ends as the interpreter ends (non-daemon
threads joined, ``atexit`` handlers run, streams flushed, unreachable objects collected) but without
tearing down every module one by one, which takes about 1.3 s with torch loaded and changes nothing
a command writes. :mod:`tests.commands` is the other side.

Protocol: one JSON object per line on stdin (``id``, ``module`` or ``script``, ``argv``, ``cwd``,
``env``, ``out``, ``err``, ``umask``, ``new_session``); on stdout ``pid <id> <pid>`` once the child
exists and ``exit <id> <code>`` when it ends (``code`` as :mod:`subprocess` gives it: the negative
signal number for a signal). The server ends when stdin closes, killing any command still running.
"""

from __future__ import annotations

import atexit
import gc
import importlib
import json
import os
import random
import runpy
import select
import signal
import sys
import threading
from typing import Any

#: What the server imports once: what every command imports, none of it this project's and none
#: of it reading the environment variables a test changes per command (MuJoCo reads
#: ``MUJOCO_GL`` at import: left to the commands).
PRELOAD = (
    "numpy",
    "torch",
    "tensordict",
    "torchrl",
    "torchrl.collectors",
    "torchrl.data",
    "torchrl.envs",
    "torchrl.modules",
    "torchrl.objectives",
    "torchrl.trainers",
    "omegaconf",
    "hydra",
    "hydra.core.utils",
    "hydra._internal.utils",
)


def _reap(children: dict[int, int], replies: int, block: bool) -> None:
    while children:
        try:
            pid, status = os.waitpid(-1, 0 if block else os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        request_id = children.pop(pid, None)
        if request_id is not None:
            os.write(replies, f"exit {request_id} {os.waitstatus_to_exitcode(status)}\n".encode())


def serve() -> dict[str, Any] | None:
    """Forks a child per request until stdin closes; returns the request in a child, ``None``
    in the server once every child has ended."""
    replies = os.dup(1)
    children: dict[int, int] = {}
    pending = b""
    while True:
        readable, _, _ = select.select([0], [], [], 0.01)
        _reap(children, replies, block=False)
        if not readable:
            continue
        chunk = os.read(0, 1 << 16)
        if not chunk:
            break
        pending += chunk
        while b"\n" in pending:
            line, pending = pending.split(b"\n", 1)
            request = json.loads(line)
            pid = os.fork()
            if pid == 0:
                os.close(replies)
                return request
            children[pid] = request["id"]
            os.write(replies, f"pid {request['id']} {pid}\n".encode())
    for pid in children:  # a command still running when its test session ended
        os.kill(pid, signal.SIGKILL)
    _reap(children, replies, block=True)
    return None


def _python_path(first: str, env: dict[str, str]) -> list[str]:
    """``sys.path`` as a fresh interpreter with ``env`` would have it: ``first`` (the working
    directory for ``-m``, the script's directory for a script), then ``PYTHONPATH``, then the
    interpreter's own entries."""
    own = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    base = [p for p in sys.path[1:] if p not in own]
    given = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    return [first, *given, *base]


def become(request: dict[str, Any]) -> None:
    """Turns this child into the command's process (all but running it)."""
    if request.get("new_session"):
        os.setsid()
    if request.get("umask") is not None:
        os.umask(request["umask"])
    os.chdir(request["cwd"])
    script = request.get("script")
    first = os.path.dirname(os.path.abspath(script)) if script else request["cwd"]
    sys.path[:] = _python_path(first, request["env"])
    os.environ.clear()
    os.environ.update(request["env"])
    streams = [
        os.open(os.devnull, os.O_RDONLY),
        os.open(request["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644),
        os.open(request["err"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644),
    ]
    for target, fd in enumerate(streams):
        os.dup2(fd, target)
        os.close(fd)
    sys.argv = [script or request["module"], *request["argv"]]  # runpy sets a module's path
    random.seed()  # a fresh interpreter draws these from the OS, not from the server's state
    import numpy as np

    np.random.seed()


def _exit_code(code: object) -> int:
    """The exit status ``raise SystemExit(code)`` gives a Python process."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def run(module: str | None, script: str | None) -> None:
    """Runs ``module`` as ``python -m`` does (or ``script`` as ``python script``) and ends the
    process with its exit status."""
    interrupted = False
    try:
        if script is not None:
            runpy.run_path(script, run_name="__main__")
        else:
            runpy.run_module(str(module), run_name="__main__", alter_sys=True)
        code = 0
    except SystemExit as stop:
        code = _exit_code(stop.code)
    except BaseException as error:  # as the interpreter reports an uncaught one
        sys.excepthook(type(error), error, error.__traceback__)
        interrupted, code = isinstance(error, KeyboardInterrupt), 1
    threading._shutdown()  # type: ignore[attr-defined]
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    gc.collect()
    if interrupted:  # Python ends on an uncaught KeyboardInterrupt by the signal itself
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    os._exit(code)


def main() -> None:
    for name in PRELOAD:
        importlib.import_module(name)
    request = serve()
    if request is None:
        return
    become(request)
    run(request.get("module"), request.get("script"))


if __name__ == "__main__":
    main()
