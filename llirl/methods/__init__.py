"""Lifelong methods behind one interface (:class:`LifelongMethod`)."""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.methods.adaptive import Adaptive
    from llirl.methods.base import LifelongMethod
    from llirl.methods.ca import ContinualAdaptation
    from llirl.methods.library import PolicyLibrary
    from llirl.methods.llirl import LLIRL
    from llirl.methods.llirl_hooks import ClusterInferenceHook, PolicyWriteBackHook
    from llirl.methods.maml import MAML
    from llirl.methods.pretrained import PretrainedRestart
    from llirl.methods.registry import METHODS, method_class
    from llirl.methods.robust import Robust

_EXPORTS = {
    "Adaptive": "llirl.methods.adaptive",
    "ClusterInferenceHook": "llirl.methods.llirl_hooks",
    "ContinualAdaptation": "llirl.methods.ca",
    "LLIRL": "llirl.methods.llirl",
    "METHODS": "llirl.methods.registry",
    "LifelongMethod": "llirl.methods.base",
    "MAML": "llirl.methods.maml",
    "PolicyLibrary": "llirl.methods.library",
    "PolicyWriteBackHook": "llirl.methods.llirl_hooks",
    "PretrainedRestart": "llirl.methods.pretrained",
    "Robust": "llirl.methods.robust",
    "method_class": "llirl.methods.registry",
}
__all__ = [
    "LLIRL",
    "MAML",
    "METHODS",
    "Adaptive",
    "ClusterInferenceHook",
    "ContinualAdaptation",
    "LifelongMethod",
    "PolicyLibrary",
    "PolicyWriteBackHook",
    "PretrainedRestart",
    "Robust",
    "method_class",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
