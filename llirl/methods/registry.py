"""The lifelong methods the project ships, by the name ``method=<name>`` selects.

One list for everything that goes over the methods: the tests that run every method (resume,
sweeps, locomotion), the check that each has its config in ``conf/method/`` building its class,
and the docs. Each name is written once, in its class (``name``, what ``summary.json`` says) and
in its config (``name:``, the Hydra choice); this list holds the classes only. Configs in
``conf/method/`` that are not listed here are variants of a listed method (``llirl_trunk`` is
LLIRL with other settings): they build its class and name their own config.
"""

from __future__ import annotations

from llirl.methods.adaptive import Adaptive
from llirl.methods.base import LifelongMethod
from llirl.methods.ca import ContinualAdaptation
from llirl.methods.llirl import LLIRL
from llirl.methods.maml import MAML
from llirl.methods.robust import Robust

#: ``method=`` name -> its class; the paper's methods first, in the order of its tables
#: (the report's, ``llirl.report.paper.PAPER_METHODS``; a test holds the two together).
METHODS: dict[str, type[LifelongMethod]] = {
    cls.name: cls for cls in (ContinualAdaptation, Robust, Adaptive, MAML, LLIRL)
}


def method_class(name: str) -> type[LifelongMethod]:
    """The class of method ``name``."""
    try:
        return METHODS[name]
    except KeyError:
        raise KeyError(f"unknown method {name!r}; the methods are {sorted(METHODS)}") from None


__all__ = ["METHODS", "method_class"]
