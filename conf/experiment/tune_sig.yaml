# @package _global_
# Tune BAPP-SIG's alpha bounds in the Fig. 3 setting with Optuna (pip install 'bapp[tune]'):
#   bapp-run -m experiment=tune_sig [lethality=0.7] [hydra.sweeper.n_trials=60]
# Each Optuna trial is one job: `trials` Monte Carlo trials of one candidate setting, scored by
# tune.objective (lower is better). The study runs on its own seed (1000), never on the seed the
# paper presets and REPORT.md use (0), so tuned constants are judged on held-out trials. This is
# a separate, labelled configuration: the paper's defaults (docs/model.md §6) are not changed by it.
defaults:
  - override /planner: sig
  - override /team: single
  - override /hydra/sweeper: optuna

experiment: tune_sig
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
    study_name: tune_sig
    n_trials: 30           # candidates tried
    n_jobs: 1              # candidates at once (each uses `workers` processes)
    sampler:
      seed: 0              # the sampler's own seed: the same study every time
    params:
      planner.alpha_min: interval(0.05, 1.0)   # alpha-hat with no robot lost (docs/model.md §6: 0.3)
      planner.alpha_max: interval(1.0, 3.0)    # alpha-hat with the whole pool lost (docs/model.md §6: 1.5)
      planner.epsilon: interval(0.05, 0.5)     # half-width of the sweep (docs/model.md §6: 0.2)
