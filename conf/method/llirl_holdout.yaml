# LLIRL's earlier default: raw units, constant sigma, eq. 11's sum, and a candidate fitted for one
# fixed pass on half the exploration episodes, judged on the other half.
defaults:
  - llirl
  - override mixture: mlp    # the paper's MLPs, their candidate as method/mixture/mlp.yaml fits it
  - _self_
name: llirl_holdout
zeta: 1.0
window: 4
state_change: false         # g2/g3 predict the next state, as the paper's models do
normalise: false
likelihood: sum
explore: uniform
start: cluster
graft: []
