# @package _global_
# BAPP-SIG at lambda = 0.7 with the best constants of the Optuna study
# `bapp-run -m experiment=tune_sig lethality=0.7`:
#   30 candidates of 10 trials on seed 1000, objective weighted; best objective 1.79279 (lower is better).
# Written by `make tune`; read by the preset fig3_tuned, which scores them on held-out trials.
defaults:
  - override /planner: sig

lethality: 0.7                    # the lethality the constants were tuned at
planner:
  alpha_min: 0.947435471197       # alpha-hat with no robot lost (docs/model.md §6: 0.3)
  alpha_max: 2.0436966435         # alpha-hat with the whole pool lost (docs/model.md §6: 1.5)
  epsilon: 0.236597872996         # half-width of the alpha sweep (docs/model.md §6: 0.2)
