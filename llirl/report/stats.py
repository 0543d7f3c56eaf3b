"""The statistics of the report: means over seeds, standard errors, bootstrap bands.

Two sources of spread exist: the T periods of one run (different tasks) and the seeds (different
task sequences and draws). With several seeds a run is one sample, so the spread is over seeds;
with one seed the paper's convention applies: the standard error over the T per-period means
(what ``summary.json`` records as ``se_return``). The bootstrap resamples both levels: seeds
with replacement, then, within each drawn seed, its periods with replacement.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class Estimate:
    """A mean with its standard error.

    Args:
        value: the mean.
        se: its standard error.
        over: what the standard error is taken over: ``"seeds"`` or ``"periods"``.
        n: how many seeds (or periods) it is over.
    """

    value: float
    se: float
    over: Literal["seeds", "periods"]
    n: int


def standard_error(values: np.ndarray) -> float:
    """Sample standard deviation over ``sqrt(n)``; ``0`` for a single value."""
    n = values.shape[0]
    return float(values.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0


def across_seeds(per_seed: Sequence[float], one_seed_se: float) -> Estimate:
    """The mean over seeds; its error over seeds, or ``one_seed_se`` for a single seed.

    Args:
        per_seed: one value per seed.
        one_seed_se: the standard error over periods of the only seed, used when there is one.
    """
    values = np.asarray(per_seed, dtype=np.float64)
    if values.shape[0] > 1:
        return Estimate(float(values.mean()), standard_error(values), "seeds", values.shape[0])
    return Estimate(float(values[0]), float(one_seed_se), "periods", 1)


def generator(seed: int, *names: str) -> np.random.Generator:
    """A generator seeded by ``seed`` and the names of what it resamples.

    Mixing in the names gives each (environment, method) band its own stream, so adding a
    method to a report leaves the other methods' bands exactly as they were.
    """
    return np.random.default_rng([seed, *(zlib.crc32(n.encode()) for n in names)])


@dataclass(frozen=True)
class Band:
    """A curve with its bootstrap confidence band, all of shape ``[K]``."""

    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray


def _quantiles(samples: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(samples, [tail, 1.0 - tail], axis=0)
    return low, high


def bootstrap_band(
    per_seed: Sequence[np.ndarray],
    rng: np.random.Generator,
    *,
    resamples: int = 1000,
    confidence: float = 0.95,
) -> Band:
    """The mean over seeds and periods of ``[T_s, K]`` curves, with a percentile bootstrap band.

    Each resample draws as many seeds as there are, with replacement, and for each draw the
    seed's ``T_s`` periods with replacement; its curve is the mean over the draws of the mean
    over the drawn periods. With one seed this is the plain bootstrap over periods.

    Args:
        per_seed: one ``[T_s, K]`` array per seed (the periods of one run); ``T_s`` may differ.
        rng: the source of the resampling.

    Keyword Args:
        resamples: number of bootstrap resamples. Defaults to ``1000``.
        confidence: coverage of the band. Defaults to ``0.95``.

    Examples:
        >>> curves = [np.array([[0.0, 1.0], [2.0, 3.0]])]
        >>> band = bootstrap_band(curves, np.random.default_rng(0), resamples=200)
        >>> band.mean.tolist()
        [1.0, 2.0]
        >>> bool((band.low <= band.mean).all() and (band.mean <= band.high).all())
        True
    """
    data = [np.asarray(a, dtype=np.float64) for a in per_seed]
    num_seeds, width = len(data), data[0].shape[1]
    mean = np.mean([a.mean(axis=0) for a in data], axis=0)
    drawn = rng.integers(0, num_seeds, size=(resamples, num_seeds))
    total = np.zeros((resamples, width))
    for s, runs in enumerate(data):
        rows, _ = np.nonzero(drawn == s)
        periods = runs.shape[0]
        counts = rng.multinomial(periods, np.full(periods, 1.0 / periods), size=rows.shape[0])
        np.add.at(total, rows, counts @ runs / periods)
    low, high = _quantiles(total / num_seeds, confidence)
    return Band(mean=mean, low=low, high=high)


def seed_band(
    per_seed: Sequence[np.ndarray],
    rng: np.random.Generator,
    *,
    resamples: int = 1000,
    confidence: float = 0.95,
) -> Band | None:
    """The mean of ``[K]`` curves over seeds, banded by resampling seeds; ``None`` for one seed.

    Used where the periods are the x axis, so only the seeds remain to resample. Curves of
    different lengths are cut to the shortest.
    """
    width = min(a.shape[0] for a in per_seed)
    data = np.stack([np.asarray(a[:width], dtype=np.float64) for a in per_seed])
    if data.shape[0] < 2:
        return None
    drawn = rng.integers(0, data.shape[0], size=(resamples, data.shape[0]))
    low, high = _quantiles(data[drawn].mean(axis=1), confidence)
    return Band(mean=data.mean(axis=0), low=low, high=high)


def iterations_to_threshold(returns: np.ndarray, threshold: float) -> np.ndarray:
    """Per period of a ``[T, I]`` array, the 1-based iteration whose return first reaches
    ``threshold``; a period that never reaches it counts as ``I``.

    Examples:
        >>> iterations_to_threshold(np.array([[-3.0, -1.0, -2.0], [-5.0, -4.0, -4.0]]), -1.5)
        array([2, 3])
    """
    reached = returns >= threshold
    first = reached.argmax(axis=1) + 1
    return np.where(reached.any(axis=1), first, returns.shape[1])
