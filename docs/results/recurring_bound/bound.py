"""How well can any clustering do on the jittered recurring sequences?

The sequences of ``schedule=recurring schedule.num_tasks=K schedule.num_periods=16
schedule.jitter=J`` (K = 3 and 4 sites, J = 1% and 2% of the target range, seeds 0-4), clustered
from the targets themselves, which LLIRL never sees: by their nearest site (each site at the
mean of its visits, as if the sites were known), and by an online rule that joins a target to
the nearest cluster mean within a line (a fraction of the range) or opens a cluster, at every
line from 1% to 20% of the range. Every velocity
env draws its targets uniformly from its range, so the figures hold for Hopper, HalfCheetah and
Ant alike. The same for navigation Type I's goals (uniform in a square of side 1, so the jitter
is again 1% and 2% of the range; Euclidean distances): 3 sites over 12 periods and 4 over 16,
seeds 0-5, with the line at LLIRL's, about 9.5% of the range on Type I.

Then the general case, the same schedules over seeds 0-199 (jitter 0, 1% and 2%): how often
sites lie too close for any rule, and what a line that learns the revisits' spread (the mean
distance at which targets joined a cluster so far, times ``kappa``, capped at LLIRL's line)
would gain over one fixed line.

    python docs/results/recurring_bound/bound.py
"""

from __future__ import annotations

import numpy as np
from sklearn.metrics import adjusted_rand_score

from llirl.choices import SequenceSpec
from llirl.envs.sequences import generate_tasks
from llirl.envs.tasks import GoalTaskSampler, TaskSampler, UniformTaskSampler
from llirl.seeding import make_generator


def online(
    values: np.ndarray, line: float, kappa: float | None = None, prior: float = 2.0
) -> list[int]:
    """Join the nearest cluster whose mean lies within ``line``, else open one (``values``
    ``[T]`` targets or ``[T, d]`` task vectors). With ``kappa`` the line is learnt from the
    revisits: ``kappa`` times the mean distance at which targets joined a cluster so far
    (``prior`` pseudo-joins at ``line / kappa``), never above ``line``."""
    means: list[np.ndarray] = []
    counts: list[int] = []
    joined: list[float] = []
    out: list[int] = []
    for v in values.reshape(len(values), -1):
        now = line
        if kappa is not None:
            now = min(line, kappa * (prior * line / kappa + sum(joined)) / (prior + len(joined)))
        if means:
            d = np.linalg.norm(np.array(means) - v, axis=1)
            j = int(d.argmin())
            if d[j] <= now:
                joined.append(float(d[j]))
                counts[j] += 1
                means[j] = means[j] + (v - means[j]) / counts[j]
                out.append(j)
                continue
        means.append(v.astype(np.float64))
        counts.append(1)
        out.append(len(means) - 1)
    return out


def known_sites(values: np.ndarray, labels: np.ndarray, k: int) -> float:
    """The ARI of assigning each target to the nearest site (a site at the mean of its visits)."""
    v = values.reshape(len(values), -1)
    sites = np.stack([v[labels == i].mean(0) for i in range(k)])
    return adjusted_rand_score(labels, np.linalg.norm(v[:, None] - sites[None], axis=2).argmin(1))


def general(seeds: int = 200) -> None:
    """Seeds 0-199: the velocity envs' 3 and 4 sites over 16 periods (LLIRL's line at 5% of the
    range), Type I's 3 over 12 and 4 over 16 (its line at 9.5%)."""
    velocity = UniformTaskSampler([0.0], [1.0])
    cases: list[tuple[str, TaskSampler, int, int, float]]
    cases = [("velocity", velocity, k, 16, 0.05) for k in (3, 4)]
    cases += [("Type I", GoalTaskSampler(), k, p, 0.095) for k, p in ((3, 12), (4, 16))]
    lines = np.round(np.arange(0.01, 0.2001, 0.005), 3)
    for name, sampler, k, periods, line in cases:
        for jitter in (0.0, 0.01, 0.02):
            seqs = []
            for seed in range(seeds):
                spec = SequenceSpec(kind="recurring", num_tasks=k, jitter=jitter)
                rng = make_generator(seed, "tasks")
                tasks, labels = generate_tasks(spec, sampler, periods, rng)
                assert labels is not None
                seqs.append((tasks.numpy(), labels.numpy()))
            known = np.mean([known_sites(v, lab, k) for v, lab in seqs])
            fixed = np.mean([adjusted_rand_score(lab, online(v, line)) for v, lab in seqs])
            learnt = np.mean(
                [adjusted_rand_score(lab, online(v, line, kappa=4.0)) for v, lab in seqs]
            )
            every = [np.mean([adjusted_rand_score(lab, online(v, L)) for v, lab in seqs])
                     for L in lines]  # fmt: skip
            best = int(np.argmax(every))
            print(f"{name}, {k} sites over {periods} periods, jitter {jitter:.0%} ({seeds} "
                  f"sequences): sites known {known:.3f}; line {line} {fixed:.3f}; learnt line "
                  f"{learnt:.3f}; best line for this jitter {lines[best]:.3f}, "
                  f"{every[best]:.3f}")  # fmt: skip


