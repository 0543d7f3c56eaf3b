"""The long run's cost over its life, from the run directory and sample.sh's log.

python docs/results/long_run/figure.py <samples file> <run dir> <out stem> [start:end ...]
(start:end: unix times when other work shared the machine, shaded). Prints the table of
docs/results.md: per window of periods, seconds and bytes written a period, clusters, disk and
resident memory.
"""

import itertools
import sys
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from llirl.report.figures import new_figure, save_figure, text_outside

# unix time, periods done, checkpoint.pt bytes, RSS kB, bytes written so far, pack bytes
samples = np.loadtxt(sys.argv[1])
run, out = Path(sys.argv[2]), Path(sys.argv[3])
busy = [tuple(map(float, b.split(":"))) for b in sys.argv[4:]]  # unix start:end of other work
t, done, ck, rss, wrote, packs = samples.T
nc = np.loadtxt(run / "logs/scalars/lifelong/num_clusters.csv", delimiter=",", skiprows=1)
rule = OmegaConf.load(run / "config.yaml").method.mixture.resolution_clusters


def per_period(values: np.ndarray, lo: float, hi: float) -> float:
    """The mean increase a period of ``values`` (sampled with ``done``) from ``lo`` to ``hi``."""
    a, b = np.interp([lo, hi], done, values)
    return (b - a) / (hi - lo)


# windows of 50 periods (five evaluations each), the first 25-50
edges = np.concatenate([[25], np.arange(50, done.max() + 1, 50)])
fig = new_figure(width=10, height=2.9)
axes = fig.subplots(1, 4)
centre = (edges[1:] + edges[:-1]) / 2
# wall time between the samples (the evaluation and the checkpoint included)
seconds = [per_period(t, a, b) for a, b in itertools.pairwise(edges)]
axes[0].plot(centre, seconds, marker=".")
axes[0].set_ylabel("seconds a period")
axes[1].plot(nc[:, 0] + 1, nc[:, 1])
axes[1].set_ylabel("clusters L")
written = [per_period(wrote, a, b) / 1e6 for a, b in itertools.pairwise(edges)]
axes[2].plot(centre, written, marker=".", label="written a period")
axes[2].plot(done, (ck + packs) / 1e8, linestyle="", marker=".", markersize=2,
             label="on disk / 100")  # fmt: skip
axes[2].set_ylabel("MB")
axes[2].legend(fontsize=7, frameon=False)
axes[3].plot(done, rss / 1e3, marker=".", linestyle="", markersize=3)
axes[3].set_ylabel("resident memory (MB)")
for ax in axes:
    ax.set_xlabel("period")
    for a, b in busy:
        ax.axvspan(*np.interp([a, b], t, done), color="0.85", linewidth=0)
fig.suptitle(
    "LLIRL, 1,000 i.i.d. Type I goals, 1 iteration a period (long_run, seed 0; "
    f"method.mixture.resolution_clusters={rule})",
    fontsize=9,
)
save_figure(fig, out, ["png"])
print("cut:", text_outside(fig))
clusters_at = dict(zip(nc[:, 0] + 1, nc[:, 1], strict=True))
print(
    "| periods | seconds a period | MB written a period | clusters L | checkpoint + packs | RSS |"
)
for lo, hi in [(25, 50), (100, 125), (475, 500), (900, 1000)]:
    disk = np.interp(hi, done, ck + packs) / 1e6
    print(f"| {lo}-{hi} | {per_period(t, lo, hi):.2f} | {per_period(wrote, lo, hi) / 1e6:.2f} | "
          f"{clusters_at.get(hi, float('nan')):.0f} | {disk:.0f} MB | "
          f"{np.interp(hi, done, rss) / 1e3:.0f} MB |")  # fmt: skip
