# One task drawn, then moved a little every period (a Gaussian step, clipped to the task box).
defaults:
  - iid
  - _self_
kind: drift
step: 0.05                    # std of the step per period and coordinate
