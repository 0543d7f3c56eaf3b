"""The project's lifelong run: built from a configuration, trained on torchrl's ``Trainer``.

The period hooks it is made of live in :mod:`llirl.periods`; the methods in :mod:`llirl.methods`.
:func:`run_llirl` is LLIRL's period loop written out without hooks (:mod:`llirl.trainer.reference`).
"""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.trainer.build import build_run
    from llirl.trainer.lifelong import LifelongRun
    from llirl.trainer.reference import ReferenceResult, run_llirl

_EXPORTS = {
    "LifelongRun": "llirl.trainer.lifelong",
    "build_run": "llirl.trainer.build",
    "ReferenceResult": "llirl.trainer.reference",
    "run_llirl": "llirl.trainer.reference",
}
__all__ = [
    "LifelongRun",
    "ReferenceResult",
    "build_run",
    "run_llirl",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
