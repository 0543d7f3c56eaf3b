# Type I: the goal changes; environment model g1 (reward).
defaults:
  - navigation_schema
  - _self_
_target_: llirl.envs.NavigationEnv
name: navigation/goal           # the name written to summary.json
variant: goal
horizon: 100                  # H: the time limit of an episode
