"""The trial an environment steps through: bapp's own :class:`bapp.model.mission.Mission`, with its
rounds' paths built move by move instead of by the config's planner.

:class:`Episode` holds the trial and, for the round under way, one :class:`Walk` per deployed
robot. When every robot of the round is done it hands the paths to
:meth:`bapp.model.mission.Mission.finish_round`: the world draws the outcomes from the trial's
execution stream, the belief updates, and the round's records are the rows ``simulate``
writes. Both environments (one robot at a time, or every robot at once) drive it.
"""

from __future__ import annotations

import itertools
import math
from typing import Optional

import numpy as np

from bapp.model.base import Plan
from bapp.entropy import behavioral
from bapp.model.mission import Mission, Round
from bapp.env._walk import Walk


_SERIAL = itertools.count()


class Episode:
    def __init__(self, composed, seed: int, trial: int, round_hook=None):
        self.serial = next(_SERIAL)  # tells episodes apart (an id() may be reused)
        self.version = 0  # bumped whenever the belief or the round changes
        cfg = composed.mission
        self.cfg = cfg
        self.env_cfg = composed.env
        self.mission = Mission(cfg, seed, trial, composed.hazard_map)
        self.T = cfg.effective_path_length
        self.revisit = cfg.grid.allow_revisit
        self.round: Optional[Round] = None
        self.walks: list[Walk] = []
        self.adopted: Optional[list] = None  # a planner's plans for this round (PlannerReplay)
        self.last_records: list = []
        self.round_hook = round_hook  # called with the episode as each round begins (PlannerReplay)
        self._h0 = None
        self._h = None
        if self.env_cfg.reward == "behavioral":
            self._h0 = self._map_entropy()
            self._h = self._h0

    # --------------------------------------------------------------- the round
    def begin(self) -> bool:
        """Set up the next round and its robots' walks; False when the mission is over."""
        m = self.mission
        self.round = rnd = m.begin_round()
        self.version += 1
        self.adopted = None
        if rnd is None:
            self.walks = []
            return False
        grid = m.trip.grid
        base = rnd.base[0] * grid.cols + rnd.base[1]
        self.walks = [Walk(grid, rnd.allowed(j), base, self.T, self.revisit) for j in range(len(rnd.kinds))]
        if self.round_hook is not None:
            self.round_hook(self)
        return True

    @property
    def over(self) -> bool:
        return self.mission.done

    def round_done(self) -> bool:
        return all(w.done for w in self.walks)

    def finish(self) -> float:
        """Execute the round's paths and update the belief; returns the round's reward."""
        m, rnd = self.mission, self.round
        before, lost = m.beliefs.entropy, m.lost
        plans = self._plans()
        self.last_records = m.finish_round(rnd, plans)
        self.version += 1
        if self._h is not None:
            h = self._map_entropy()
            drop = (self._h - h) / self._h0 if self._h0 > 0 else 0.0
            self._h = h
        else:
            drop = before - m.beliefs.entropy  # the records' normalised Shannon entropy
        return float(drop - self.env_cfg.loss_cost * (m.lost - lost))

    def _map_entropy(self) -> float:
        return float(np.sum(behavioral(self.mission.beliefs.belief, self.env_cfg.alpha)))

    def _plans(self) -> list:
        cells = [w.cells() for w in self.walks]
        if self.adopted is not None and all(np.array_equal(c, p.cells) for c, p in zip(cells, self.adopted)):
            return self.adopted  # the planner's own plans, walked move for move: its alpha and gain
        gains = self._gains(cells)
        return [Plan(c, math.nan, g, 1) for c, g in zip(cells, gains)]

    def _gains(self, cells: list) -> list:
        """The planned (expected) Shannon gain of each path, as the planners report it."""
        from bapp.information import _tables_unchecked, score_flat

        m, trip = self.mission, self.mission.trip
        belief = np.ascontiguousarray(m.beliefs.belief, dtype=np.float64).ravel()
        tables, out = {}, []
        for c, kind in zip(cells, self.round.kinds):
            if c.size == 0:
                out.append(0.0)
                continue
            g = trip.model_gamma[kind]
            if g not in tables:
                tables[g] = _tables_unchecked(belief, trip.lam_flat, g, "shannon", 1.0, trip.fm)
            out.append(float(score_flat(tables[g], c[None, :], np.array([c.size], dtype=np.int64))[0]))
        return out
