# K tasks drawn once, each held for `block` consecutive periods, in turn.
defaults:
  - iid
  - _self_
kind: blocks
num_tasks: 3                  # K
block: 5                      # periods per block
