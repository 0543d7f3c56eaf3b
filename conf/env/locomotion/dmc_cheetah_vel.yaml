# dm_control's cheetah (suite physics via torchrl's DMControlEnv) running at a target velocity in
# [0, 2.0]: observation 17 (the suite's, flattened), 6 actuators; the reward is 0.0 - 1.0 |v_x - v_goal|.
defaults:
  - dmc_schema
  - override /learner@_global_.learner: ppo   # the default learner here (learner=... still wins)
  - _self_
_target_: llirl.envs.DMControlVelocityEnv
name: locomotion/dmc_cheetah_vel
domain: cheetah
horizon: 100                  # H: the time limit of an episode, in control steps
velocity_range: [0.0, 2.0]    # [low, high] of the target velocity
alive_bonus: 0.0               # constant reward per step
velocity_coef: 1.0             # c in alive - c |v_x - v_goal|
