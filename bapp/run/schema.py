"""The row keys every trial record carries (docs/model.md §9), and the warning for a file
in results_dir that is skipped.

Kept apart from :mod:`bapp.run.store` (which re-exports them) so that a worker process, which
only checks records, and the CLI until it reads results do not import pyarrow (nor, through
it, pandas: about 0.5 s together).
"""

#: Columns docs/model.md §9 requires in every row (the runner refuses a trial without them).
REQUIRED = (
    "config_hash", "experiment", "planner", "lethality", "rows", "cols", "path_length",
    "n_robots", "trial", "round", "robot", "kind", "alpha", "hifi_triggered", "path_cells",
    "failed", "entropy", "robots_lost", "brier", "seed",
)

#: One row per (config, trial, round, robot): the order rows are sorted in.
ROW_KEY = ("config_hash", "trial", "round", "robot")


class ForeignFileWarning(UserWarning):
    """A file under results_dir that is not a valid part file of its folder's config: skipped."""


#: Scalars ``bapp-run`` can return to a Hydra sweeper that minimises (``tune.objective``;
#: computed by :func:`bapp.results.tune_objective`).
TUNE_OBJECTIVES = ("entropy_auc", "final_entropy", "robots_lost", "weighted")
