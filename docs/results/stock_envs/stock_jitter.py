"""The stock envs of ``stock_envs.py`` with revisits that are not exact: each visit's task value
moved by Gaussian noise of 1% or 2% of the three values' range (MountainCarContinuous-v0's
engine power, Pendulum-v1's gravity), one uniform episode of the env's own length a period, the
mixture alone with its defaults, seeds 0-39. Prints each seed's assignments where the adjusted
Rand index is below 1, then per env and jitter the mean and how many seeds fall below 0.8.

    python docs/results/stock_envs/stock_jitter.py > docs/results/stock_envs/stock_jitter.txt

(``stock_jitter.py pendulum`` runs that env only.)
"""

from __future__ import annotations

import sys

from sklearn.metrics import adjusted_rand_score
from stock_envs import ENVS, ORDER, SEEDS, assignments

JITTERS = (0.01, 0.02)


def main(only: list[str]) -> None:
    """Every env, or those named in ``only``."""
    for name in ENVS:
        if only and name not in only:
            continue
        for jitter in JITTERS:
            scores = []
            for seed in SEEDS:
                found = assignments(name, seed, 1, jitter)
                scores.append(adjusted_rand_score(ORDER, found))
                if scores[-1] < 1.0:
                    print(f"{name} jitter={jitter:.0%} seed {seed}: {found} ARI {scores[-1]:.3f}",
                          flush=True)  # fmt: skip
            print(f"{name} jitter={jitter:.0%}: mean ARI {sum(scores) / len(scores):.3f}, lowest "
                  f"{min(scores):.3f}, below 0.8 on {sum(s < 0.8 for s in scores)} of "
                  f"{len(scores)}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
