# LLIRL exactly as Algorithm 1 reads: raw units, constant sigma (eq. 11), the product over all
# samples, uniform exploration, and the candidate judged as initialised (random weights, no split).
defaults:
  - llirl
  - override mixture: mlp    # the paper's MLPs
  - _self_
name: llirl_literal
zeta: 1.0
window: 4
state_change: false         # g2/g3 predict the next state, as the paper's models do
normalise: false
likelihood: sum
explore: uniform
start: cluster
graft: []
mixture:
  candidate_fit_epochs: 0
  holdout: 0.0
