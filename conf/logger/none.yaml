# No metric logging (summary.json and returns.npy are still written).
_target_: null
