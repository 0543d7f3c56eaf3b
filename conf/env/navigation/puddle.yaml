# Type II: the puddles change; environment model g2 (next state).
defaults:
  - navigation_schema
  - _self_
_target_: llirl.envs.NavigationEnv
name: navigation/puddle           # the name written to summary.json
variant: puddle
horizon: 100                  # H: the time limit of an episode
model: g2                     # the environment-model form LLIRL clusters with
explore_episodes: 1           # LLIRL's exploration batches per period (method.explore_episodes: null)
explore: env                  # LLIRL explores with the env's own explorer (method.explore: null): waypoints
                              # all over the square the puddles lie in, the same way every period; uniform
                              # actions from the start reach a puddle on 0.1-2% of their steps
noise_dof: .inf               # Gaussian environment-model noise (method.mixture.noise_dof: null): the steps a puddle
                              # slows are the evidence here, not outliers to weigh down
prior_precision: 0.1          # the models' prior precision (method.mixture.prior_precision: null); null: the first
                              # period's data choose it, and where its puddles lie off the explorer's paths its
                              # smooth data chose 1e-4, under which later layouts' puddles read as noise
