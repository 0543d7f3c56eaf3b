"""Stock gymnasium envs whose tasks recur, the mixture alone, one or two uniform episodes a period.

MountainCarContinuous-v0 (engine power 0.0015 / 0.003 / 0.0045, episodes of the env's own 999
steps) and Pendulum-v1 (gravity 2 / 9.8 / 16, 200 steps), tasks in the order A B C B A C B C A,
seeds 0-39: each period is one (or two) uniform-action episodes of the env's own length, read
by ``build_windows(..., "g2")`` and given to an ``EnvModelMixture`` with its defaults. Prints
each seed's assignments and adjusted Rand index where it is below 1, then per env and number of
episodes the mean, the lowest and how many seeds fall below 0.8 (on seeds 0-9 and on all 40).

    python docs/results/stock_envs/stock_envs.py > docs/results/stock_envs/stock_envs.txt
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import torch
from sklearn.metrics import adjusted_rand_score
from torchrl.envs import GymEnv

from llirl.mixture import EnvModelMixture
from llirl.mixture.windows import build_windows

ORDER = [0, 1, 2, 1, 0, 2, 1, 2, 0]
SEEDS = range(40)
EPISODES = (1, 2)


def _set_power(env: GymEnv, value: float) -> None:
    env._env.unwrapped.power = value


def _set_gravity(env: GymEnv, value: float) -> None:
    env._env.unwrapped.g = value


#: env id, steps an episode, the three task values, the action bound, how a task is set
ENVS: dict[str, tuple[str, int, tuple[float, ...], float, Callable[[GymEnv, float], None]]] = {
    "mountaincar": ("MountainCarContinuous-v0", 999, (0.0015, 0.003, 0.0045), 1.0, _set_power),
    "pendulum": ("Pendulum-v1", 200, (2.0, 9.8, 16.0), 2.0, _set_gravity),
}


def visits(values: Sequence[float], seed: int, jitter: float = 0.0) -> list[float]:
    """Each period's task value, ``values[task]`` for the tasks of ``ORDER``; with ``jitter``,
    each visit's moved by Gaussian noise of that share of the values' range, drawn from a
    stream of its own per seed (``stock_jitter.py``, ``stock_mujoco.py``)."""
    moves = torch.Generator().manual_seed(10_000 + seed)
    spread = jitter * (max(values) - min(values))
    out = []
    for task in ORDER:
        value = values[task]
        if jitter:
            value += spread * float(torch.randn(1, generator=moves))
        out.append(value)
    return out


def assignments(name: str, seed: int, episodes: int, jitter: float = 0.0) -> list[int]:
    """The cluster the mixture picks for each period of ``ORDER`` on one seed, ``episodes``
    uniform episodes a period; with ``jitter``, each visit's task value moved (:func:`visits`)."""
    env_id, steps, values, bound, set_task = ENVS[name]
    env = GymEnv(env_id)
    env.set_seed(seed)
    generator = torch.Generator().manual_seed(seed)

    def uniform(td: Any) -> Any:
        return td.set("action", bound * (2 * torch.rand(1, generator=generator) - 1))

    mixture: EnvModelMixture | None = None
    found = []
    for value in visits(values, seed, jitter):
        set_task(env, value)
        parts = []
        for episode in range(episodes):  # each episode runs to its time limit or its end
            batch = env.rollout(steps, uniform, auto_reset=True, break_when_any_done=True)
            batch = batch.unsqueeze(0)
            batch.set(("collector", "mask"), torch.ones(batch.shape, dtype=torch.bool))
            x, y, _ = build_windows(batch, "g2", 1, action_bounds=(-bound, bound))
            parts.append((x, y, torch.full((x.shape[0],), episode)))
        x, y, rows = (torch.cat(part) for part in zip(*parts, strict=True))
        if mixture is None:
            mixture = EnvModelMixture(x.shape[1], y.shape[1],
                                      generator=torch.Generator().manual_seed(seed))  # fmt: skip
        found.append(mixture.infer(x, y, rows).cluster)
    return found


def main() -> None:
    for name in ENVS:
        for episodes in EPISODES:
            scores = []
            for seed in SEEDS:
                found = assignments(name, seed, episodes)
                scores.append(adjusted_rand_score(ORDER, found))
                if scores[-1] < 1.0:
                    print(f"{name} episodes={episodes} seed {seed}: {found} ARI {scores[-1]:.3f}",
                          flush=True)  # fmt: skip
            for label, part in (("seeds 0-9", scores[:10]), (f"seeds 0-{len(scores) - 1}", scores)):
                print(f"{name} episodes={episodes} {label}: mean ARI {sum(part) / len(part):.3f}, "
                      f"lowest {min(part):.3f}, below 0.8 on {sum(s < 0.8 for s in part)} of "
                      f"{len(part)}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
