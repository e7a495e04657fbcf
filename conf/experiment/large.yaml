# @package _global_
# A site-scale mission: 1 m cells over a square kilometre, a swarm of 500 disposable
# BAPP-TID explorers in radial sectors around a relocating base, lambda = 0.9, T = 15.
# Run it with `bapp-run +experiment=large`. On the 2-core reference machine a trial of 40 rounds
# takes 12-15 s on one core (about 0.3 s a round; docs/performance.md, "Large maps"), a worker peaks near
# 330 MB, so the 2 trials below run side by side on the two cores in well under a minute.
defaults:
  - override /planner: tid
  - override /team: relocating

experiment: large
lethality: 0.9             # lambda = P(fail | step on a hazard)
path_length: 15            # T
rounds: 40                 # rounds per trial (500 deployments each)
trials: 2                  # Monte Carlo trials
grid:
  rows: 1000               # grid height in cells (1 km at 1 m cells)
  cols: 1000               # grid width in cells
team:
  explorers: 500           # robots deployed per round, one per sector
  relocate: true           # base relocation (Alg. 2) every relocate_every rounds
