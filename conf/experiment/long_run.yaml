# @package _global_
# A long life: LLIRL over 1,000 i.i.d. Type I goals, one policy iteration a period, so that the
# per-period machinery (exploration, inference, evaluation, checkpoint) is what is measured.
# Every other setting is the default (continual evaluation included).
#   python -m pipelines.lifelong +experiment=long_run          # one run, outputs/long_run/...
#   python -m pipelines.lifelong -m +experiment=long_run     # seeds 0 and 1, multirun/long_run/...
# Its time/period_s log and checkpoint sizes are what docs/results.md's long-run section reads.
defaults:
  - override /env: navigation/goal
  - override /method: llirl

seed: 0
schedule:
  num_periods: 1000
train:
  iterations: 1
  episodes: 16

hydra:
  run:
    dir: outputs/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      seed: 0,1                 # -m: two lives; without -m: one, seed 0
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: seed_${seed}
