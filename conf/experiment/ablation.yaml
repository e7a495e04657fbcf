# @package _global_
# Ablation of BAPP's mechanisms on the Fig. 3 world (10x10, one explorer, T = 15,
# 100 deployments, lambda = 0.9, 25 trials). This file holds the world of both halves; each
# half is its own preset, because a planner accepts only the keys it reads:
#   - ablation_tid: BAPP-TID = broad alpha sweep + entropy-triggered high-fidelity robots, a
#     2 x 2 factorial: planner.alphas = [1.0] (Shannon only) or the broad sweep (docs/model.md §6),
#     times team.hifi_pool = 0 (the trigger has no robot to send) or 20 (docs/model.md §6 default);
#   - ablation_sig: BAPP-SIG's alpha-hat schedule, planner.alpha_schedule = loss (Alg. 1:
#     alpha-hat follows the losses) or fixed (alpha-hat stays at alpha_min).
#   bapp-run -m +experiment=ablation_tid
#   bapp-run -m +experiment=ablation_sig
defaults:
  - override /team: single

experiment: ablation
lethality: 0.9             # the high-lethality setting of Fig. 3 (docs/model.md §8)
path_length: 15            # T (docs/model.md §8)
rounds: 100                # deployments per trial (docs/model.md §8 fig3)
trials: 25                 # Monte Carlo trials (docs/model.md §8 fig3)
grid:
  rows: 10                 # the Fig. 3 grid (docs/model.md §8: 10x10)
  cols: 10                 # grid width in cells
team:
  explorers: 1             # a single robot, as in Fig. 3 (docs/model.md §8)
