# @package _global_
# BAPP-TID at lambda = 0.7 with the best constants of the Optuna study
# `bapp-run -m experiment=tune_tid lethality=0.7`:
#   30 candidates of 10 trials on seed 1000, objective weighted; best objective 1.72155 (lower is better).
# Written by `make tune`; read by the preset fig3_tuned, which scores them on held-out trials.
defaults:
  - override /planner: tid

lethality: 0.7                    # the lethality the constants were tuned at
planner:
  theta_early: 0.00769191688803   # early-phase trigger threshold (docs/model.md §6: 0.01)
  eps_max: 0.0314463797239        # late-phase threshold start (docs/model.md §6: 0.01)
  kappa: 3.71804544203e-05        # its fall per deployment (docs/model.md §6: 0.0001)
  tau: 5                          # window of the progress test (docs/model.md §6: 3)
