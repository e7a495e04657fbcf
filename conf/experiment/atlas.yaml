# @package _global_
# The claims atlas, fig3 part: the Fig. 3 comparison (docs/model.md §8: one explorer, 10x10,
# T = 15, the four planners at lambda = 0.7 and 0.9) over the readings the paper leaves open
# or states ambiguously:
#   - world.failure_model: per_step (docs/model.md §1) or per_path (docs/model.md §10);
#   - robots.explorer_malfunction: gamma = 0.01, 0.03, 0.1 (the paper says 10 %);
#   - world.density: 0.1, 0.2, 0.3 (unstated in the paper; docs/model.md §1 default 0.2);
#   - belief.prior: 0.5 (docs/model.md §2) or density (the world's density, docs/model.md §10).
# 2 x 3 x 3 x 2 x 2 lambda = 72 cells x 4 planners = 288 configurations, 25 trials each by
# default (the paper's count; trials=100 raises it for a cluster run). A separate, labelled
# configuration (experiment=atlas): the paper presets keep their own settings.
# Full length: fig3's 100 rounds, 25 trials. `make atlas` (with the team parts at 25 trials)
# takes about 20 min on 2 cores (docs/atlas.md); rounds=20 gives a shorter atlas (the first
# fifth of each fig3 mission, other config hashes), e.g. for `bapp-decide`.
# A cluster: one job per configuration; pass hydra.launcher.timeout_min=30 (docs/clusters.md).
# Run it with `make atlas` (resumable), or `bapp-run -m experiment=atlas`.
defaults:
  - override /team: single

experiment: atlas
path_length: 15            # T (docs/model.md §8)
rounds: 100                # deployments per trial, as in fig3 (docs/model.md §8)
trials: 25                 # Monte Carlo trials per configuration (the paper's count)
grid:
  rows: 10                 # the Fig. 3 grid (docs/model.md §8: 10x10)
  cols: 10                 # grid width in cells
team:
  explorers: 1             # a single robot, as in Fig. 3 (docs/model.md §8)

hydra:
  sweeper:
    params:
      planner: random,std_itp,sig,tid
      lethality: 0.7,0.9
      world.failure_model: per_step,per_path
      robots.explorer_malfunction: 0.01,0.03,0.1
      world.density: 0.1,0.2,0.3
      belief.prior: 0.5,density
