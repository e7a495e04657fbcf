# Primary config of `bapp-run` (docs/model.md §8-§9). Every key is typed by the schema
# `bapp.run.appconfig.AppConfig` (= bapp.model.config.MissionConfig + the run keys), so Hydra refuses a
# misspelt key or a wrongly typed value; `MissionConfig.validate()` then checks ranges
# before any trial starts.
#
# The default experiment: one explorer robot planned by BAPP-SIG at lethality 0.9 on a
# 10x10 grid, a few trials (docs/model.md §8 fig3 setting, fewer trials).
defaults:
  - bapp_app_schema        # the typed schema, registered by bapp.run.appconfig in Hydra's ConfigStore
  - planner: sig           # random | std_itp | sig | tid (docs/model.md §6)
  - world: bernoulli       # ground-truth hazard model (docs/model.md §1)
  - team: single           # team size, partitioning, base relocation (docs/model.md §7)
  - runner: default        # trials, seed, workers, results_dir, process pool (docs/model.md §9)
  - _self_
  - experiment: null       # a preset of conf/experiment/ (fig3, fig5a, ...): experiment=fig3; after
                           #   _self_, so the preset's values win over the ones below
  - tuned: null            # tuned constants of conf/tuned/ (written by `make tune`): tuned=tid_07;
                           #   after the preset, so its planner and lethality win

experiment: default        # name written into every result row (the presets set fig3, fig5a, ...)
lethality: 0.9             # lambda = P(robot fails | it steps on a hazard cell) (docs/model.md §1)
path_length: 15            # T = cells per path after leaving the base (docs/model.md §1, §8: T = 15)
rounds: 100                # rounds per trial; one deployment per robot per round (docs/model.md §7, §8 fig3: 100)

grid:
  rows: 10                 # grid height in cells (docs/model.md §8 fig3: 10x10)
  cols: 10                 # grid width in cells
  base: null               # initial base cell [row, col]; null = centre (rows//2, cols//2) (docs/model.md §1)
  allow_stay: false        # add the "stay" move to the 8 neighbour moves (docs/model.md §1)
  allow_revisit: false     # let a path revisit cells; false = self-avoiding paths (docs/model.md §5)

world:                     # the hazard model itself is the `world` group (world/*.yaml)
  lethality_low: null      # per-cell lethality ~ U[low, high] when both are set; null = the
  lethality_high: null     #   scalar `lethality` above for every hazard (docs/model.md §1)
  lethality_known: true    # the planner and belief update know each cell's lethality; false =
                           #   they assume the mean (low + high) / 2 everywhere (docs/model.md)
  failure_model: per_step  # how a robot malfunctions (docs/model.md §10): per_step = with gamma on every step onto a
                           #   safe cell (docs/model.md §1, the paper's reading); per_path = at most once per
                           #   deployment, with gamma, wherever it goes. The belief update and the
                           #   planners' objectives use the same model as the world.

robots:
  explorer_malfunction: 0.10  # gamma: per-step failure rate of a disposable explorer (docs/model.md §1)
  hifi_malfunction: 0.01      # gamma of a high-fidelity robot, used by the TID trigger (docs/model.md §1)

belief:
  prior: 0.5               # initial P(hazard) of every cell but the base, which is known safe (docs/model.md §2);
                           #   or density: the world's hazard density (bernoulli worlds; docs/model.md §10)
  model: mean_field        # the belief the planners see: mean_field (per-cell marginals, docs/model.md §2),
                           #   joint (marginals of the exact posterior over layouts, docs/model.md §11), or the
                           #   name a package declares in the entry-point group bapp.beliefs (docs/extending.md)
  track: null              # a second model kept beside it, fed the same outcomes, changing no decision;
                           #   track=joint: rows gain entropy_joint, brier_joint, logloss_joint, mf_gap,
                           #   joint_stderr (docs/model.md §11, §12); null = none
  track_joint: false       # docs/model.md §11's spelling of track=joint (under model=joint: of track=mean_field)
  exact_max: 20            # joint: components of <= exact_max cells are enumerated exactly (docs/model.md §11)
  samples: 500             # joint: Gibbs sweeps kept per round of the chains (split between them) for larger components (docs/model.md §11)
  burn_in: 50              # joint: Gibbs sweeps discarded at the start of each chain (docs/model.md §11)
  thin: 1                  # joint: keep every thin-th Gibbs sweep (docs/model.md §11)
  chains: 4                # joint: independent Gibbs chains, whose split R-hat diagnoses convergence
  tolerance: 0.003         # joint: the chains go on while a cell's Monte Carlo standard error exceeds this
  max_samples: 20000       # joint: sweep limit, Gibbs sweeps kept per posterior over all chains (>= samples)
  mi_samples: 128          # joint: posterior samples behind planner.objective=mutual_info (docs/model.md §11)
  lethality: null          # the lambda the planner and the belief update assume, one scalar for every cell;
                           #   null = the world's (mismatch studies, docs/model.md §10); the world keeps its own
  malfunction: null        # the explorers' gamma the planner and the belief update assume; null = the
                           #   world's; the hifi robot keeps robots.hifi_malfunction (docs/model.md §10, docs/model.md)

