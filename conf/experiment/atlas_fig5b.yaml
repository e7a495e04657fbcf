# @package _global_
# The claims atlas, team part for the Fig. 5b claim ("15 x 7 is best under the fixed energy
# budget n·T = 105"): the fig5b preset (docs/model.md §8: BAPP-TID teams 15x7, 7x15, 5x21, 3x35 with
# base relocation, 20x20, lambda = 0.9, 40 rounds, 25 trials) over the failure model (per_step,
# per_path) x explorer gamma (0.03, 0.1). 16 configurations. A separate, labelled configuration
# (experiment=atlas_fig5b). Run it with `make atlas`, or `bapp-run -m +experiment=atlas_fig5b`.
defaults:
  - fig5b                  # the fig5b preset of this folder, then these keys on top
  - _self_

experiment: atlas_fig5b
trials: 25                 # as fig5b (the paper's count); trials= changes it

hydra:
  sweeper:
    params:
      world.failure_model: per_step,per_path
      robots.explorer_malfunction: 0.03,0.1
