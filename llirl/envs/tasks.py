"""Task distributions of the navigation problems and loading of user-given task sequences.

A *task* is the vector that fixes one stationary environment of a lifelong run: the goal
``[x, y]`` (Type I), the three puddle centres ``[cx1, cy1, cx2, cy2, cx3, cy3]`` (Type II), or the
centres then the goal (Type III, 8 numbers). Samplers draw from an explicit ``torch.Generator`` so
that every draw of a run follows from its seed.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from llirl.errors import ConfigError

#: Radii of the three puddles, fixed across tasks (Type II, as in the paper's experiments).
PUDDLE_RADII = (0.1, 0.15, 0.2)
#: Task coordinates are drawn uniformly from this square.
TASK_LOW, TASK_HIGH = -0.5, 0.5


class TaskSampler(abc.ABC):
    """A distribution over task vectors of a fixed width.

    Subclasses provide :attr:`task_dim` and :meth:`sample`.
    """

    task_dim: int

    @abc.abstractmethod
    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Draws ``n`` tasks, a float tensor of shape ``[n, task_dim]``."""

    def bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(low, high)`` of every task coordinate (the box sequences clip into)."""
        return (
            torch.full((self.task_dim,), TASK_LOW),
            torch.full((self.task_dim,), TASK_HIGH),
        )

    def _uniform(self, n: int, width: int, generator: torch.Generator | None) -> torch.Tensor:
        u = torch.rand(n, width, generator=generator)
        return TASK_LOW + (TASK_HIGH - TASK_LOW) * u


class UniformTaskSampler(TaskSampler):
    """Tasks uniform in the box ``[low, high]`` (the locomotion target velocities).

    Args:
        low: the lower corner, one number per task coordinate.
        high: the upper corner.
    """

    def __init__(self, low: Sequence[float], high: Sequence[float]) -> None:
        self.low = torch.as_tensor(list(low), dtype=torch.float32)
        self.high = torch.as_tensor(list(high), dtype=torch.float32)
        if self.low.shape != self.high.shape or self.low.dim() != 1:
            raise ValueError(f"low and high must be equal-length lists, got {low} and {high}")
        if not bool((self.high > self.low).all()):
            raise ValueError(f"need high > low in every coordinate, got {low} and {high}")
        self.task_dim = int(self.low.numel())

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        u = torch.rand(n, self.task_dim, generator=generator)
        return self.low + (self.high - self.low) * u

    def bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.low.clone(), self.high.clone()


class GoalTaskSampler(TaskSampler):
    """Type I: a goal uniform in ``[-0.5, 0.5]^2``."""

    task_dim = 2

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        return self._uniform(n, 2, generator)


class PuddleTaskSampler(TaskSampler):
    """Type II: three puddle centres uniform in the square, none covering the start.

    Rows whose puddles cover the start are redrawn (rejection sampling, batched over rows), so
    the result is the uniform distribution restricted to legal layouts.

    Args:
        start: the start position that no puddle may cover. Defaults to ``(-0.5, -0.5)``.
    """

    task_dim = 6

    def __init__(self, start: tuple[float, float] = (-0.5, -0.5)) -> None:
        self.start = torch.tensor(start, dtype=torch.float32)

    def covers_start(self, centres: torch.Tensor) -> torch.Tensor:
        """Whether any puddle of each row covers the start; ``centres`` is ``[n, 6]``."""
        radii = torch.tensor(PUDDLE_RADII)
        dist = (centres.view(-1, 3, 2) - self.start).norm(dim=-1)
        return (dist <= radii).any(dim=-1)

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        centres = self._uniform(n, 6, generator)
        bad = self.covers_start(centres)
        while bool(bad.any()):
            centres[bad] = self._uniform(int(bad.sum()), 6, generator)
            bad = self.covers_start(centres)
        return centres


class BothTaskSampler(TaskSampler):
    """Type III: legal puddles around the start ``(0, 0)``, then a uniform goal."""

    task_dim = 8

    def __init__(self, start: tuple[float, float] = (0.0, 0.0)) -> None:
        self.puddles = PuddleTaskSampler(start)

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        centres = self.puddles.sample(n, generator)
        goals = self._uniform(n, 2, generator)
        return torch.cat([centres, goals], dim=-1)


def load_tasks_file(
    path: str | Path, task_dim: int, *, key: str = "schedule.tasks_file"
) -> torch.Tensor:
    """Reads a task sequence from a ``.npy`` or ``.csv`` file of shape ``[T, task_dim]``.

    Args:
        path: the file. A CSV has one task per line, comma-separated, no header.
        task_dim: the width the environment expects.
        key: the setting named in error messages.

    Raises:
        ConfigError: the file is missing, has another extension, the wrong shape, no rows, or
            non-finite values.
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise ConfigError(key, f"file not found: {str(p)!r}")
    suffix = p.suffix.lower()
    try:
        if suffix == ".npy":
            array = np.load(p, allow_pickle=False)
        elif suffix == ".csv":
            array = np.loadtxt(p, delimiter=",", ndmin=2, dtype=np.float64)
        else:
            raise ConfigError(key, f"expected a .npy or .csv file, got {p.name!r}")
    except ConfigError:
        raise
    except (ValueError, OSError) as exc:
        raise ConfigError(key, f"cannot read {str(p)!r}: {exc}") from exc
    array = np.asarray(array, dtype=np.float64)
    if array.ndim == 1 and task_dim == 1:
        array = array[:, None]
    if array.ndim != 2 or array.shape[1] != task_dim or array.shape[0] < 1:
        raise ConfigError(
            key,
            f"expected shape [T, {task_dim}] with T >= 1, got {list(array.shape)} in {p.name!r}",
        )
    if not np.isfinite(array).all():
        rows = sorted({int(r) for r in np.argwhere(~np.isfinite(array))[:, 0]})
        raise ConfigError(key, f"non-finite values in rows {rows[:10]} of {p.name!r}")
    return torch.as_tensor(array, dtype=torch.float32)
