# PPO (clipped surrogate) with GAE over the linear feature baseline: the paper's locomotion learner.
defaults:
  - ppo_schema
  - _self_
name: ppo
gamma: 0.99                   # discount of the returns the baseline is fitted to, in (0, 1]
epochs: 5                     # full-batch optimisation epochs per iteration
max_grad_norm: 1.0            # gradient-norm clip before each Adam step (the authors' PPO clips at 1.0)
loss:
  _target_: llirl.objectives.MaskedPPOLoss
  clip_epsilon: 0.2           # the ratio clip
  entropy_coeff: 0.0          # entropy bonus weight (0: none, the paper's)
advantage:
  _target_: llirl.objectives.LinearBaselineAdvantage
  gamma: ${learner.gamma}
  lmbda: 1.0                  # GAE's lambda
  reg_coeff: 1.0e-5           # ridge coefficient of the baseline fit
  normalize: true             # standardise the advantage over the batch's valid steps
optimizer:
  _target_: torch.optim.Adam
  lr: 1.0e-3
