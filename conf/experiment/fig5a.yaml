# @package _global_
# Paper Fig. 5a, scalability (docs/model.md §8): BAPP-TID teams of n = 3, 5, 7, 15 explorers in radial
# sectors around a fixed base, 20x20 grid, T = 15, lambda = 0.9, 40 rounds, 25 trials.
# Run it with `bapp-run -m +experiment=fig5a`.
defaults:
  - override /planner: tid
  - override /team: radial

experiment: fig5a
lethality: 0.9             # (docs/model.md §8)
path_length: 15            # T (docs/model.md §8)
rounds: 40                 # rounds per trial (docs/model.md §8)
trials: 25                 # Monte Carlo trials (docs/model.md §8)
grid:
  rows: 20                 # grid height in cells (docs/model.md §8: 20x20)
  cols: 20                 # grid width in cells
team:
  relocate: false          # no base relocation in fig5a (docs/model.md §8)

hydra:
  sweeper:
    params:
      team.explorers: 3,5,7,15
