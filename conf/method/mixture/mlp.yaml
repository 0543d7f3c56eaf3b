# The paper's environment models: a 2 x 200 MLP per cluster with a constant-sigma Gaussian
# likelihood (eq. 11), trained by EM with gradient M-steps (llirl.mixture.MLPEnvMixture).
# Chosen by method/mixture=mlp; its keys are method.mixture.<key>.
defaults:
  - mlp_schema
  - _self_
_target_: llirl.mixture.MLPEnvMixture
_partial_: true               # LLIRL builds it once the env's sizes are known
hidden: [200, 200]            # hidden sizes of every environment model
sigma: 0.25                   # the constant std of the Gaussian likelihood (eq. 11)
model_lr: 0.001               # beta: M-step learning rate, scaled by each model's posterior
model_optimizer: adam         # adam | sgd (sgd is eq. 18 literally)
model_batch_size: 32          # minibatch size of the M-step
model_epochs: 1               # passes over the period's samples per M-step
em_steps: 5                   # at most this many EM iterations per period
em_tol: 0.001                 # EM stops when no posterior entry moves more than this
candidate_init: random        # the new-cluster candidate starts random | copy_best (best-fitting model)
candidate_fit_epochs: 1       # passes fitting the candidate to part of the period's data (0: none)
holdout: 0.5                  # fraction of exploration episodes the expansion test is judged on
