# @package _global_
# What the mean-field belief loses (docs/model.md §11-§12), on the Fig. 3 world (10x10, one
# explorer, T = 15, 100 deployments, 25 trials, lambda = 0.7 and 0.9).
#   - Std-ITP and TID planned on the mean-field belief (belief.model=mean_field) and on the
#     marginals of the exact joint posterior (belief.model=joint). belief.track_joint=true keeps
#     the other belief beside in every cell, so every row carries entropy_joint, brier_joint,
#     logloss_joint and mf_gap on the very same trajectory (no decision changes).
#   - Std-ITP with the mutual_info objective (joint only). The sweeper takes the product of its
#     params, and mutual_info is refused for TID and for mean_field, so it is its own command:
#   bapp-run -m +experiment=meanfield
#   bapp-run -m +experiment=meanfield planner=std_itp belief.model=joint planner.objective=mutual_info
defaults:
  - override /team: single

experiment: meanfield
path_length: 15            # T (docs/model.md §8)
rounds: 100                # deployments per trial (docs/model.md §8 fig3)
trials: 25                 # Monte Carlo trials (docs/model.md §8 fig3)
grid:
  rows: 10                 # the Fig. 3 grid (docs/model.md §8: 10x10)
  cols: 10                 # grid width in cells
team:
  explorers: 1             # a single robot, as in Fig. 3 (docs/model.md §8)
belief:
  track_joint: true        # both beliefs on every trajectory (docs/model.md §11)

hydra:
  sweeper:
    params:
      planner: std_itp,tid
      belief.model: mean_field,joint
      lethality: 0.7,0.9
