"""The team as a PettingZoo ParallelEnv: every robot of a round moves at once (docs/env.md).

Agent ``robot_j`` is the robot of sector j (the high-fidelity robot, when the config's planner
sends it, takes its sector's place for that round: its observation says ``hifi = 1``). Each
step, every robot still walking moves one cell inside its sector; none sees another's path:
the belief in every observation is the one the round started with, and it changes only when
the whole team is back (the paper's communication-denied rounds). Then the world draws every
outcome from the trial's execution stream, the belief takes them, and every agent gets the
round's reward (the team's: the drop of the map entropy, less ``env.loss_cost`` per robot
lost). A robot whose path is done waits, with an all-zero action mask, until the round ends;
its actions are ignored. When the pool no longer fills robot j's place its agent terminates;
when the mission ends all do.
"""

from __future__ import annotations

import functools
from typing import Optional, Sequence

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from bapp.env._compose import compose
from bapp.env._mission import Episode
from bapp.env._walk import moves
from bapp.env.hazard import MASKED, EpisodeOverError, InvalidActionError, MaskedActionError, ObservationMaker, \
    check_trial, observation_space


class TeamEnv(ParallelEnv):
    metadata = {"render_modes": [], "name": "bapp_team_v0", "is_parallelizable": True}

    def __init__(self, overrides: Sequence[str] = (), render_mode: Optional[str] = None, masked: str = "raise"):
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r}: this environment does not render; allowed: None")
        if masked not in MASKED:
            raise ValueError(f"masked={masked!r}: must be one of {', '.join(MASKED)}")
        self.render_mode = None
        self.masked = masked
        self.composed = compose(list(overrides))
        cfg = self.composed.mission
        self.config = cfg
        self.moves = moves(cfg.grid.allow_stay)
        self.possible_agents = [f"robot_{j}" for j in range(cfg.team.explorers)]
        self._index = {a: j for j, a in enumerate(self.possible_agents)}
        self._obs_space = observation_space(cfg)
        self._act_space = spaces.Discrete(len(self.moves))
        self._observe = ObservationMaker(cfg)
        self._seed, self._trial = self.composed.seed, 0
        self.episode: Optional[Episode] = None
        self.agents: list[str] = []
        self.round_hook = None  # called with the Episode as each round begins (a planner's replay)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        trial = check_trial({k: v for k, v in (options or {}).items() if k == "trial"} if options else None)
        if seed is not None:
            self._seed, self._trial = int(seed), 0
            self._act_space.seed(int(seed))
        if trial is not None:
            self._trial = trial
        self.episode = Episode(self.composed, self._seed, self._trial, self.round_hook)
        self.trial = self._trial
        self._trial += 1
        self._pending = 0.0
        if self.episode.begin():
            self._pending = self._settle()
        self.agents = self._deployed()
        return {a: self._obs(a) for a in self.agents}, {a: self._info(a) for a in self.agents}

    def step(self, actions: dict):
        ep = self.episode
        if ep is None:
            raise EpisodeOverError("step() before reset(): call reset() first")
        if ep.over or not self.agents:
            raise EpisodeOverError("step() after the episode ended (every agent terminated): call reset() first")
        if not isinstance(actions, dict):
            raise InvalidActionError(f"actions={actions!r}: must be a dict of agent name -> action")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise InvalidActionError(f"actions: {sorted(unknown)[0]!r} is not a live agent; allowed: "
                                     f"{', '.join(self.agents)}")
        moving = [j for j, w in enumerate(ep.walks) if not w.done]
        missing = [self.possible_agents[j] for j in moving if self.possible_agents[j] not in actions]
        if missing:
            raise InvalidActionError(f"actions: no action for {missing[0]}, whose robot is walking")
        chosen, skipped = {}, set()
        for j in moving:  # every action is checked before any robot moves
            agent = self.possible_agents[j]
            a = self._action(agent, actions[agent])
            mask = ep.walks[j].mask()
            if not mask[a]:
                if self.masked == "ignore":
                    skipped.add(agent)
                    continue
                raise MaskedActionError(f"{agent}: action {a} is masked at "
                                        f"{divmod(ep.walks[j].pos, self.config.grid.cols)}; allowed: "
                                        f"{[int(i) for i in np.flatnonzero(mask)]} (infos[{agent!r}]['action_mask'])")
            chosen[j] = a
        for j, a in chosen.items():
            ep.walks[j].move(a)
        reward, self._pending = self._pending, 0.0
        if ep.round_done():
            reward += self._settle(finish=True)
        before = self.agents
        after = self._deployed()
        self.agents = after
        obs = {a: self._obs(a) for a in before}
        rewards = {a: float(reward) for a in before}
        terms = {a: a not in after for a in before}
        truncs = {a: False for a in before}
        infos = {a: self._info(a) for a in before}
        for a in skipped:
            infos[a]["masked"] = True
        return obs, rewards, terms, truncs, infos

    # ------------------------------------------------------------------ internals
    def _settle(self, finish: bool = False) -> float:
        """Finish the rounds whose robots are all done (and begin the next); their reward."""
        ep, reward = self.episode, 0.0
        while not ep.over and (finish or ep.round_done()):
            finish = False
            reward += ep.finish()
            if not ep.begin():
                break
        return reward

    def _deployed(self) -> list:
        ep = self.episode
        if ep.over or ep.round is None:
            return []
        return self.possible_agents[:len(ep.walks)]

    def _action(self, agent, action) -> int:
        a = action
        if isinstance(a, np.ndarray) and a.shape == ():
            a = a.item()
        if not (isinstance(a, (int, np.integer)) and not isinstance(a, (bool, np.bool_))
                and 0 <= int(a) < self._act_space.n):
            raise InvalidActionError(f"{agent}: action={action!r}: outside the action space; allowed: an integer "
                                     f"in [0, {self._act_space.n - 1}]")
        return int(a)

    def _obs(self, agent) -> dict:
        j = self._index[agent]
        ep = self.episode
        return self._observe(ep, j if not ep.over and j < len(ep.walks) else len(ep.walks))

    def _info(self, agent) -> dict:
        j = self._index[agent]
        ep = self.episode
        live = not ep.over and j < len(ep.walks)
        mask = ep.walks[j].mask().copy() if live else np.zeros(self._act_space.n, dtype=np.int8)
        info = {"action_mask": mask, "round": ep.round.number if ep.round is not None else -1, "trial": self.trial}
        return info

    @property
    def records(self) -> list:
        return [] if self.episode is None else self.episode.mission.records

    def close(self):
        pass
