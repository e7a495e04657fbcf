# @package _global_
# The BAPP-TID half of the ablation (see ablation.yaml): alphas x hifi_pool, 4 cells.
defaults:
  - ablation
  - override /planner: tid
  - _self_

hydra:
  sweeper:
    params:
      planner.alphas: "[1.0],[0.25,0.5,0.75,1.0,1.5,2.0,3.0]"
      team.hifi_pool: 0,20
