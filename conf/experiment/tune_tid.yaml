# @package _global_
# Tune BAPP-TID's trigger constants in the Fig. 3 setting with Optuna (pip install 'bapp[tune]'):
#   bapp-run -m experiment=tune_tid [lethality=0.7] [hydra.sweeper.n_trials=60]
# As tune_sig: each Optuna trial is one job of `trials` Monte Carlo trials on the tuning seed
# (1000), scored by tune.objective; the paper's defaults (docs/model.md §6) are left as they are.
defaults:
  - override /planner: tid
  - override /team: single
  - override /hydra/sweeper: optuna

experiment: tune_tid
path_length: 15            # the Fig. 3 setting (docs/model.md §8)
rounds: 100                # deployments per trial (docs/model.md §8)
lethality: 0.9             # tune at one lambda; lethality=0.7 for the other (docs/model.md §8)
grid:
  rows: 10                 # 10x10 (docs/model.md §8)
  cols: 10                 # grid width in cells
trials: 10                 # Monte Carlo trials per candidate
seed: 1000                 # tuning seeds, disjoint from the scoring seeds (seed 0, trials 0..24)
tune:
  objective: weighted      # entropy_auc + weight * robots lost / robots deployed
  weight: 1.0              # one lost robot per deployment weighs as much as the whole map's entropy

hydra:
  sweeper:
    direction: minimize
    study_name: tune_tid
    n_trials: 30           # candidates tried
    n_jobs: 1              # candidates at once (each uses `workers` processes)
    sampler:
      seed: 0              # the sampler's own seed: the same study every time
    params:
      planner.theta_early: tag(log, interval(0.001, 0.1))  # early-phase trigger threshold (docs/model.md §6: 0.01)
      planner.eps_max: tag(log, interval(0.001, 0.05))     # late-phase threshold start (docs/model.md §6: 0.01)
      planner.kappa: tag(log, interval(1e-6, 1e-3))        # its fall per deployment (docs/model.md §6: 1e-4)
      planner.tau: range(1, 8)                             # window of the progress test (docs/model.md §6: 3)
