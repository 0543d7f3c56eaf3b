"""The protocol of a run: T periods, iterations per period, episodes per iteration.

Two runs of one method on one environment are seeds of one experiment only when they were made
the same way; a mean over a run of 50 periods x 100 iterations and one of 10 x 10 is no number
of either. Every table row therefore names its protocol, rows are keyed by it
(:func:`llirl.report.groups.group_runs`), and :func:`pooled_protocol`, which every row's
construction goes through, refuses runs of different protocols with an error that names them.
The values are those ``summary.json`` records (what the run did, even where ``config.yaml``
says ``null``: T from a tasks file), else the configuration's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from llirl.errors import ConfigError
from llirl.report.runs import Run

#: The protocol's settings: the dotted configuration key -> the ``summary.json`` key.
PROTOCOL_SETTINGS: dict[str, str] = {
    "schedule.num_periods": "num_periods",
    "train.iterations": "iterations",
    "train.episodes": "episodes",
}
#: The columns every CSV row of the report carries: the protocol, then the number of seeds.
PROTOCOL_COLUMNS: tuple[str, ...] = ("num_periods", "iterations", "episodes", "n")
#: What :meth:`Protocol.short` lists, for the captions of the Markdown tables.
SHORT_MEANING = "T periods x iterations per period x episodes per iteration"
#: How many runs an error names of each protocol before it counts the rest.
_NAMED_RUNS = 3


@dataclass(frozen=True)
class Protocol:
    """How a run was made. ``None``: the run's files do not say.

    Args:
        num_periods: T, the periods of the schedule.
        iterations: policy-gradient iterations per period.
        episodes: episodes per iteration.
    """

    num_periods: int | None
    iterations: int | None
    episodes: int | None

    def text(self) -> str:
        """``50 periods x 100 iterations x 16 episodes``: for messages, unambiguous alone."""
        return " x ".join(
            f"{_show(v)} {unit}"
            for v, unit in zip(self.values(), ("periods", "iterations", "episodes"), strict=True)
        )

    def short(self) -> str:
        """``50 x 100 x 16``: for a table column whose caption says what the numbers are."""
        return " x ".join(_show(v) for v in self.values())

    def values(self) -> tuple[int | None, int | None, int | None]:
        return self.num_periods, self.iterations, self.episodes

    def columns(self) -> dict[str, int | None]:
        """The protocol's CSV columns (blank where unknown)."""
        return dict(zip(PROTOCOL_COLUMNS[:3], self.values(), strict=True))

    def sort_key(self) -> tuple[int, int, int]:
        """Orders rows of one method by protocol, unknown values first."""
        a, b, c = (-1 if v is None else v for v in self.values())
        return a, b, c


def _show(value: int | None) -> str:
    return "?" if value is None else str(value)


def _as_int(value: Any) -> int | None:
    """An integer setting, or ``None`` for a missing, ``null`` or non-integer one."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return None


def _config_value(config: dict[str, Any] | None, dotted: str) -> Any:
    node: Any = config
    for part in dotted.split("."):
        if not isinstance(node, dict):
            return None
        node = node.get(part)
    return node


def run_protocol(run: Run) -> Protocol:
    """The protocol of one run, from ``summary.json``, else from its ``config.yaml``."""
    values = [
        _as_int(run.summary[key] if key in run.summary else _config_value(run.config, dotted))
        for dotted, key in PROTOCOL_SETTINGS.items()
    ]
    return Protocol(*values)


class ProtocolMismatch(ConfigError):
    """Runs of different protocols were to be pooled into one row (a ``runs`` error).

    Args:
        by_protocol: the runs of each protocol.
    """

    def __init__(self, by_protocol: dict[Protocol, list[Run]]) -> None:
        self.by_protocol = by_protocol
        first = next(iter(by_protocol.values()))[0]
        parts = [f"{_paths(runs)} ({protocol.text()})" for protocol, runs in by_protocol.items()]
        super().__init__(
            "runs",
            f"{first.method} on {first.env}: runs of different protocols cannot be pooled: "
            f"{' and '.join(parts)}. A mean over different numbers of periods, iterations or "
            "episodes is no result of either; report each protocol as a row of its own",
        )


def _paths(runs: Sequence[Run]) -> str:
    named = ", ".join(str(r.path) for r in runs[:_NAMED_RUNS])
    rest = len(runs) - _NAMED_RUNS
    return f"{named} and {rest} more" if rest > 0 else named


def pooled_protocol(runs: Sequence[Run]) -> Protocol:
    """The one protocol of runs that are to be pooled (seeds of one row).

    Raises:
        ProtocolMismatch: the runs were made with different protocols; the message names the
            runs of each.
        ValueError: no run is given.
    """
    if not runs:
        raise ValueError("no run to pool")
    by_protocol: dict[Protocol, list[Run]] = {}
    for run in runs:
        by_protocol.setdefault(run_protocol(run), []).append(run)
    if len(by_protocol) > 1:
        raise ProtocolMismatch(by_protocol)
    (protocol,) = by_protocol
    return protocol


def protocol_cells(protocol: Protocol, n: int) -> dict[str, int | None]:
    """The :data:`PROTOCOL_COLUMNS` of a CSV row over ``n`` seeds."""
    return {**protocol.columns(), "n": n}


__all__ = [
    "PROTOCOL_COLUMNS",
    "PROTOCOL_SETTINGS",
    "SHORT_MEANING",
    "Protocol",
    "ProtocolMismatch",
    "pooled_protocol",
    "protocol_cells",
    "run_protocol",
]
