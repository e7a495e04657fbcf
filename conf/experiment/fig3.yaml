# @package _global_
# Paper Fig. 3, proof of concept (docs/model.md §8): one explorer on a 10x10 grid, T = 15, 100 rounds,
# 25 trials, every planner at lethality 0.7 and 0.9. Run it with `bapp-run -m +experiment=fig3`.
defaults:
  - override /team: single

experiment: fig3
path_length: 15            # T (docs/model.md §8)
rounds: 100                # deployments per trial (docs/model.md §8)
trials: 25                 # Monte Carlo trials (docs/model.md §8)
grid:
  rows: 10                 # grid height in cells (docs/model.md §8: 10x10)
  cols: 10                 # grid width in cells
team:
  explorers: 1             # a single robot (docs/model.md §8)

hydra:
  sweeper:
    params:
      planner: random,std_itp,sig,tid
      lethality: 0.7,0.9
