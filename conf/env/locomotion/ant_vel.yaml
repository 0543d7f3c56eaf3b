# Ant (gymnasium's MuJoCo model) running at a target velocity in [0, 0.5]: observation 111, 8 actuators.
defaults:
  - locomotion_schema
  - override /learner@_global_.learner: ppo   # the default learner here (learner=... still wins)
  - _self_
_target_: llirl.envs.LocomotionEnv
name: locomotion/ant_vel
robot: ant
horizon: 100                  # H: the time limit of an episode
velocity_range: null          # [low, high] of the target velocity; null: [0, 0.5], the paper's
