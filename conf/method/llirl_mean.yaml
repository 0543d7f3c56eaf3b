# The paper's MLP mixture (as llirl_holdout) with the tempered per-sample mean log-likelihood
# instead of eq. 11's sum.
defaults:
  - llirl_holdout
  - _self_
name: llirl_mean
likelihood: mean
temperature: 3.0
