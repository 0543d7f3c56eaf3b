"""One seed, many independent streams.

Every random draw of a run comes from a generator derived from the run's ``seed`` through
``numpy.random.SeedSequence``, one stream per purpose, so that adding draws to one purpose (say,
more exploration episodes) does not shift another (the task sequence).
"""

from __future__ import annotations

import random
from typing import Any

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


def global_rng_state() -> dict[str, Any]:
    """The states of Python's, NumPy's and torch's global generators, as tensors and plain values
    (no NumPy arrays or tuples: a checkpoint is read with ``weights_only=True``)."""
    version, internal, gauss_next = random.getstate()
    numpy = np.random.get_state(legacy=False)
    assert isinstance(numpy, dict)
    return {
        "python": {"version": version, "internal": list(internal), "gauss_next": gauss_next},
        "numpy": {
            "bit_generator": numpy["bit_generator"],
            "key": torch.from_numpy(numpy["state"]["key"].astype(np.int64)),
            "pos": int(numpy["state"]["pos"]),
            "has_gauss": int(numpy["has_gauss"]),
            "gauss": float(numpy["gauss"]),
        },
        "torch": torch.get_rng_state(),
    }


def set_global_rng_state(state: dict[str, Any]) -> None:
    """Restores what :func:`global_rng_state` returned."""
    py, npy = state["python"], state["numpy"]
    random.setstate((py["version"], tuple(py["internal"]), py["gauss_next"]))
    np.random.set_state({
        "bit_generator": npy["bit_generator"],
        "state": {"key": npy["key"].numpy().astype(np.uint32), "pos": npy["pos"]},
        "has_gauss": npy["has_gauss"],
        "gauss": npy["gauss"],
    })  # fmt: skip
    torch.set_rng_state(state["torch"])
