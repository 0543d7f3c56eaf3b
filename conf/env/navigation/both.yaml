# Type III: goal and puddles change; environment model g3 (reward and next state).
defaults:
  - navigation_schema
  - _self_
_target_: llirl.envs.NavigationEnv
name: navigation/both           # the name written to summary.json
variant: both
horizon: 100                  # H: the time limit of an episode
