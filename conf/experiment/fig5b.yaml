# @package _global_
# Paper Fig. 5b, fixed energy budget n*T = 105 (docs/model.md §8): BAPP-TID teams 15x7, 7x15, 5x21
# and 3x35 (explorers x path length, T = budget.energy // team.explorers), base relocation
# on, 20x20 grid, lambda = 0.9, 40 rounds, 25 trials. Run it with `bapp-run -m +experiment=fig5b`.
defaults:
  - override /planner: tid
  - override /team: relocating

experiment: fig5b
lethality: 0.9             # (docs/model.md §8)
rounds: 40                 # rounds per trial (docs/model.md §8)
trials: 25                 # Monte Carlo trials (docs/model.md §8)
grid:
  rows: 20                 # grid height in cells (docs/model.md §8: 20x20)
  cols: 20                 # grid width in cells
team:
  relocate: true           # base relocation on (docs/model.md §8)
budget:
  energy: 105              # n*T per round; path_length is ignored when this is set (docs/model.md §8)

hydra:
  sweeper:
    params:
      team.explorers: 15,7,5,3
