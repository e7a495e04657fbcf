# @package _global_
# BAPP-SIG and BAPP-TID with tuned constants, scored in the Fig. 3 setting on the paper presets'
# seed (0, trials 0..24): held-out trials, since the studies (tune_sig, tune_tid) ran on seed
# 1000. One job per conf/tuned/ option (planner x lethality). REPORT.md pairs these rows with
# the fig3 rows of the same seed (same hazard maps) and says whether any claim's verdict moves.
# A separate, labelled configuration: the paper's defaults (docs/model.md §6) are not changed by it.
defaults:
  - override /team: single

experiment: fig3_tuned
path_length: 15            # T (docs/model.md §8)
rounds: 100                # deployments per trial (docs/model.md §8)
trials: 25                 # Monte Carlo trials (docs/model.md §8), the same trials as fig3
seed: 0                    # the fig3 seed: the tuning never saw these trials
grid:
  rows: 10                 # grid height in cells (docs/model.md §8: 10x10)
  cols: 10                 # grid width in cells
team:
  explorers: 1             # a single robot (docs/model.md §8)

hydra:
  sweeper:
    params:
      tuned: sig_07,sig_09,tid_07,tid_09
