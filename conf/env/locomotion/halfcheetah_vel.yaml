# HalfCheetah (gymnasium's MuJoCo model) running at a target velocity in [0, 2.0]: observation 20, 6 actuators.
defaults:
  - locomotion_schema
  - override /learner@_global_.learner: ppo   # the default learner here (learner=... still wins)
  - _self_
_target_: llirl.envs.LocomotionEnv
name: locomotion/halfcheetah_vel
robot: halfcheetah
horizon: 100                  # H: the time limit of an episode
velocity_range: null          # [low, high] of the target velocity; null: [0, 2.0], the paper's
