env:
  _target_: llirl.envs.NavigationEnv
  name: navigation/puddle
  variant: puddle
  horizon: 100
method:
  _target_: llirl.methods.LLIRL
  name: llirl
  mixture:
    _target_: llirl.mixture.EnvModelMixture
    _partial_: true
    num_features: 256
    lengthscale: null
    prior_precision: auto
    min_sigma: 0.05
    noise_dof: auto
    resolution: 0.15
    target_spread: auto
    resolution_clusters: 3
    distance: shared
    candidates: 64
  zeta: 1.0e-09
  normalise: true
  likelihood: ess
  temperature: 1.0
  hard_counts: false
  window: 1
  model: auto
  state_change: true
  explore_episodes: auto
  explore: auto
  new_policy_init: from_best
  start: compare
  start_margin: 1.0
  start_cluster_margin: 3.0
  keep_optimizer_state: true
  shared: []
  graft:
  - trunk
  - log_std
learner:
  name: reinforce
  gamma: 0.99
  max_grad_norm: 1.0
  loss:
    _target_: llirl.objectives.ReinforceLoss
    gamma: ${learner.gamma}
    normalize_returns: false
  optimizer:
    _target_: torch.optim.SGD
    lr: 0.02
logger:
  _target_: llirl.trainer.csv_logger.HeaderCSVLogger
  exp_name: logs
seed: 4
device: cpu
threads: 1
schedule:
  kind: iid
  num_tasks: 3
  jitter: 0.0
  order: random
  block: 5
  step: 0.05
  num_periods: 50
  tasks_file: null
  label_column: false
eval:
  every: 10
  probe: 5
  tasks: 50
  episodes: null
train:
  iterations: 100
  episodes: 16
policy:
  hidden:
  - 200
  - 200
  init_std: 1.0
checkpoint:
  keep: 2
progress: false
resume: false
overwrite: false
