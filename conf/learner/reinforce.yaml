# REINFORCE without a critic (the paper's navigation learner).
defaults:
  - reinforce_schema
  - _self_
name: reinforce
gamma: 0.99                   # discount of the reward-to-go, in (0, 1]
max_grad_norm: 1.0            # gradient-norm clip (null: no clipping)
loss:
  _target_: llirl.objectives.ReinforceLoss
  gamma: ${learner.gamma}
  normalize_returns: false    # standardise the reward-to-go over each batch
optimizer:
  _target_: torch.optim.SGD
  lr: 0.02                    # alpha, the policy learning rate
