# Type II: the puddles change; environment model g2 (next state).
defaults:
  - navigation_schema
  - _self_
_target_: llirl.envs.NavigationEnv
name: navigation/puddle           # the name written to summary.json
variant: puddle
horizon: 100                  # H: the time limit of an episode
