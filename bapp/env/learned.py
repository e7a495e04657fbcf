"""``planner=learned``: a path planned move by move by a policy trained on bapp's environment.

A plug-in planner like any other (docs/extending.md): one config class, one planner class,
declared in the entry-point group ``bapp.planners``. It reads a policy file exported by
``bapp-train`` (:mod:`bapp.env.policy`) and runs its numpy forward pass, so ``bapp-run``,
``bapp-decide`` and the figures use it with the core install. ``planner.policy=''`` (the
default) is the policy shipped with bapp, trained on the fig3 setting (docs/env.md).

Each move is the allowed move of highest logit (no sampling: the planner draws nothing from
its generator); the path ends after T cells or where no move is allowed.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bapp.model.base import ConfigError, Plan, PlannerConfig, Planner, PlanRequest
from bapp.model.registry import register_planner
from bapp.env._walk import Walk, moves
from bapp.env.policy import Policy, PolicyError, features, load_policy

#: the policy shipped with bapp (planner.policy='')
SHIPPED = Path(__file__).resolve().parent / "policies" / "fig3.npz"

_CACHE: dict = {}


def policy_for(path: str, n_actions: int | None = None) -> Policy:
    """The policy file at ``path`` ('' = the shipped one), read once per file version."""
    p = Path(path).expanduser() if path else SHIPPED
    try:
        st = os.stat(p)
        key = (str(p.resolve()), st.st_mtime_ns, st.st_size, n_actions)
    except OSError:
        key = None
    if key is not None and key in _CACHE:
        return _CACHE[key]
    pol = load_policy(p, n_actions, key=None if path else f"planner.policy='' (the policy shipped with bapp, {p})")
    if key is not None:
        if len(_CACHE) > 8:
            _CACHE.clear()
        _CACHE[key] = pol
    return pol


@dataclass
class LearnedConfig(PlannerConfig):
    name: str = "learned"
    policy: str = ""  # a policy file written by bapp-train (.npz); '' = the one shipped with bapp (fig3)

    def validate(self, prefix: str = "planner") -> "LearnedConfig":
        super().validate(prefix)
        if not isinstance(self.policy, str):
            raise ConfigError(f"{prefix}.policy={self.policy!r}: must be a path string ('' = the shipped policy)")
        try:
            policy_for(self.policy)
        except PolicyError as exc:
            raise ConfigError(str(exc).replace("planner.policy=", f"{prefix}.policy=", 1)) from None
        return self

    def check_mission(self, mission) -> None:
        """The policy must choose among the moves of the mission's grid (grid.allow_stay)."""
        try:
            policy_for(self.policy, len(moves(mission.grid.allow_stay)))
        except PolicyError as exc:
            raise ConfigError(str(exc)) from None


@register_planner(name="learned", config=LearnedConfig, label="Learned (PPO)", color="#9467bd", abbrev="L")
class LearnedPlanner(Planner):
    cfg: LearnedConfig

    def plan(self, req: PlanRequest) -> Plan:
        from bapp.model.planners import shannon_gain

        grid = req.grid
        K = len(moves(grid.allow_stay))
        pol = policy_for(self.cfg.policy, K)
        belief = np.asarray(req.belief, dtype=np.float64)
        lam = np.asarray(req.lethality, dtype=np.float64)
        walk = Walk(grid, req.allowed, req.base, req.path_length, req.allow_revisit)
        T = int(req.path_length)
        while not walk.done:
            x = features(belief, lam, req.allowed, walk.visited, walk.pos, grid.cols, walk.steps_left, T,
                         req.robots_lost, req.robots_total, req.malfunction, req.allow_revisit)
            walk.move(pol.act(x, walk.mask()))
        cells = walk.cells()
        return Plan(cells, math.nan, shannon_gain(req, cells), 1)
