# One lifelong run: `python -m pipelines.lifelong [overrides]`. Every key can be overridden.
defaults:
  - run_schema              # typed schema of the keys below (llirl/schema.py)
  - method: llirl             # how policies are chosen and kept across periods (llirl|ca|...)
  - learner: reinforce        # the policy-gradient learner inside each period
  - env: navigation/goal      # the dynamic environment (navigation/goal|puddle|both, locomotion/...);
                              # after learner, so that a locomotion env can make ppo the default
  - schedule: iid             # the task sequence (iid|recurring|cyclic|blocks|drift)
  - logger: csv               # where the metrics go (csv|tensorboard|wandb|none)
  - override hydra/job_logging: lifelong  # every line to lifelong.log, warnings to the terminal
  - _self_

seed: 0                       # seeds every random stream of the run
device: cpu                   # where tensors live
threads: 1                    # torch intra-op threads (null: torch's default); 1 is fastest for these sizes

train:
  iterations: 100             # policy iterations per period
  episodes: 16                # m: episodes per iteration, run as one batch

eval:
  every: 10                   # evaluate the method's period start on every task seen so far and on
                              # the probe tasks after every 10th period (and the last); 0: off
  probe: 5                    # probe tasks, drawn once from the task distribution (never in the sequence)
  tasks: 50                   # evaluate at most this many of the tasks seen (a fixed random sample of
                              # them; null: all), so that an evaluation's cost stays bounded
  episodes: null              # episodes per evaluated task; null: train.episodes (one batch)

policy:
  hidden: [200, 200]          # hidden layer sizes of the Gaussian MLP actor
  init_std: 1.0               # initial action standard deviation

checkpoint:
  keep: 2                     # checkpoints kept: checkpoint.pt (the newest) and the keep - 1 before it
                              # (checkpoint.1.pt, ...); a damaged newest one falls back to them; >= 1

progress: true                # show a progress bar over periods and iterations
resume: false                 # continue the run in hydra.run.dir after its last finished period
overwrite: false              # start over in a hydra.run.dir that holds a run (else refused)

hydra:
  job:
    chdir: false
    config:
      override_dirname:       # a sweep's job folders are named after what the job sets
        kv_sep: "-"           # multirun/<date>/<time>/method-ca_seed-0/
        item_sep: _
        exclude_keys: [resume, overwrite, progress]
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${folder_name:${hydra.job.override_dirname}}  # env=navigation/goal: env-navigation.goal
