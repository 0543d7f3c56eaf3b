"""Gymnasium's stock MuJoCo robots whose dynamics recur, the mixture alone, a budget of steps.

HalfCheetah-v5, Hopper-v5 and Ant-v5 with gravity (or every body's mass) scaled by 0.5 / 1 /
1.5, tasks in the order A B C B A C B C A, seeds 0-9: each period is a budget of uniform-action
steps, episodes reset as they end (what a torchrl collector with ``frames_per_batch`` of that
many steps collects: Hopper's and Ant's uniform actions end an episode within tens of steps),
read by ``build_windows(..., "g2")`` and given to an ``EnvModelMixture`` with its defaults.
Prints each seed's assignments where the adjusted Rand index is below 1, then per case and
budget the mean, and how many seeds fall below 0.8.

    python docs/results/stock_envs/stock_mujoco.py > docs/results/stock_envs/stock_mujoco.txt

(``stock_mujoco.py Hopper-v5 Ant-v5`` runs those envs' cases only, ``stock_mujoco.py jitter``
the jittered ones: each visit's scale moved by Gaussian noise of 1% or 2% of the scales'
range.)
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from sklearn.metrics import adjusted_rand_score
from stock_envs import ORDER, visits
from torchrl.envs import GymEnv

from llirl.mixture import EnvModelMixture
from llirl.mixture.windows import build_windows

SCALES = (0.5, 1.0, 1.5)
SEEDS = range(10)


def _set_gravity(env: GymEnv, scale: float) -> None:
    env._env.unwrapped.model.opt.gravity[:] = np.array([0.0, 0.0, -9.81 * scale])


def _set_mass(env: GymEnv, scale: float) -> None:
    model = env._env.unwrapped.model
    if not hasattr(env, "_base_mass"):
        env._base_mass = model.body_mass.copy()
    model.body_mass[:] = env._base_mass * scale


#: env id, what changes, how it is set, the budgets (steps a period), the jitters measured
CASES: list[tuple[str, str, Callable[[GymEnv, float], None], tuple[int, ...], float]] = [
    ("HalfCheetah-v5", "gravity", _set_gravity, (1000, 2000, 4000, 8000), 0.0),
    ("HalfCheetah-v5", "mass", _set_mass, (1000, 4000, 8000), 0.0),
    ("Hopper-v5", "gravity", _set_gravity, (1000, 4000, 8000), 0.0),
    ("Ant-v5", "gravity", _set_gravity, (1000, 4000), 0.0),
    ("HalfCheetah-v5", "gravity", _set_gravity, (8000,), 0.01),
    ("HalfCheetah-v5", "gravity", _set_gravity, (8000,), 0.02),
    ("Hopper-v5", "gravity", _set_gravity, (4000,), 0.01),
    ("Hopper-v5", "gravity", _set_gravity, (4000,), 0.02),
]


def assignments(
    env_id: str,
    set_task: Callable[[GymEnv, float], None],
    seed: int,
    steps: int,
    jitter: float = 0.0,
) -> list[int]:
    """The cluster the mixture picks for each period of ``ORDER`` on one seed, ``steps``
    uniform-action steps a period; with ``jitter``, each visit's scale moved (``visits``)."""
    env = GymEnv(env_id)
    env.set_seed(seed)
    width = env.action_spec.shape[-1]
    bound = float(env.action_spec.space.high.max())
    generator = torch.Generator().manual_seed(seed)

    def uniform(td: Any) -> Any:
        return td.set("action", bound * (2 * torch.rand(width, generator=generator) - 1))

    mixture: EnvModelMixture | None = None
    found = []
    for scale in visits(SCALES, seed, jitter):
        set_task(env, scale)
        batch = env.rollout(steps, uniform, auto_reset=True, break_when_any_done=False)
        batch = batch.unsqueeze(0)
        batch.set(("collector", "mask"), torch.ones(batch.shape, dtype=torch.bool))
        x, y, _ = build_windows(batch, "g2", 1, action_bounds=(-bound, bound))
        if mixture is None:
            mixture = EnvModelMixture(x.shape[1], y.shape[1],
                                      generator=torch.Generator().manual_seed(seed))  # fmt: skip
        found.append(mixture.infer(x, y).cluster)
    return found


def main(only: list[str]) -> None:
    """Every case, or those whose env id (or ``jitter``, the jittered ones) is in ``only``."""
    for env_id, what, set_task, budgets, jitter in CASES:
        if only and env_id not in only and not (jitter and "jitter" in only):
            continue
        label = f"{env_id} {what}" + (f" jitter={jitter:.0%}" if jitter else "")
        for steps in budgets:
            scores = []
            for seed in SEEDS:
                found = assignments(env_id, set_task, seed, steps, jitter)
                scores.append(adjusted_rand_score(ORDER, found))
                if scores[-1] < 1.0:
                    print(f"{label} steps={steps} seed {seed}: {found} "
                          f"ARI {scores[-1]:.3f}", flush=True)  # fmt: skip
            print(f"{label} steps={steps}: mean ARI {np.mean(scores):.3f}, lowest "
                  f"{min(scores):.3f}, below 0.8 on {sum(s < 0.8 for s in scores)} of "
                  f"{len(scores)}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
