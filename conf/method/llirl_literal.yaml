# LLIRL exactly as Algorithm 1 reads: the candidate is judged as initialised (random), no split.
defaults:
  - llirl
  - _self_
name: llirl_literal
candidate_fit_epochs: 0
holdout: 0.0
