"""The lifelong methods the project ships, by the name ``method=<name>`` selects.

One list for everything that goes over the methods: the configs in ``conf/method/`` (a test
checks that each name has its file and that the file builds this class), the tests that run every
method (resume, sweeps, locomotion), and the docs. LLIRL's variants (``llirl_holdout``,
``llirl_literal``, ...) are configs of the ``llirl`` class, listed in :data:`LLIRL_VARIANTS`.
"""

from __future__ import annotations

import importlib

#: ``method=`` name -> the class it builds; the paper's methods first, in the order of its tables
#: (the report's, ``llirl.report.paper.PAPER_METHODS``; a test holds the two together).
METHODS: dict[str, str] = {
    "ca": "llirl.methods.ca.ContinualAdaptation",
    "robust": "llirl.methods.robust.Robust",
    "adaptive": "llirl.methods.adaptive.Adaptive",
    "maml": "llirl.methods.maml.MAML",
    "llirl": "llirl.methods.llirl.LLIRL",
}
#: Configs of LLIRL with other settings, each documented in docs/methods/llirl.md.
LLIRL_VARIANTS: tuple[str, ...] = (
    "llirl_holdout",
    "llirl_literal",
    "llirl_trunk",
)


def method_class(name: str) -> type:
    """The class of method ``name`` (imported on demand)."""
    try:
        path = METHODS[name]
    except KeyError:
        raise KeyError(f"unknown method {name!r}; the methods are {sorted(METHODS)}") from None
    module, _, attr = path.rpartition(".")
    cls: type = getattr(importlib.import_module(module), attr)
    return cls


__all__ = ["LLIRL_VARIANTS", "METHODS", "method_class"]
