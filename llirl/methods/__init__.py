"""Lifelong methods behind one interface (:class:`LifelongMethod`)."""

from llirl.methods.base import LifelongMethod
from llirl.methods.ca import ContinualAdaptation

__all__ = ["ContinualAdaptation", "LifelongMethod"]
