"""``bapp/HazardMapping-v0``: one trial of bapp as a Gymnasium environment (docs/env.md).

One episode is one trial; one step is one move of the robot being planned. The robots of a
round are planned one after another on the belief the round started with (none sees another's
path before the round's outcomes: the paper's communication-denied rounds); once the last one
is done the world draws the outcomes, the belief updates and the next round begins.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from bapp.env._compose import compose
from bapp.env._mission import Episode
from bapp.env._walk import moves


class InvalidActionError(ValueError):
    """An action outside the action space."""


class MaskedActionError(InvalidActionError):
    """An action the current ``info["action_mask"]`` forbids."""


class EpisodeOverError(RuntimeError):
    """``step`` after the episode ended, before ``reset``."""


def observation_space(cfg) -> spaces.Dict:
    """The observation of one robot's decision (the same for every config of one grid size)."""
    rows, cols, T = cfg.grid.rows, cfg.grid.cols, cfg.effective_path_length
    shape = (rows, cols)
    cell = np.array([rows - 1, cols - 1], dtype=np.int64)
    flag = lambda: spaces.Box(0, 1, shape, dtype=np.int8)  # noqa: E731
    return spaces.Dict({
        "belief": spaces.Box(0.0, 1.0, shape, dtype=np.float32),
        "lethality": spaces.Box(0.0, 1.0, shape, dtype=np.float32),
        "allowed": flag(),
        "visited": flag(),
        "position": spaces.Box(np.zeros(2, dtype=np.int64), cell, dtype=np.int64),
        "base": spaces.Box(np.zeros(2, dtype=np.int64), cell, dtype=np.int64),
        "steps_left": spaces.Box(0, T, (1,), dtype=np.int64),
        "robots_left": spaces.Box(0, cfg.robot_pool, (1,), dtype=np.int64),
        "rounds_left": spaces.Box(0, cfg.rounds, (1,), dtype=np.int64),
        "robot": spaces.Box(0, max(cfg.team.explorers - 1, 1), (1,), dtype=np.int64),  # (a Box of one value warns)
        "hifi": spaces.Box(0, 1, (1,), dtype=np.int8),
    })


class ObservationMaker:
    """The observation of robot j's walk in the episode's round, new arrays every call."""

    def __init__(self, cfg):
        self.cols = cfg.grid.cols
        self.shape = (cfg.grid.rows, cfg.grid.cols)
        self.pool, self.rounds = cfg.robot_pool, cfg.rounds
        self._round_id = None

    def _round_arrays(self, ep: Episode):
        key = (ep.serial, ep.version)
        if key != self._round_id:
            m = ep.mission
            self._belief = np.asarray(m.beliefs.belief, dtype=np.float32).reshape(self.shape)
            self._lam = np.asarray(m.trip.lam, dtype=np.float32).reshape(self.shape)
            self._allowed = {}
            self._round_id = key
        return self._belief, self._lam

    def __call__(self, ep: Episode, j: int) -> dict:
        belief, lam = self._round_arrays(ep)
        m, rnd = ep.mission, ep.round
        walk = ep.walks[j] if rnd is not None and j < len(ep.walks) else None
        if walk is not None:
            allowed = self._allowed.get(j)
            if allowed is None:
                allowed = self._allowed[j] = walk.allowed.astype(np.int8).reshape(self.shape)
            visited = walk.visited.view(np.int8).reshape(self.shape).copy()
            pos, steps, kind = walk.pos, walk.steps_left, rnd.kinds[j]
        else:
            allowed = np.zeros(self.shape, dtype=np.int8)
            visited = np.zeros(self.shape, dtype=np.int8)
            b = m.base
            pos, steps, kind = b[0] * self.cols + b[1], 0, "explorer"
        base = m.base
        return {
            "belief": belief.copy(),
            "lethality": lam.copy(),
            "allowed": allowed.copy(),
            "visited": visited,
            "position": np.array(divmod(pos, self.cols), dtype=np.int64),
            "base": np.array(base, dtype=np.int64),
            "steps_left": np.array([steps], dtype=np.int64),
            "robots_left": np.array([max(self.pool - m.lost, 0)], dtype=np.int64),
            "rounds_left": np.array([max(self.rounds - (m.next_round - 1), 0)], dtype=np.int64),
            "robot": np.array([j if walk is not None else 0], dtype=np.int64),
            "hifi": np.array([kind == "hifi"], dtype=np.int8),
        }


def check_trial(options: Optional[dict]) -> Optional[int]:
    if options is None:
        return None
    if not isinstance(options, dict):
        raise ValueError(f"options={options!r}: must be a dict such as {{'trial': 3}}")
    unknown = set(options) - {"trial"}
    if unknown:
        raise ValueError(f"options: unknown key {sorted(unknown)[0]!r}; allowed: trial")
    trial = options.get("trial")
    if trial is None:
        return None
    if not (isinstance(trial, (int, np.integer)) and not isinstance(trial, bool) and trial >= 0):
        raise ValueError(f"options['trial']={trial!r}: must be an integer >= 0")
    return int(trial)


#: what a masked action does: raise MaskedActionError, or change nothing (reward 0, info["masked"])
MASKED = ("raise", "ignore")


