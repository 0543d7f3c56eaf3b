# Weights & Biases through torchrl's WandbLogger. Offline by default: no network and no account
# needed; the run is written to <run dir>/wandb/offline-run-*/ and `wandb sync <that folder>`
# uploads it later. `logger.offline=false` streams to the server instead (after `wandb login`).
defaults:
  - wandb_schema
  - _self_
_target_: torchrl.record.loggers.WandbLogger
exp_name: ${method.name}-${env.name}-seed${seed}  # the W&B run name
offline: true                 # false: log to the W&B server as the run goes
project: llirl                # the W&B project
entity: null                  # the W&B user or team (null: your default entity)
group: null                   # groups runs in the W&B UI, e.g. logger.group=paper_nav_goal
tags: []                      # W&B tags, e.g. 'logger.tags=[paper,typeI]'
id: null                      # the W&B run id (null: a new one per process)
log_env_packages: false       # also store the Python and package versions in the W&B config
settings:                     # wandb.Settings of the run
  console: "off"              # do not copy the terminal (progress bar) into the W&B run
