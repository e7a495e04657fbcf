# @package _global_
# How trials are run and where results go (docs/model.md §9). None of these keys changes a result
# except `seed`: the config hash that keys resume is computed from the mission config and seed.
trials: 5                  # Monte Carlo trials (independent hazard maps), numbered from 0
seed: 0                    # root seed; trial i uses SeedSequence(seed, spawn_key=(i,)) (docs/model.md §9)
workers: null              # worker processes; null = every CPU this process may use (sched_getaffinity)
results_dir: outputs/results  # Parquet dataset directory, relative to where you ran bapp-run

runner:
  start_method: spawn      # multiprocessing start method of the worker pool: spawn | forkserver | fork
  chunk_trials: 5          # completed trials per Parquet file (smaller = less lost when killed)
  chunk_seconds: 60.0      # also write a file when this many seconds passed since the last one
  resume: true             # skip (config hash, trial) pairs already in results_dir
  progress: true           # tqdm progress bar on stderr (shown only on a terminal)
  trial_fn: bapp.model.mission:simulate  # module:function run per trial (tests swap in a fake)
  threads: null            # threads planning one trial's robots (same rows for any count); null = 1; workers x threads <= CPUs
