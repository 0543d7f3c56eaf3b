# K tasks drawn once, recurring over the periods (each once in the first K periods, in random
# order, then uniformly at random; or cyclic), with Gaussian jitter.
#   python -m pipelines.lifelong schedule=recurring schedule.num_tasks=3 schedule.num_periods=12
defaults:
  - iid
  - _self_
kind: recurring
num_tasks: 3                  # K, the distinct tasks
jitter: 0.0                   # std of the Gaussian noise added to each coordinate of a visit's task
order: random                 # random | cyclic
