# MAML: a meta-policy trained to adapt with policy-gradient steps, restarted and adapted every period.
defaults:
  - maml_schema
  - _self_
_target_: llirl.methods.MAML
name: maml
meta_batch: 16                            # tasks per meta-iteration, run as one batched rollout
inner_lr: ${learner.optimizer.lr}          # inner step size: the execution-time learner's
inner_steps: 1                            # inner adaptation steps per task
inner_max_grad_norm: ${learner.max_grad_norm}  # inner gradient-norm clip, as the learner's
first_order: false                        # true drops the second-order terms
outer_lr: 0.001                           # Adam step size of the outer (meta) update
pretrain_iterations: ${train.iterations}   # meta-iterations
pretrain_checkpoint_s: 60                 # seconds between saves of the meta-training's progress (resume=true continues it)
pretrain_cache: true                      # reuse a meta-policy trained with the same settings
pretrain_cache_dir: null                  # null: $LLIRL_CACHE_DIR or ~/.cache/llirl
