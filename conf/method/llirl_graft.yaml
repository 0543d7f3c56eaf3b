# LLIRL whose start comparison has a third candidate: the cluster's own output layer on the trunk
# trained last (the policy that has seen every period so far). Separate policies as the default;
# the graft keeps more of what the last policy learned when periods are short. One more batch of
# m episodes at most period starts.
defaults:
  - llirl
  - _self_
name: llirl_graft
graft: [trunk, log_std]
