# @package _global_
# The BAPP-SIG half of the ablation (see ablation.yaml): the alpha-hat schedule, 2 cells.
defaults:
  - ablation
  - override /planner: sig
  - _self_

hydra:
  sweeper:
    params:
      planner.alpha_schedule: loss,fixed
