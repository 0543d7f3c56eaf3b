# @package _global_
# LLIRL with fewer or more clusters (the paper's Table 3: L = 1 is CA, 4 to 6 suffice): a sweep
# over the mixture's resolution under the paper's protocol (T = 50, 100 iterations of m = 16
# episodes), seed 0. A larger resolution joins tasks whose models differ more: fewer clusters.
#   python -m pipelines.lifelong -m +experiment=cluster_study_resolution            # Type I
#   python -m pipelines.lifelong -m +experiment=cluster_study_resolution env=navigation/puddle \
#       method.mixture.resolution=0.9,0.8,0.65,0.64,0.6,0.55                            # Type II
#   python -m pipelines.lifelong -m +experiment=cluster_study_resolution env=navigation/both \
#       method.mixture.resolution=2.0,1.5,1.0,0.9,0.8,0.75                              # Type III
# Runs land in multirun/cluster_study_resolution/<date>_<time>/<env>/resolution_<r>/seed_<seed>/.
#
# The resolutions give L = 1, 2, ..., 6 clusters on seed 0 (with the env's own exploration the
# clusters do not depend on the policy):
# Type I    resolution  1.5  1.2  1.1  1.0  0.9  0.8
# Type II   resolution  0.9  0.8  0.65 0.64 0.6  0.55
# Type III  resolution  2.0  1.5  1.0  0.9  0.8  0.75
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
      method.mixture.resolution: 1.5,1.2,1.1,1.0,0.9,0.8  # L = 1..6 on Type I, seed 0
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.runtime.choices.env}/resolution_${method.mixture.resolution}/seed_${seed}