results:
  reuse: same              # rows already in results_dir from another model version (bapp.MODEL_VERSION):
                           #   same = refuse to resume next to them; any = accept them

tune:                      # for a Hydra sweeper that minimises what bapp-run returns (Optuna)
  objective: null          # null | entropy_auc | final_entropy | robots_lost | weighted (bapp.results.tune_objective)
  weight: 1.0              # weighted = entropy_auc + weight * (robots lost / robots deployed)

report:                    # how the report, the atlas and bapp-decide read a paired comparison (docs/verdicts.md)
  margins:                 # practical margin δ per metric: differences smaller are "equivalent within δ"
                           #   (the one source of the report, the atlas and bapp-decide; docs/model.md "Practical margins")
    auc_entropy: 0.01      # mean normalised entropy over rounds: 1 % of the initial entropy, held all mission
    final_entropy: 0.01    # normalised entropy left at the end: 1 % of the initial entropy
    robots_lost: 1.0       # robots lost per trial: one robot
    rounds_to_half: 0.05   # rounds to 50 % entropy: 5 % of the rounds run (a share, scaled by rounds)

decide:                    # bapp-decide: run trials in batches until every comparison is decided (bapp.figures.decide)
  max_trials: 400          # trials per configuration at most: the last look
  first_trials: null       # the first look; null = the preset's trials; looks double up to max_trials
  out: null                # folder of REPORT.md and verdicts.json; null = outputs/decide/<experiment>

env:                       # the learning environment (bapp.env, docs/env.md); read by no trial
  reward: shannon          # the reward is the drop of this map entropy after each round: shannon | behavioral
  alpha: 1.0               # alpha of the behavioral entropy (reward=behavioral); 1.0 = Shannon
  loss_cost: 0.0           # subtracted from the reward for each robot lost (0 = losses cost only information)

train:                     # bapp-train (bapp.env.train, docs/env.md): MaskablePPO on this config's environment
  steps: 200000            # environment steps (robot moves) in all
  seed: 1000               # root seed of the training trials; keep it apart from `seed`, which the verdicts use
  envs: 4                  # environments stepped side by side
  lethality: null          # lethalities the training environments cycle through, e.g. [0.7,0.9]; null = lethality
  out: outputs/train       # checkpoint.zip, progress.csv, policy.npz, train.json, learning_curve.png
  resume: true             # go on from <out>/checkpoint.zip when it is there
  log: csv                 # csv | tensorboard (tensorboard needs the tensorboard package)
  checkpoint_every: 20000  # steps between checkpoints
  learning_rate: 0.0003    # Adam step size of PPO
  n_steps: 1024            # steps per environment between two updates
  batch_size: 256          # minibatch of an update
  gamma: 0.995             # discount per move (T moves a round)
  ent_coef: 0.01           # entropy bonus of the policy
  progress: true           # a progress bar on stderr

budget:
  energy: null             # total steps per round n*T; when set, T = energy // team.explorers (docs/model.md §8 fig5b)

hydra:
  job:
    name: bapp
    chdir: false           # never change the working directory: results_dir is relative to where you ran
  run:
    dir: outputs/hydra/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/hydra/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  help:
    app_name: bapp-run
    header: |
      bapp-run: Monte Carlo experiments of behaviour-adaptive path planning.
      Results go to a Parquet dataset under results_dir; re-running a command resumes it.

        bapp-run                                    the default: sig, lethality 0.9, 10x10
        bapp-run planner=tid lethality=0.7 trials=10
        bapp-run -m planner=random,std_itp,sig,tid lethality=0.7,0.9
        bapp-run -m experiment=fig3                 a paper figure's sweep (fig3, fig5a, fig5b, smoke)
        bapp-run --cfg job experiment=fig5b         print the composed config, run nothing
    footer: |
      ${bapp_unavailable_planners:}Read results in Python: from bapp.results import load; df = load('outputs/results') (the default
      results_dir), filtered if you like: df = load('outputs/results', planner='sig', lethality=0.9); each run prints its own.
      Use --hydra-help to view Hydra specific help.

