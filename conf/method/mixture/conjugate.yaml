# LLIRL's environment models, the default family: a Bayesian linear regression on random Fourier
# features per cluster, its posterior exact and online (llirl.mixture.EnvModelMixture).
# Chosen by method/mixture=conjugate; its keys are method.mixture.<key>.
defaults:
  - conjugate_schema
  - _self_
_target_: llirl.mixture.EnvModelMixture
_partial_: true               # LLIRL builds it once the env's sizes are known
num_features: 256             # random Fourier features on top of a constant and the inputs
lengthscale: null             # their lengthscale, relative to a normalised input's norm;
                              # null: the first period's data choose it (largest marginal likelihood)
prior_precision: auto         # the weights' prior precision relative to the noise's; null: chosen as above;
                              # auto: 0.1 where the tasks differ in a few places of the dynamics alone (Type II:
                              # its first period's smooth data would choose a prior too weak), else null
min_sigma: 0.05               # prior guess of the noise std, as a fraction of the targets' spread
noise_dof: auto               # Student-t noise with these degrees of freedom (steps no smooth model
                              # fits weigh little); .inf: Gaussian noise (the exact conjugate model);
                              # auto: .inf where the tasks differ in a few places (Types II and III), else 4
resolution: 0.15              # environments whose models differ by less than this fraction of the targets'
                              # spread (RMS over the explored inputs, the output that differs most) are one;
                              # above it the exact evidence judges; 0: the exact evidence alone (the paper's)
target_spread: auto           # what the resolution is a fraction of, in the targets' units; null: the first
                              # period's spread of the targets; auto: how far apart the env's tasks lie in
                              # reward where the env says (locomotion: c x range / 3) and the model predicts
                              # the reward alone (g1, gr), else null
resolution_clusters: 3        # past this many clusters the resolution grows with the library (r * L / this):
                              # fewer clusters on i.i.d. tasks, few-site revisits unchanged; 0: fixed
distance: shared              # how far apart two environments lie: shared (the joint distance over the inputs
                              # both explorations share), joint (how much one model fitted to both misfits each:
                              # the previous rule) or fits (the difference of their own fits, the first rule)
candidates: 64                # past this many clusters only the nearest this many get the exact evidence
                              # (its cost per cluster is most of an inference's); 0: every cluster
