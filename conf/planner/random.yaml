# Random baseline (SPEC §6): a uniformly random self-avoiding walk of T steps within the
# robot's region. The search and alpha keys below are unused by this planner; they keep
# their SPEC defaults so every result row carries the same full config.
name: random
