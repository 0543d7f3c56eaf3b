# @package _global_
# The paper's HalfCheetah comparison (Table 4; the target velocity moves): the five methods under the
# paper's protocol, T = 50 periods of 500 PPO iterations (the authors' HalfCheetah script) of m = 16
# episodes, seed 0.
#   python -m pipelines.lifelong -m +experiment=paper_halfcheetah             # the five runs
#   python -m pipelines.lifelong -m +experiment=paper_halfcheetah seed=0,1,2  # and three seeds
# Runs land in multirun/paper_halfcheetah/<date>_<time>/<method>/seed_<seed>/.
defaults:
  - override /env: locomotion/halfcheetah_vel

seed: 0
schedule:
  num_periods: 50             # T
train:
  iterations: 500             # policy iterations per period
  episodes: 16                # m
progress: false               # sweeps run unattended: summary.json and the logger tell the story

hydra:
  sweeper:
    params:
      method: ca,robust,adaptive,maml,llirl
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.runtime.choices.method}/seed_${seed}  # sweeping more keys? add them here
