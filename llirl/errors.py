"""Errors raised for bad user input.

A single exception type for configuration problems lets the command line report them in one line
(the setting, the value, what is allowed) instead of a traceback, and lets tests match on it.
"""

from __future__ import annotations


class ConfigError(ValueError):
    """A setting has a value the run cannot use.

    Args:
        key: the dotted name of the setting, as typed on the command line (``train.episodes``).
        message: what is wrong and what is allowed.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(f"{key}: {message}")
