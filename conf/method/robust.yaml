# Robust: a policy pre-trained with domain randomisation, restarted and adapted every period.
defaults:
  - robust_schema
  - _self_
_target_: llirl.methods.Robust
name: robust
pretrain_iterations: ${train.iterations}   # pre-training iterations (m episodes, one random task per row)
pretrain_cache: true                      # reuse a universal policy trained with the same settings
pretrain_cache_dir: null                  # null: $LLIRL_CACHE_DIR or ~/.cache/llirl
