"""bapp: Behavior-Adaptive Path Planning for multi-robot hazard mapping."""

__version__ = "0.1.0"
