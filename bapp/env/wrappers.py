"""The policy's view of ``bapp/HazardMapping-v0``: :class:`PolicyFeatures` turns each decision
into the flat feature vector of :mod:`bapp.env.policy`, the input the learned planner gives its
policy, so a policy trained on this wrapper plans the same moves as ``planner=learned``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from bapp.env.policy import features, n_features


class PolicyFeatures(gym.ObservationWrapper):
    """Observation: the learned planner's feature vector (float32, :func:`bapp.env.policy.n_features`)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_features(),), dtype=np.float32)

    def observation(self, observation):
        base = self.env.unwrapped
        ep = base.episode
        if ep.over or base.robot >= len(ep.walks):
            return np.zeros(n_features(), dtype=np.float32)
        m, walk = ep.mission, ep.walks[base.robot]
        cfg = base.config
        kind = ep.round.kinds[base.robot]
        return features(np.ravel(m.beliefs.belief), m.trip.lam_flat, walk.allowed, walk.visited, walk.pos,
                        cfg.grid.cols, walk.steps_left, ep.T, m.lost, cfg.robot_pool, m.trip.model_gamma[kind],
                        cfg.grid.allow_revisit)

    def action_masks(self) -> np.ndarray:
        """The current mask as bool (the method sb3-contrib's MaskablePPO calls)."""
        return self.env.unwrapped.action_masks()
