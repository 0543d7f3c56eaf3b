# torchrl's CSV logger, writing into the run directory (logs/scalars/*.csv, a step,value header).
defaults:
  - logger_schema
  - _self_
_target_: llirl.trainer.csv_logger.HeaderCSVLogger
exp_name: logs
