"""One seed, many independent streams.

Every random draw of a run comes from a generator derived from the run's ``seed`` through
``numpy.random.SeedSequence``, one stream per purpose, so that adding draws to one purpose (say,
more exploration episodes) does not shift another (the task sequence).
"""

from __future__ import annotations

import random

import numpy as np
import torch

#: The purposes that own a generator; the order fixes the derived seeds, so only append.
STREAMS = (
    "tasks",
    "policy",
    "explore",
    "randomize",
    "pretrain",
    "models",
    "library",
    "env",
    "compare",
    "eval",
    "probe",
)  # new streams go last: a child of the seed sequence depends only on its index


def derive_seed(seed: int, stream: str) -> int:
    """A 63-bit seed for ``stream``, determined by ``seed``."""
    if stream not in STREAMS:
        raise KeyError(f"unknown random stream {stream!r}; known: {STREAMS}")
    child = np.random.SeedSequence(int(seed)).spawn(len(STREAMS))[STREAMS.index(stream)]
    return int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def make_generator(seed: int, stream: str, device: str | torch.device = "cpu") -> torch.Generator:
    """A torch generator for ``stream``, seeded from the run's ``seed``."""
    return torch.Generator(device=device).manual_seed(derive_seed(seed, stream))


def seed_everything(seed: int) -> None:
    """Seeds Python's, NumPy's and torch's global generators (used for weight initialisation)."""
    random.seed(int(seed))
    np.random.seed(int(seed) % (2**32))
    torch.manual_seed(int(seed))
