# @package _global_
# Sensitivity of the Fig. 3 comparison to two choices the paper leaves open:
#   - world.density: P(cell is a hazard) of the Bernoulli ground truth; unstated in the paper
#     (docs/model.md §1 default 0.2);
#   - robots.explorer_malfunction: gamma, the per-step malfunction of an explorer; the paper's
#     10 % makes a 15-step path fail 1 - 0.9^15 = 79 % of the time with no hazard at all.
# The four Fig. 3 planners on the Fig. 3 world (10x10, one explorer, T = 15, lambda = 0.9),
# over a 3 x 4 grid of (density, gamma); fewer rounds and trials than fig3 to keep the 48
# cells affordable. Run it with `bapp-run -m +experiment=sensitivity`; `bapp-figures` draws
# outputs/figures/sensitivity.png and the ranking table of REPORT.md from it.
defaults:
  - override /team: single

experiment: sensitivity
lethality: 0.9             # the high-lethality setting of Fig. 3 (docs/model.md §8)
path_length: 15            # T (docs/model.md §8)
rounds: 60                 # deployments per trial (fig3 uses 100; the ranking settles earlier)
trials: 10                 # Monte Carlo trials per cell
grid:
  rows: 10                 # the Fig. 3 grid (docs/model.md §8: 10x10)
  cols: 10                 # grid width in cells
team:
  explorers: 1             # a single robot, as in Fig. 3 (docs/model.md §8)

hydra:
  sweeper:
    params:
      planner: random,std_itp,sig,tid
      world.density: 0.1,0.2,0.3
      robots.explorer_malfunction: 0.01,0.03,0.05,0.1
