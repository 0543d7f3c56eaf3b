"""Lifelong methods behind one interface (:class:`LifelongMethod`)."""

from llirl.methods.adaptive import Adaptive
from llirl.methods.base import LifelongMethod
from llirl.methods.ca import ContinualAdaptation
from llirl.methods.library import PolicyLibrary
from llirl.methods.llirl import LLIRL
from llirl.methods.llirl_hooks import ClusterInferenceHook, PolicyWriteBackHook
from llirl.methods.maml import MAML
from llirl.methods.pretrained import PretrainedRestart
from llirl.methods.robust import Robust

__all__ = [
    "LLIRL",
    "MAML",
    "Adaptive",
    "ClusterInferenceHook",
    "ContinualAdaptation",
    "LifelongMethod",
    "PolicyLibrary",
    "PolicyWriteBackHook",
    "PretrainedRestart",
    "Robust",
]
