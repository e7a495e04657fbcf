"""The shared bases of the configs, the planner registry and the planners.

:class:`ConfigError`, :class:`PlannerConfig` and the planner interface (:class:`PlanRequest`,
:class:`Plan`, :class:`Planner`) live here, below all three, so that none of
:mod:`bapp.model.config`, :mod:`bapp.model.registry` and :mod:`bapp.model.planners` has to import another that
imports it back. Each of those modules re-exports what it always offered
(``bapp.model.config.ConfigError``, ``bapp.model.planners.Planner``, ...): import from there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

if TYPE_CHECKING:
    from bapp.information import CellTables  # noqa: F401
    from bapp.model.search import Grid


class ConfigError(ValueError):
    """A configuration value is out of range; the message names key, value and what is allowed."""


@dataclass
class PlannerConfig:
    """What every planner's config holds: its registered name. Each planner subclasses it.

    A subclass lists only the keys its planner reads (so the config hash of a planner covers
    only them), holds their defaults, and checks them in :meth:`validate`. It is tied to its
    planner by :func:`bapp.model.registry.register_planner`.
    """

    name: str = ""  # the planner's registered name (bapp.model.registry.planner_names())

    def validate(self, prefix: str = "planner") -> "PlannerConfig":
        """Raise ConfigError on the first out-of-range key (named ``prefix.key``); return self."""
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"{prefix}.name={self.name!r}: must be a non-empty string")
        return self


@dataclass(frozen=True)
class PlanRequest:
    """Everything a planner sees for one robot deployment.

    Arrays are flat and read-only by contract: planners cache per-belief tables keyed on the
    array objects, so a caller builds a new array rather than editing one in place.
    """

    grid: Grid
    belief: np.ndarray  # (cells,) P(hazard) the robot leaves with
    lethality: np.ndarray  # (cells,) lethality map used by the model
    malfunction: float  # gamma of this robot's kind, as the model assumes it (belief.malfunction)
    allowed: np.ndarray  # (cells,) bool: cells of the robot's region, base excluded
    base: int  # flat index of the base
    path_length: int  # T
    robots_lost: int  # r_lost so far in the mission
    robots_total: int  # r_total, the robot pool
    allow_revisit: bool = False
    # (n, cells) bool layouts drawn from the joint posterior: the mutual_info objective's input
    posterior_samples: np.ndarray | None = None
    # how the robot malfunctions (world.failure_model, docs/model.md §10): per_step | per_path
    failure_model: str = "per_step"


@dataclass(frozen=True)
class Plan:
    cells: np.ndarray  # flat cell indices in path order (may be shorter than T, or empty)
    alpha: float  # behavioural parameter of the deployed path (nan for random, 1 for std_itp)
    gain: float  # Shannon gain of the path on the true belief (nats)
    candidates: int  # number of candidate paths planned (one per alpha)
    # sig, tid: the deployed candidate's selection score beats the alpha = 1 (Shannon)
    # candidate's beyond TIE_REL (docs/model.md §12); None for planners without an alpha sweep
    alpha_decisive: bool | None = None


class Planner:
    """Base class: `plan` one path; `wants_hifi` is the TID trigger (False elsewhere).

    A subclass is registered with :func:`bapp.model.registry.register_planner`, which sets ``name``.
    """

    name = "planner"

    def __init__(self, cfg: PlannerConfig, rng: np.random.Generator):
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        self.cfg = cfg
        self.rng = rng

    def plan(self, req: PlanRequest) -> Plan:  # pragma: no cover - interface
        raise NotImplementedError

    def plan_many(self, reqs: Sequence[PlanRequest], threads: int = 1) -> list[Plan] | None:
        """The plans of a round's robots at once, or None (the default): then the round calls
        :meth:`plan` robot by robot, in order. A planner that returns plans must return
        ``[self.plan(r) for r in reqs]`` exactly, its generator left where those calls would
        leave it, for any ``threads`` (planning threads it may use)."""
        return None

    def wants_hifi(self, deployment: int, entropy_history: Sequence[float]) -> bool:
        return False
