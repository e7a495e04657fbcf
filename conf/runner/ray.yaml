# @package _global_
# `runner=ray`: the trials of each experiment cell run as Ray tasks, one CPU each
# (pip install 'bapp[ray]'). Same results as the local pool for the same seed: a trial is
# fixed by (config, seed, trial index), and these keys are not part of the config hash.
defaults:
  - default                # trials, seed, workers, results_dir and the chunking/resume keys
  - _self_

runner:
  executor: ray            # local = process pool on this machine | ray = Ray tasks
  ray_address: null        # null = start a local Ray runtime with `workers` CPUs (null workers = every
                           #   CPU here); "auto" = the cluster this node belongs to; "ray://head:10001"
                           #   = a remote cluster through Ray Client (its CPUs set the parallelism)
