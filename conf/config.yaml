# Primary config of `bapp-run` (SPEC §8-§9). Every key is typed by the schema
# `bapp.cli.AppConfig` (= bapp.config.MissionConfig + the run keys), so Hydra refuses a
# misspelt key or a wrongly typed value; `MissionConfig.validate()` then checks ranges
# before any trial starts.
#
# The default experiment: one explorer robot planned by BAPP-SIG at lethality 0.9 on a
# 10x10 grid, a few trials (SPEC §8 fig3 setting, fewer trials).
defaults:
  - bapp_app_schema        # the typed schema, registered by bapp.cli in Hydra's ConfigStore
  - planner: sig           # random | std_itp | sig | tid (SPEC §6)
  - world: bernoulli       # ground-truth hazard model (SPEC §1)
  - team: single           # team size, partitioning, base relocation (SPEC §7)
  - runner: default        # trials, seed, workers, results_dir, process pool (SPEC §9)
  - _self_

experiment: default        # name written into every result row (the presets set fig3, fig5a, ...)
lethality: 0.9             # lambda = P(robot fails | it steps on a hazard cell) (SPEC §1)
path_length: 15            # T = cells per path after leaving the base (SPEC §1, §8: T = 15)
rounds: 100                # rounds per trial; one deployment per robot per round (SPEC §7, §8 fig3: 100)

grid:
  rows: 10                 # grid height in cells (SPEC §8 fig3: 10x10)
  cols: 10                 # grid width in cells
  base: null               # initial base cell [row, col]; null = centre (rows//2, cols//2) (SPEC §1)
  allow_stay: false        # add the "stay" move to the 8 neighbour moves (SPEC §1)
  allow_revisit: false     # let a path revisit cells; false = self-avoiding paths (SPEC §5)

robots:
  explorer_malfunction: 0.10  # gamma: per-step failure rate of a disposable explorer (SPEC §1)
  hifi_malfunction: 0.01      # gamma of a high-fidelity robot, used by the TID trigger (SPEC §1)

belief:
  prior: 0.5               # initial P(hazard) of every cell but the base, which is known safe (SPEC §2)

budget:
  energy: null             # total steps per round n*T; when set, T = energy // team.explorers (SPEC §8 fig5b)

hydra:
  job:
    name: bapp
    chdir: false           # never change the working directory: results_dir is relative to where you ran
  run:
    dir: outputs/hydra/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/hydra/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
