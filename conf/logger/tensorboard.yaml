# TensorBoard through torchrl's TensorboardLogger: event files in <run dir>/logs/, the run
# configuration as hparams. `tensorboard --logdir <sweep dir>` shows a sweep's runs side by side.
defaults:
  - tensorboard_schema
  - _self_
_target_: torchrl.record.loggers.TensorboardLogger
exp_name: logs                # the folder of the run directory the event files go to