class HazardMappingEnv(gym.Env):
    """Gymnasium environment of one bapp trial (docs/env.md): ``overrides`` are bapp-run's."""

    metadata = {"render_modes": []}

    def __init__(self, overrides: Sequence[str] = (), render_mode: Optional[str] = None, masked: str = "raise"):
        if masked not in MASKED:
            raise ValueError(f"masked={masked!r}: must be one of {', '.join(MASKED)}")
        self.masked = masked
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r}: this environment does not render; allowed: None")
        self.composed = compose(list(overrides))
        cfg = self.composed.mission
        self.config = cfg
        self.moves = moves(cfg.grid.allow_stay)
        self.action_space = spaces.Discrete(len(self.moves))
        self.observation_space = observation_space(cfg)
        self._observe = ObservationMaker(cfg)
        self._seed = self.composed.seed  # bapp-run's seed of this config
        self._trial = 0
        self.episode: Optional[Episode] = None
        self._j = 0
        self._pending = 0.0
        self.round_hook = None  # called with the Episode as each round begins (bapp.env.PlannerReplay)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        trial = check_trial(options)
        super().reset(seed=seed)
        if seed is not None:
            self._seed, self._trial = int(seed), 0
        if trial is not None:
            self._trial = trial
        self.episode = Episode(self.composed, self._seed, self._trial, self.round_hook)
        self.trial = self._trial
        self._trial += 1  # the next reset without a trial: bapp-run's next trial of this seed
        self._pending = 0.0
        self._j = 0
        if self.episode.begin():
            self._pending += self._advance()
        return self._obs(), self._info()

    def step(self, action):
        return self._step(action)

    def _step(self, action, stop: bool = False):
        """:meth:`step`; ``stop``: the robot's path ends with this move (a planner's path
        shorter than T, PlannerReplay)."""
        ep = self.episode
        if ep is None:
            raise EpisodeOverError("step() before reset(): call reset() first")
        if ep.over:
            raise EpisodeOverError("step() after the episode ended (terminated=True): call reset() first")
        a = self._action(action)
        walk = ep.walks[self._j]
        mask = walk.mask()
        if not mask[a]:
            if self.masked == "ignore":  # nothing moves, nothing is drawn
                info = self._info()
                info["masked"] = True
                return self._obs(), 0.0, False, False, info
            allowed = [int(i) for i in np.flatnonzero(mask)]
            raise MaskedActionError(f"action {a} ({self._move_name(a)}) is masked for robot {self._j} at "
                                    f"{divmod(walk.pos, self.config.grid.cols)}; allowed: {allowed} "
                                    "(info['action_mask'])")
        walk.move(a)
        if stop:
            walk.stop()
        reward, self._pending = self._pending, 0.0
        if walk.done:
            reward += self._advance()
        return self._obs(), float(reward), bool(ep.over), False, self._info()

    # ------------------------------------------------------------------ stepping
    def _advance(self) -> float:
        """Past the walk just done: the next robot with a move to make, through the rounds'
        outcomes; returns the reward of the rounds finished on the way."""
        ep, reward = self.episode, 0.0
        while True:
            while self._j < len(ep.walks) and ep.walks[self._j].done:
                self._j += 1
            if self._j < len(ep.walks):
                return reward
            reward += ep.finish()
            self._j = 0
            if not ep.begin():
                return reward

    def _action(self, action) -> int:
        a = action
        if isinstance(a, np.ndarray) and a.shape == ():
            a = a.item()
        if not (isinstance(a, (int, np.integer)) and not isinstance(a, (bool, np.bool_))
                and 0 <= int(a) < self.action_space.n):
            raise InvalidActionError(f"action={action!r}: outside the action space; allowed: an integer in "
                                     f"[0, {self.action_space.n - 1}] (moves {self._moves_text()})")
        return int(a)

    def _move_name(self, a: int) -> str:
        dr, dc = self.moves[a]
        return "stay" if (dr, dc) == (0, 0) else f"{dr:+d} row, {dc:+d} col"

    def _moves_text(self) -> str:
        return ", ".join(f"{i}: {self._move_name(i)}" for i in range(len(self.moves)))

    def _obs(self) -> dict:
        return self._observe(self.episode, self._j)

    def _info(self) -> dict:
        ep = self.episode
        walk = ep.walks[self._j] if not ep.over and self._j < len(ep.walks) else None
        mask = walk.mask().copy() if walk is not None else np.zeros(self.action_space.n, dtype=np.int8)
        info: dict[str, Any] = {"action_mask": mask, "trial": self.trial, "seed": self._seed,
                                "round": ep.round.number if ep.round is not None else ep.mission.next_round - 1,
                                "robot": self._j if walk is not None else -1}
        return info

    # ------------------------------------------------------------------ for wrappers
    def action_masks(self) -> np.ndarray:
        """The current action mask as bool (sb3-contrib's MaskablePPO reads this method)."""
        return self._info_mask().astype(bool)

    def _info_mask(self) -> np.ndarray:
        ep = self.episode
        if ep is None or ep.over or self._j >= len(ep.walks):
            return np.zeros(self.action_space.n, dtype=np.int8)
        return ep.walks[self._j].mask().copy()

    @property
    def robot(self) -> int:
        """The robot of the round being planned."""
        return self._j

    @property
    def records(self) -> list:
        """Every record of the episode so far (the rows ``simulate`` returns)."""
        return [] if self.episode is None else self.episode.mission.records
