"""The project's lifelong run: built from a configuration, trained on torchrl's ``Trainer``.

The period hooks it is made of live in :mod:`llirl.periods`; the methods in :mod:`llirl.methods`.
"""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.trainer.build import build_run
    from llirl.trainer.lifelong import LifelongRun

_EXPORTS = {
    "LifelongRun": "llirl.trainer.lifelong",
    "build_run": "llirl.trainer.build",
}
__all__ = [
    "LifelongRun",
    "build_run",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
