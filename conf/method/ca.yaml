# CA: one policy continuously adapted across all periods.
defaults:
  - ca_schema
  - _self_
_target_: llirl.methods.ContinualAdaptation
name: ca
