# Adaptive: an LSTM policy over the last observations, pre-trained with domain randomisation,
# restarted and adapted every period.
defaults:
  - adaptive_schema
  - _self_
_target_: llirl.methods.Adaptive
name: adaptive
history: 5                                # observations in the policy's window
embed: 200                                # ReLU embedding width
hidden: 200                               # LSTM width
pretrain_iterations: ${train.iterations}   # pre-training iterations (m episodes, one random task per row)
pretrain_cache: true                      # reuse a universal policy trained with the same settings
pretrain_cache_dir: null                  # null: $LLIRL_CACHE_DIR or ~/.cache/llirl
