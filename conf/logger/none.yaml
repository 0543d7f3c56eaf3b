# No metric logging (summary.json and returns.npy are still written).
defaults:
  - logger_schema
  - _self_
_target_: null
