# One lifelong run: `python -m pipelines.lifelong [overrides]`. Every key can be overridden.
defaults:
  - run_schema              # typed schema of the keys below (llirl/schema.py)
  - method: llirl             # how policies are chosen and kept across periods (llirl|ca|...)
  - learner: reinforce        # the policy-gradient learner inside each period
  - env: navigation/goal      # the dynamic environment (navigation/goal|puddle|both, locomotion/...);
                              # after learner, so that a locomotion env can make ppo the default
  - logger: csv               # where the metrics go (csv|tensorboard|wandb|none)
  - _self_

seed: 0                       # seeds every random stream of the run
device: cpu                   # where tensors live
threads: 1                    # torch intra-op threads (null: torch's default); 1 is fastest for these sizes

schedule:
  num_periods: null           # T; null: the rows of tasks_file, else 50 (the paper's)
  tasks_file: null            # a .npy or .csv of shape [T, task_dim] used instead of sampling

train:
  iterations: 100             # policy iterations per period
  episodes: 16                # m: episodes per iteration, run as one batch

policy:
  hidden: [200, 200]          # hidden layer sizes of the Gaussian MLP actor
  init_std: 1.0               # initial action standard deviation

progress: true                # show a progress bar over periods and iterations
resume: false                 # continue the run in hydra.run.dir after its last finished period

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
