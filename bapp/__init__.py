"""bapp: Behavior-Adaptive Path Planning for multi-robot hazard mapping."""

__version__ = "0.1.0"

#: Version of the model's output: bumped whenever a change alters any result row (a value or a
#: column) for an unchanged config. Every part file records it, and a resume refuses rows of
#: another model version (bapp.run.runner).
MODEL_VERSION = 3
