# LLIRL with a policy trunk shared by the whole library: every cluster keeps its own output layer,
# while the hidden layers and the exploration noise learn in every period (as CA's one policy does).
# For short periods: on navigation it is above CA, and at or above the default, at 10 and 25
# iterations a period; with 100 iterations the default's separate policies start better.
defaults:
  - llirl
  - _self_
name: llirl_trunk
shared: [trunk, log_std]
