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


class NumericalError(RuntimeError):
    """A quantity of the run became non-finite (NaN or infinite).

    Args:
        quantity: what went bad (``train/loss``, ``policy parameters``, ...).
        period: the 1-based period, when known.
        iteration: the 1-based iteration within the period, when known.
    """

    def __init__(self, quantity: str, period: int | None = None, iteration: int | None = None):
        self.quantity, self.period, self.iteration = quantity, period, iteration
        where = "".join(
            [f" in period {period}" if period is not None else "",
             f", iteration {iteration}" if iteration is not None else ""]
        )  # fmt: skip
        super().__init__(f"non-finite {quantity}{where}; the last complete period is kept")


class RunInterrupted(Exception):
    """The run was asked to stop (SIGINT or SIGTERM) and stopped after an iteration."""


class MissingKeyError(KeyError):
    """A batch lacks entries a piece reads (a ``KeyError`` whose text is the plain message).

    Args:
        who: the piece that reads them.
        missing: the missing keys, as written (``"action"``, ``("next", "reward")``).
        present: the keys the batch has.
    """

    def __init__(self, who: str, missing: list[str], present: list[str]) -> None:
        self.who, self.missing = who, missing
        self.message = (
            f"{who} needs the batch entries {', '.join(missing)}; the batch has "
            f"{', '.join(present) or 'none'}"
        )
        super().__init__(self.message)

    def __str__(self) -> str:
        return self.message