def navigation() -> None:
    """Type I: 3 sites over 12 periods and 4 over 16, jitter 1% and 2%, seeds 0-5."""
    lines = np.round(np.arange(0.01, 0.2001, 0.005), 3)
    for k, periods in ((3, 12), (4, 16)):
        seqs = []
        for jitter in (0.01, 0.02):
            for seed in range(6):
                spec = SequenceSpec(kind="recurring", num_tasks=k, jitter=jitter)
                tasks, labels = generate_tasks(
                    spec, GoalTaskSampler(), periods, make_generator(seed, "tasks")
                )
                assert labels is not None
                seqs.append((tasks.numpy(), labels.numpy()))
        sites = [np.stack([v[lab == i].mean(0) for i in range(k)]) for v, lab in seqs]
        known = [known_sites(v, lab, k) for v, lab in seqs]
        scores = np.array([[adjusted_rand_score(lab, online(v, L)) for v, lab in seqs]
                           for L in lines])  # fmt: skip
        best = int(scores.mean(1).argmax())
        gaps = sorted(
            float(min(np.linalg.norm(c[i] - c[j]) for i in range(k) for j in range(i)))
            for c in sites
        )
        at = scores[np.argmin(abs(lines - 0.095))]
        print(f"Type I, {k} sites over {periods} periods ({len(seqs)} sequences): sites known "
              f"{np.mean(known):.3f}; best line {lines[best]:.3f} of the range "
              f"{scores[best].mean():.3f}; line 0.095 {at.mean():.3f} "
              f"({int((at >= 0.9).sum())} of {len(at)} sequences at 0.9 or more)")  # fmt: skip
        print(f"  closest two sites per sequence (fraction of the range): {np.round(gaps, 3)}")


def main() -> None:
    sampler = UniformTaskSampler([0.0], [1.0])  # targets as fractions of the range
    seqs = []
    for k in (3, 4):
        for jitter in (0.01, 0.02):
            for seed in range(5):
                spec = SequenceSpec(kind="recurring", num_tasks=k, jitter=jitter)
                tasks, labels = generate_tasks(spec, sampler, 16, make_generator(seed, "tasks"))
                assert labels is not None
                seqs.append((k, tasks[:, 0].numpy(), labels.numpy()))
    lines = np.round(np.arange(0.01, 0.2001, 0.005), 3)
    for k in (3, 4):
        mine = [(v, lab) for kk, v, lab in seqs if kk == k]
        sites = [np.array([v[lab == i].mean() for i in range(k)]) for v, lab in mine]
        known = [known_sites(v, lab, k) for v, lab in mine]
        scores = np.array(
            [[adjusted_rand_score(lab, online(v, L)) for v, lab in mine] for L in lines]
        )
        best = int(scores.mean(1).argmax())
        gaps = sorted(float(np.diff(np.sort(c)).min()) for c in sites)
        print(f"{k} sites ({len(mine)} sequences): sites known {np.mean(known):.3f}; "
              f"best line {lines[best]:.3f} of the range {scores[best].mean():.3f}; "
              f"line 0.05 {scores[np.argmin(abs(lines - 0.05))].mean():.3f}, "
              f"0.15 {scores[np.argmin(abs(lines - 0.15))].mean():.3f}")  # fmt: skip
        print(f"  closest two sites per sequence (fraction of the range): {np.round(gaps, 3)}")


if __name__ == "__main__":
    main()
    navigation()
    general()
