"""A bapp planner acting in the Gymnasium environment, move by move.

:class:`PlannerReplay` wraps ``bapp/HazardMapping-v0``: as each round begins, the config's
planner plans the round exactly as ``simulate`` does (the same requests, the same planner
stream), and ``step()`` without an action takes the next move of the planned path of the
robot being planned. Its episodes give ``simulate``'s records, row for row: the test of the
claim that the environment and the Monte Carlo runner are one simulator.
"""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np


class PlannerReplay(gym.Wrapper):
    """``step(None)`` (or :meth:`planned_action`) moves as the config's planner planned."""

    def __init__(self, env: gym.Env, threads: int = 1):
        super().__init__(env)
        self.threads = threads
        self.unwrapped.round_hook = self._plan

    def _plan(self, episode) -> None:
        episode.adopted = episode.mission.plan_round(episode.round, self.threads)

    def _target(self):
        base = self.unwrapped
        ep = base.episode
        if ep is None or ep.over:
            return None, None, None
        walk = ep.walks[base.robot]
        cells = ep.adopted[base.robot].cells
        return walk, cells, int(cells[len(walk.path)]) if len(walk.path) < len(cells) else None

    def planned_action(self) -> Optional[int]:
        """The action that takes the planned path's next cell (None once the episode is over)."""
        walk, cells, nxt = self._target()
        if walk is None:
            return None
        if nxt is None:
            raise RuntimeError(f"robot {self.unwrapped.robot}: its planned path ({len(cells)} cells) is walked, yet "
                               "the walk goes on")
        hits = np.flatnonzero(walk.table[walk.pos] == nxt)
        if hits.size == 0 or not walk.mask()[hits[0]]:
            raise RuntimeError(f"robot {self.unwrapped.robot}: the planned cell {nxt} is no allowed move from "
                               f"{walk.pos}")
        return int(hits[0])

    def step(self, action=None):
        if action is not None:
            return self.env.step(action)
        a = self.planned_action()
        walk, cells, _ = self._target()
        stop = walk is not None and len(walk.path) + 1 == len(cells)  # the plan ends with this move
        return self.unwrapped._step(a, stop=stop)

    def run(self, seed: int, trial: int) -> list:
        """One whole episode as the planner plays it; returns its records."""
        self.reset(seed=seed, options={"trial": trial})
        while not self.unwrapped.episode.over:
            self.step()
        return list(self.unwrapped.records)
