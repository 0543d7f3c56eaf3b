# `python -m pipelines.bench`: the run configuration plus the benchmark's own settings.
defaults:
  - config
  - override logger: csv
  - override method: ca       # the policy iteration is timed on the plain loop
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

bench:
  iterations: 20              # iterations timed per round and side
  rounds: 5                   # alternating rounds; medians are reported
  inference_periods: 50       # periods of the LLIRL inference timing (0: skip it)
  baseline_iterations: 10     # iterations of the Adaptive and MAML timings (0: skip them)
  locomotion: [hopper, halfcheetah, ant]   # robots of the MuJoCo timings ([]: skip them)
  locomotion_rounds: 10       # episodes (100 control steps of m rows) per robot and side
  ppo_iterations: 5           # PPO iterations timed per robot
  eval_every: 10              # the evaluation's share is computed at these settings (the run
  eval_probe: 5               # config's defaults); the timed runs themselves do not evaluate

progress: false
eval:
  every: 0

hydra:
  output_subdir: null
  run:
    dir: .
