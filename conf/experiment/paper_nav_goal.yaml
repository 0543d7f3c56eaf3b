# @package _global_
# The paper's Type I comparison (Table 2, left column; the goal moves): the five
# methods under the paper's protocol, T = 50 periods of 100 policy iterations of m = 16
# episodes, seed 0.
#   python -m pipelines.lifelong -m +experiment=paper_nav_goal             # the five runs
#   python -m pipelines.lifelong -m +experiment=paper_nav_goal seed=0,1,2  # and three seeds
# Runs land in multirun/paper_nav_goal/<date>_<time>/<method>/seed_<seed>/.
defaults:
  - override /env: navigation/goal

seed: 0
schedule:
  num_periods: 50             # T
train:
  iterations: 100             # policy iterations per period
  episodes: 16                # m
progress: false               # sweeps run unattended: summary.json and the logger tell the story

hydra:
  sweeper:
    params:
      method: ca,robust,adaptive,maml,llirl
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.runtime.choices.method}/seed_${seed}  # sweeping more keys? add them here
