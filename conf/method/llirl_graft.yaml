# LLIRL whose start comparison has a third candidate: the cluster's own output layer on the trunk
# trained last (the policy that has learned in every period so far); the cluster's own policy,
# which sets the trunk back, must beat that graft and the last policy by one combined standard
# error. At or above the default at 10, 25 and 100 iterations a period on navigation, above CA at
# 10 where the default trails it; one more batch of m episodes at most period starts.
defaults:
  - llirl
  - _self_
name: llirl_graft
graft: [trunk, log_std]
