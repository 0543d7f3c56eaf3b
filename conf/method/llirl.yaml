# LLIRL: policies and environment models clustered online (CRP prior, EM), Algorithm 1.
defaults:
  - llirl_schema
  - _self_
_target_: llirl.methods.LLIRL
name: llirl
zeta: 1.0e-9                  # CRP concentration: larger opens new clusters more readily (0: CA)
mixture: conjugate            # conjugate: Bayesian linear models on random features, exact online posterior;
                              # mlp: the paper's 2 x 200 MLPs trained by EM (the settings marked "mlp" below)
num_features: 256             # conjugate: random Fourier features on top of a constant and the inputs
lengthscale: null             # conjugate: their lengthscale, relative to a normalised input's norm;
                              # null: the first period's data choose it (largest marginal likelihood)
prior_precision: null         # conjugate: the weights' prior precision relative to the noise's; null: as above
window: 1                     # h: consecutive (s, a) steps in one environment-model sample (the paper: 4)
sigma: 0.25                   # mlp: the constant std of the Gaussian likelihood (eq. 11)
min_sigma: 0.05               # conjugate: prior guess of the noise std, as a fraction of the targets' spread
noise_dof: null               # conjugate: Student-t noise with these degrees of freedom (steps no smooth model
                              # fits weigh little); .inf: Gaussian noise (the exact conjugate model);
                              # null: the env config's (env.noise_dof: 4 unless it says otherwise)
normalise: true               # models on inputs and targets scaled by the first period's statistics
likelihood: ess               # ess: in effective samples (the log predictive over the integrated autocorrelation
                              # time of the per-step ratios); episode: mean over an episode's windows, summed
                              # over episodes; sum: log of eq. 11's product; mean: per-sample mean x temperature
temperature: 1.0              # scale of the mean log-likelihood (likelihood=mean only)
hard_counts: false            # CRP table sizes: false sums posteriors (eq. 14), true counts assignments
model: null                   # environment model g1|g2|g3; null: the env config's (env.model)
model_hidden: [200, 200]      # hidden sizes of every environment model
model_lr: 0.001               # beta: M-step learning rate, scaled by each model's posterior
model_optimizer: adam         # adam | sgd (sgd is eq. 18 literally)
model_batch_size: 32          # minibatch size of the M-step
model_epochs: 1               # mlp: passes over the period's samples per M-step
em_steps: 5                   # at most this many EM iterations per period
em_tol: 0.001                 # EM stops when no posterior entry moves more than this
candidate_init: random        # the new-cluster candidate starts random | copy_best (best-fitting model)
candidate_fit_epochs: 1       # mlp: passes fitting the candidate to part of the period's data (0: none)
holdout: 0.5                  # fraction of exploration episodes the expansion test is judged on
explore_episodes: null        # uniform-policy batches of m episodes per period, for inference only;
                              # null: the env config's (env.explore_episodes: 1 navigation, 3 locomotion)
explore: null                 # exploration's behaviour policy: uniform (the paper) | policy (the last
                              # trained) | mixed (half the episodes each) | frozen (a fixed snapshot);
                              # null: the env config's (env.explore: uniform unless it says otherwise)
new_policy_init: from_best    # a new cluster's policy: from_best | from_last | random
start: compare                # cluster: start each period from the cluster's policy (the paper);
                              # compare: one batch with it and one with the last-trained policy, start from the better
keep_optimizer_state: true    # keep the learner's optimiser state per cluster
shared: []                    # actor entries every cluster shares (names or module prefixes): [] keeps whole
                              # policies apart (the paper); e.g. [log_std] or [mean_net.0, mean_net.2, log_std]
graft: [trunk, log_std]       # start: compare: entries a third candidate takes from the last-trained policy (here
                              # the cluster's output layer on the last trunk); []: two candidates only
