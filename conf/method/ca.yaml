# CA: one policy continuously adapted across all periods.
_target_: llirl.methods.ContinualAdaptation
name: ca
