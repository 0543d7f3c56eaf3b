# @package _global_
# The paper's Hopper comparison (Table 4; the target velocity moves): the five methods under the
# paper's protocol, T = 50 periods of 200 PPO iterations (the authors' Hopper script) of m = 16
# episodes, seed 0.
#   python -m pipelines.lifelong -m +experiment=paper_hopper             # the five runs
#   python -m pipelines.lifelong -m +experiment=paper_hopper seed=0,1,2  # and three seeds
# Runs land in multirun/paper_hopper/<date>_<time>/<method>/seed_<seed>/.
defaults:
  - override /env: locomotion/hopper_vel

seed: 0
schedule:
  num_periods: 50             # T
train:
  iterations: 200             # policy iterations per period
  episodes: 16                # m
progress: false               # sweeps run unattended: summary.json and the logger tell the story

hydra:
  sweeper:
    params:
      method: ca,robust,adaptive,maml,llirl
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.runtime.choices.method}/seed_${seed}  # sweeping more keys? add them here
