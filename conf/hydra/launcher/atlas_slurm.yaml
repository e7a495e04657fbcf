# @package hydra.launcher
# Hydra's submitit SLURM launcher with the claims atlas's per-job limits (pip install 'bapp[slurm]'):
#   bapp-figures --only atlas hydra/launcher=atlas_slurm hydra.launcher.partition=cpu \
#       results_dir=/shared/bapp/results trials=100
# runs the three atlas presets on SLURM, one job per configuration, then draws the atlas. The
# slowest atlas job (a fig5b team of 3 x 35 at 100 trials) takes under 12 min on 4 CPUs, and a
# fig3-part job (TID, 100 trials of 100 rounds) about 200 s on one CPU (docs/clusters.md sizes
# them from make bench), so 30 min leaves room; raise it with hydra.launcher.timeout_min.
defaults:
  - submitit_slurm
  - _self_

timeout_min: 30            # per-job wall-clock limit in minutes (SLURM kills a job past it)
cpus_per_task: 4           # CPUs per job; the job's trials run on `workers` processes
mem_gb: 4                  # memory per job (a worker peaks near 150 MB; the atlas's teams more)
tasks_per_node: 1          # one bapp-run per SLURM job
