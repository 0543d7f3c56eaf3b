# torchrl's CSV logger, writing into the run directory (logs/scalars/*.csv).
_target_: torchrl.record.loggers.CSVLogger
exp_name: logs
