# LLIRL: policies and environment models clustered online (CRP prior, EM), Algorithm 1.
defaults:
  - llirl_schema
  - mixture: conjugate        # the environment models' family: conjugate | mlp (conf/method/mixture/);
                              # its own settings are method.mixture.<key>
  - _self_
_target_: llirl.methods.LLIRL
name: llirl
zeta: 1.0e-9                  # CRP concentration: larger opens new clusters more readily (0: CA)
# the settings below as far as hard_counts are the mixture's, whichever family it is
window: 1                     # h: consecutive (s, a) steps in one environment-model sample (the paper: 4)
normalise: true               # models on inputs and targets scaled by the first period's statistics
likelihood: ess               # ess: in effective samples (the log predictive over the integrated autocorrelation
                              # time of the per-step ratios); episode: mean over an episode's windows, summed
                              # over episodes; sum: log of eq. 11's product; mean: per-sample mean x temperature
temperature: 1.0              # scale of the mean log-likelihood (likelihood=mean only)
hard_counts: false            # CRP table sizes: false sums posteriors (eq. 14), true counts assignments
model: auto                   # environment model g1|g2|g3|gr; auto: what the env's tasks change (g1 the
                              # reward, gr through its published input, g2 the dynamics, g3 both)
state_change: true            # g2/g3 predict the change of state s' - s (false: the next state s', the paper)
explore_episodes: auto        # exploration batches of m episodes per period, for inference only;
                              # auto: 3 on an env that publishes its reward's input (locomotion), else 1
explore: auto                 # exploration's behaviour policy: uniform (the paper) | env (the env's own
                              # explorer) | policy (the last trained) | mixed (half the episodes each) |
                              # frozen (a fixed snapshot); auto: env where the tasks differ in a few places
                              # of the dynamics alone (Type II), else uniform
# auto: LLIRL decides from what the env says of itself (llirl/methods/env_fit.py)
new_policy_init: from_best    # a new cluster's policy: from_best | from_last | random
start: compare                # cluster: start each period from the cluster's policy (the paper);
                              # compare: one batch with it and one with the last-trained policy, start from the better
start_margin: 1.0             # compare: a candidate replaces the running policy when its mean return is higher by
                              # more than this many standard errors of the paired difference (0: any higher mean)
start_cluster_margin: null    # compare: the margin the cluster's own policy must clear against the one kept
                              # (null: start_margin); starting from it sets aside the trunk trained since
keep_optimizer_state: true    # keep the learner's optimiser state per cluster
shared: []                    # actor entries every cluster shares (names or module prefixes): [] keeps whole
                              # policies apart (the paper); e.g. [log_std] or [mean_net.0, mean_net.2, log_std]
graft: [trunk, log_std]       # start: compare: entries a third candidate takes from the last-trained policy (here
                              # the cluster's output layer on the last trunk); []: two candidates only
