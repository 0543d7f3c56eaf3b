# @package _global_
# LLIRL with fewer or more clusters on Type I (the paper's Table 3: L = 1 is CA, 4 to 6 suffice):
# a sweep over the CRP concentration zeta under the paper's protocol (T = 50, 100 iterations of
# m = 16 episodes), seed 0.
#   python -m pipelines.lifelong -m +experiment=cluster_study
# Runs land in multirun/cluster_study/<date>_<time>/zeta_<zeta>/seed_<seed>/.
#
# With the default likelihood (the conjugate models' evidence in effective samples) zeta acts as
# the concentration of the CRP: the number of clusters grows with it, zeta = 0 is CA. Clusters
# measured on seed 0 with this preset's settings and train.iterations=1 (with uniform
# exploration the clusters do not depend on the policy):
# zeta  0  1e-300  1e-200..1e-100  1e-90  1e-80..1e-65  1e-60  1e-55  1e-50  1e-40  1e-30  1e-20  1e-9
# L     1     1          2            3         4          5      6      7     15     20     36    40
defaults:
  - override /env: navigation/goal
  - override /method: llirl

seed: 0
schedule:
  num_periods: 50             # T
train:
  iterations: 100             # policy iterations per period
  episodes: 16                # m
progress: false               # sweeps run unattended: summary.json and the logger tell the story
method:
  mixture:
    resolution_clusters: 0    # a fixed resolution: the study turns one knob (the kept runs' rule)
    distance: fits            # the distance of the kept runs (the L = 1..6 resolutions are in its units)

hydra:
  sweeper:
    params:
      method.zeta: 0,1e-100,1e-90,1e-80,1e-60,1e-55  # L = 1, 2, 3, 4, 5, 6 on seed 0
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: zeta_${method.zeta}/seed_${seed}  # sweeping more keys? add them here
