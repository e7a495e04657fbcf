# @package _global_
# The claims atlas, team part for the Fig. 5a claim ("15 robots reach 50 % entropy about 68 %
# sooner than 3"): the fig5a preset (docs/model.md §8: BAPP-TID teams of 3, 5, 7, 15 explorers in radial
# sectors, 20x20, T = 15, lambda = 0.9, 40 rounds, 25 trials) over the failure model (per_step,
# per_path) x explorer gamma (0.03, 0.1). 16 configurations; kept small because a 15-robot
# round costs 15 plans. A separate, labelled configuration (experiment=atlas_fig5a).
# Run it with `make atlas`, or `bapp-run -m +experiment=atlas_fig5a`.
defaults:
  - fig5a                  # the fig5a preset of this folder, then these keys on top
  - _self_

experiment: atlas_fig5a
trials: 25                 # as fig5a (the paper's count); trials= changes it

hydra:
  sweeper:
    params:
      world.failure_model: per_step,per_path
      robots.explorer_malfunction: 0.03,0.1
