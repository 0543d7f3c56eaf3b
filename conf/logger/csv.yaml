# torchrl's CSV logger, writing into the run directory (logs/scalars/*.csv).
defaults:
  - logger_schema
  - _self_
_target_: torchrl.record.loggers.CSVLogger
exp_name: logs
