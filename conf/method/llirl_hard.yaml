# LLIRL with hard CRP counts (each period counts once, for its chosen cluster).
defaults:
  - llirl
  - _self_
name: llirl_hard
hard_counts: true
