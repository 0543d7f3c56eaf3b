# dm_control's hopper (suite physics via torchrl's DMControlEnv) running at a target velocity in
# [0, 1.0]: observation 15 (the suite's, flattened), 4 actuators; the reward is 1.0 - 4.0 |v_x - v_goal|.
defaults:
  - dmc_schema
  - override /learner@_global_.learner: ppo   # the default learner here (learner=... still wins)
  - _self_
_target_: llirl.envs.DMControlVelocityEnv
name: locomotion/dmc_hopper_vel
domain: hopper
horizon: 100                  # H: the time limit of an episode, in control steps
velocity_range: [0.0, 1.0]    # [low, high] of the target velocity
alive_bonus: 1.0               # constant reward per step
velocity_coef: 4.0             # c in alive - c |v_x - v_goal|
