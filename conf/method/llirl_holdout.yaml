# LLIRL's earlier default: raw units, constant sigma, eq. 11's sum, and a candidate fitted for one
# fixed pass on half the exploration episodes, judged on the other half.
defaults:
  - llirl
  - _self_
name: llirl_holdout
mixture: mlp
zeta: 1.0
window: 4
normalise: false
likelihood: sum
candidate_init: random
candidate_fit_epochs: 1
holdout: 0.5
explore: uniform
start: cluster
graft: []
