"""The long run's cost over its life, from the run directory and sample.sh's log.

python docs/results/long_run/figure.py <samples file> <run dir> <out stem> [start:end ...]
(start:end: unix times when other work shared the machine, shaded).
"""

import sys
from pathlib import Path

import numpy as np

from llirl.report.figures import new_figure, save_figure, text_outside

samples = np.loadtxt(sys.argv[1])  # unix time, periods done, checkpoint bytes, RSS kB
run, out = Path(sys.argv[2]), Path(sys.argv[3])
busy = [tuple(map(float, b.split(":"))) for b in sys.argv[4:]]  # unix start:end of other work
t, done, ck, rss = samples.T
nc = np.loadtxt(run / "logs/scalars/lifelong/num_clusters.csv", delimiter=",", skiprows=1)
fig = new_figure(width=10, height=2.9)
axes = fig.subplots(1, 4)
edges = np.arange(50, done.max() + 1, 25)
at = np.interp(edges, done, t)
axes[0].plot(edges[1:], np.diff(at) / 25, marker=".")
axes[0].set_ylabel("seconds a period")
axes[1].plot(nc[:, 0] + 1, nc[:, 1])
axes[1].set_ylabel("clusters L")
keep = ck > 0
axes[2].plot(done[keep], ck[keep] / 1e6, marker=".", linestyle="", markersize=3)
axes[2].set_ylabel("checkpoint.pt (MB)")
axes[3].plot(done, rss / 1e3, marker=".", linestyle="", markersize=3)
axes[3].set_ylabel("resident memory (MB)")
for ax in axes:
    ax.set_xlabel("period")
    for a, b in busy:
        ax.axvspan(*np.interp([a, b], t, done), color="0.85", linewidth=0)
fig.suptitle(
    "LLIRL, 1,000 i.i.d. Type I goals, 1 iteration a period (long_run, seed 0; "
    "grey: the machine's other core busy)",
    fontsize=9,
)
save_figure(fig, out, ["png"])
print("cut:", text_outside(fig))
