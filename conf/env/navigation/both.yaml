# Type III: goal and puddles change; environment model g3 (reward and next state).
defaults:
  - navigation_schema
  - _self_
_target_: llirl.envs.NavigationEnv
name: navigation/both           # the name written to summary.json
variant: both
horizon: 100                  # H: the time limit of an episode
model: g3                     # the environment-model form LLIRL clusters with
explore_episodes: 1           # LLIRL's exploration batches per period (method.explore_episodes: null)
noise_dof: .inf               # Gaussian environment-model noise (method.mixture.noise_dof: null): the steps a puddle
                              # blocks are evidence of the layout, not outliers to weigh down
