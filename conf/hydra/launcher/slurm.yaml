# Slurm through submitit: the plugin's `submitit_slurm` with one lifelong run per Slurm task on one
# CPU (a run is single-threaded, `threads: 1`). Every key of `submitit_slurm` can be overridden:
#   python -m pipelines.lifelong -m hydra/launcher=slurm hydra.launcher.partition=cpu \
#       +experiment=paper_nav_goal seed=0,1,2
defaults:
  - submitit_slurm            # hydra-submitit-launcher's schema and defaults
  - _self_
cpus_per_task: 1              # CPUs per run; more do not make a run faster
mem_gb: 4                     # memory per run (a run needs about 1 GB)
timeout_min: 180              # minutes before Slurm stops a run (paper navigation runs: 3 to 40)
setup:                        # sbatch lines before the run: every thread pool at one thread
  - export OMP_NUM_THREADS=1
  - export MKL_NUM_THREADS=1
  - export OPENBLAS_NUM_THREADS=1
