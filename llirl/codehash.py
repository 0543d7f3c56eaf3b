"""The digest of the source code a result depends on, so that a cache can tell when it is stale.

A cached result (the pre-training cache of :mod:`llirl.methods.pretrained`) is keyed by the
settings that produced it; the code that produced it matters as much. :func:`code_digest` hashes
the source of some modules of this package and of every module of it they import, at any depth
and wherever in the file the import is (function bodies too), read from the files without
importing anything. A change to any of them, a comment included, gives another digest.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from collections.abc import Iterable
from pathlib import Path

#: The package's folder and name: only its own modules are hashed (torch has its version).
PACKAGE_DIR = Path(__file__).resolve().parent
PACKAGE = PACKAGE_DIR.name


def module_file(name: str) -> Path | None:
    """The source file of the package's module ``name`` (``None`` for a name outside it)."""
    parts = name.split(".")
    if parts[0] != PACKAGE:
        return None
    base = PACKAGE_DIR.joinpath(*parts[1:])
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def module_source(name: str) -> bytes:
    """The source of the package's module ``name``."""
    path = module_file(name)
    if path is None:
        raise ValueError(f"{name} is not a module of {PACKAGE}")
    return path.read_bytes()


def imported_modules(name: str) -> set[str]:
    """The package's modules that module ``name`` imports anywhere in its source
    (``from a.b import c`` names ``a.b.c`` when that is a module, else ``a.b``)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(module_source(name))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
        else:
            continue
        found |= {n for n in names if module_file(n) is not None}
    return found


@functools.lru_cache(maxsize=64)
def _digest(modules: frozenset[str]) -> str:
    seen: set[str] = set()
    todo = [m for m in modules if module_file(m) is not None]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(imported_modules(name) - seen)
    sha = hashlib.sha256()
    for name in sorted(seen):
        sha.update(name.encode() + b"\0" + module_source(name) + b"\0")
    return sha.hexdigest()


def code_digest(modules: Iterable[str]) -> str:
    """The SHA-256 of the source of ``modules`` and of every module of the package they import,
    transitively (names outside the package are left out). Cached per process: the source of
    a running program does not change under it."""
    return _digest(frozenset(modules))


def modules_of(*objects: object) -> set[str]:
    """The package's modules that define the classes of ``objects`` and their base classes."""
    return {
        cls.__module__
        for obj in objects
        for cls in type(obj).__mro__
        if cls.__module__.split(".")[0] == PACKAGE
    }


__all__ = ["code_digest", "imported_modules", "module_file", "module_source", "modules_of"]
