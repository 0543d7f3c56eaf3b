# @package _global_
# LLIRL with fewer or more clusters on Type I (the paper's Table 3: L = 1 is CA, 4 to 6 suffice):
# a sweep over the CRP concentration zeta under the paper's protocol (T = 50, 100 iterations of
# m = 16 episodes), seed 0.
#   python -m pipelines.lifelong -m +experiment=cluster_study
# Runs land in multirun/cluster_study/<date>_<time>/zeta_<zeta>/seed_<seed>/.
#
# zeta only shapes the clustering when the likelihood margins between models are on the scale of
# log(zeta). The default `likelihood: sum` adds up hundreds of samples, so margins run to
# thousands of nats and even zeta = 1e-300 leaves 8 clusters (seed 0); the study therefore uses
# the per-sample mean log-likelihood (`likelihood: mean`, `temperature: 1`). Clusters measured on
# seed 0 (the inference does not depend on the policy, so short runs give the same clusters):
# zeta  0  0.001  0.002  0.005  0.01  0.012  0.013  0.014  0.015  0.016  0.017  0.0175-0.03  0.1 1
# L     1      1      2      3     4      5      4      5      7      5      5            7    8 16
# Between 0.01 and 0.02 the count is not monotone in zeta, and no zeta gave 6 on seed 0.
defaults:
  - override /env: navigation/goal
  - override /method: llirl

method:
  likelihood: mean            # per-sample mean log-likelihood times temperature
  temperature: 1.0
seed: 0
schedule:
  num_periods: 50             # T
train:
  iterations: 100             # policy iterations per period
  episodes: 16                # m
progress: false               # sweeps run unattended: summary.json and the logger tell the story

hydra:
  sweeper:
    params:
      method.zeta: 0,0.002,0.005,0.01,0.016,0.02  # L = 1, 2, 3, 4, 5, 7 on seed 0
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: zeta_${method.zeta}/seed_${seed}  # sweeping more keys? add them here
