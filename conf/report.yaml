# `python -m pipelines.report 'runs=[multirun/2026-12-12/10-00-00,outputs/x]' out=reports/nav`:
# tables and figures of the paper from run directories. Every key can be overridden.
defaults:
  - override hydra/job_logging: none    # the report writes no log file
  - override hydra/hydra_logging: none
  - _self_

runs: ???                     # run directories (holding summary.json) or folders searched for them; one path or a list
out: report                   # the directory the tables and figures are written to
seed: 0                       # seeds the bootstrap's random generator
bootstrap: 1000               # bootstrap resamples per confidence band
confidence: 0.95              # coverage of the bands
threshold: null               # time-to-threshold return; null: per environment, CA's final return (else the lowest final return)
cluster_periods: [10, 25, 50] # cluster maps: one panel per period p, showing periods 1..p
formats: [png, svg]           # figure formats (png, svg, pdf)
include_incomplete: false     # report runs whose status is not "complete" (their finished periods) instead of skipping them

hydra:
  output_subdir: null         # no .hydra/ folder
  job:
    chdir: false
  run:
    dir: .                    # no outputs/ folder: the report writes only to `out`
