"""bapp as a learning environment (docs/env.md).

- ``gymnasium.make("bapp/HazardMapping-v0", overrides=[...])`` (after ``import bapp.env``), or
  ``gymnasium.make("bapp.env:bapp/HazardMapping-v0", ...)``, which imports it: one trial, one
  robot's move a step (:class:`HazardMappingEnv`).
- :func:`parallel_env`: the PettingZoo ParallelEnv of the team, every robot of a round moving
  at once.
- :class:`PlannerReplay`: a bapp planner acting in the Gymnasium environment.
- the learned planner (``planner=learned``) and its policy files: :mod:`bapp.env.policy`.

The environments need the ``env`` extra (gymnasium, pettingzoo); the learned planner needs
numpy only, so this package imports neither until they are asked for.
"""

from __future__ import annotations

ENV_ID = "bapp/HazardMapping-v0"

__all__ = ["ENV_ID", "HazardMappingEnv", "PlannerReplay", "parallel_env", "register_envs", "InvalidActionError",
           "MaskedActionError", "EpisodeOverError"]


def register_envs() -> None:
    """Register ``bapp/HazardMapping-v0`` with Gymnasium (done on import when it is installed)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="bapp.env.hazard:HazardMappingEnv",
                           disable_env_checker=False, order_enforce=True)


def parallel_env(overrides=(), **kwargs):
    """The PettingZoo ParallelEnv of the team (:class:`bapp.env.team.TeamEnv`)."""
    from bapp.env.team import TeamEnv

    return TeamEnv(overrides, **kwargs)


def __getattr__(name):
    if name in ("HazardMappingEnv", "InvalidActionError", "MaskedActionError", "EpisodeOverError"):
        from bapp.env import hazard

        return getattr(hazard, name)
    if name == "PlannerReplay":
        from bapp.env.replay import PlannerReplay

        return PlannerReplay
    raise AttributeError(f"module 'bapp.env' has no attribute {name!r}")


try:
    register_envs()
except ImportError:  # the core install: the learned planner works, the environments need bapp[env]
    pass
