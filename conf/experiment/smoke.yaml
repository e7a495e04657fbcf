# @package _global_
# A tiny, fast run of all four planners, used by the CLI tests: `bapp-run -m +experiment=smoke`.
# Without -m it runs one planner (sig).
defaults:
  - override /planner: sig
  - override /team: single

experiment: smoke
lethality: 0.9             # lambda (docs/model.md §1)
path_length: 4             # T, short paths for speed
rounds: 4                  # rounds per trial
trials: 2                  # Monte Carlo trials
grid:
  rows: 6                  # a 6x6 grid for speed
  cols: 6                  # grid width in cells

hydra:
  sweeper:
    params:
      planner: random,std_itp,sig,tid
