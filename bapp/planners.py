"""The four planners of the paper behind one interface, and a registry (SPEC section 6).

A planner is a strategy object that owns an injected ``numpy.random.Generator`` and turns a
:class:`PlanRequest` (the belief the robot leaves with, its region, its malfunction rate and
the mission's loss count) into a :class:`Plan`.

* ``random``  — uniform random self-avoiding walk (baseline);
* ``std_itp`` — beam search on the Shannon objective (the classical planner);
* ``sig``     — BAPP-SIG, paper Alg. 1: alpha-hat follows robot losses, a narrow sweep
                around it, the best candidate by the selection score;
* ``tid``     — BAPP-TID: a broad alpha sweep with the same selection, plus the
                entropy-progress trigger for high-fidelity deployments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .config import PlannerConfig
from .information import CellTables, TableCache, _tables_unchecked, score_flat
from .search import TIE_REL, Grid, beam_search, random_walk


@dataclass(frozen=True)
class PlanRequest:
    """Everything a planner sees for one robot deployment.

    Arrays are flat and read-only by contract: planners cache per-belief tables keyed on the
    array objects, so a caller builds a new array rather than editing one in place.
    """

    grid: Grid
    belief: np.ndarray  # (cells,) P(hazard) the robot leaves with
    lethality: np.ndarray  # (cells,) lethality map used by the model
    malfunction: float  # per-step gamma of this robot's kind
    allowed: np.ndarray  # (cells,) bool: cells of the robot's region, base excluded
    base: int  # flat index of the base
    path_length: int  # T
    robots_lost: int  # r_lost so far in the mission
    robots_total: int  # r_total, the robot pool
    allow_revisit: bool = False


@dataclass(frozen=True)
class Plan:
    cells: np.ndarray  # flat cell indices in path order (may be shorter than T, or empty)
    alpha: float  # behavioural parameter of the deployed path (nan for random, 1 for std_itp)
    gain: float  # Shannon gain of the path on the true belief (nats)
    candidates: int  # number of candidate paths planned (one per alpha)


def shannon_tables(req: PlanRequest) -> CellTables:
    return _tables_unchecked(req.belief, req.lethality, req.malfunction, "shannon", 1.0)


def shannon_gain(req: PlanRequest, cells: np.ndarray, tables: CellTables | None = None) -> float:
    if cells.size == 0:
        return 0.0
    t = tables if tables is not None else shannon_tables(req)
    return float(score_flat(t, cells[None, :].astype(np.int64), np.array([cells.size], dtype=np.int64))[0])


class Planner:
    """Base class: `plan` one path; `wants_hifi` is the TID trigger (False elsewhere)."""

    name = "planner"

    def __init__(self, cfg: PlannerConfig, rng: np.random.Generator):
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        self.cfg = cfg
        self.rng = rng

    def plan(self, req: PlanRequest) -> Plan:  # pragma: no cover - interface
        raise NotImplementedError

    def wants_hifi(self, deployment: int, entropy_history: Sequence[float]) -> bool:
        return False


class RandomPlanner(Planner):
    name = "random"

    def plan(self, req: PlanRequest) -> Plan:
        cells = random_walk(req.grid, req.base, req.allowed, req.path_length, self.rng, req.allow_revisit)
        return Plan(cells, math.nan, shannon_gain(req, cells), 1)


class StdItpPlanner(Planner):
    name = "std_itp"

    def plan(self, req: PlanRequest) -> Plan:
        tables = shannon_tables(req)
        cells, score = beam_search(req.grid, tables, req.base, req.allowed, req.path_length,
                                   self.cfg.beam_width, self.rng, req.allow_revisit)
        return Plan(cells, 1.0, float(score), 1)


class SweepPlanner(Planner):
    """Plan one path per alpha with the behavioural objective; deploy the best by selection."""

    def __init__(self, cfg: PlannerConfig, rng: np.random.Generator):
        super().__init__(cfg, rng)
        # the robots of a team round share one belief: their per-alpha tables are computed once
        self._cache = TableCache()

    def alphas(self, req: PlanRequest) -> list[float]:  # pragma: no cover - interface
        raise NotImplementedError

    def _tables(self, req: PlanRequest, objective: str, alpha: float) -> CellTables:
        return self._cache.get(req.belief, req.lethality, req.malfunction, objective, alpha)

    def plan(self, req: PlanRequest) -> Plan:
        cfg = self.cfg
        shannon = self._tables(req, "shannon", 1.0)
        best = None
        for alpha in self.alphas(req):
            if cfg.objective == "shannon" or alpha == 1.0:
                tables = shannon
            else:
                tables = self._tables(req, cfg.objective, alpha)
            cells, own = beam_search(req.grid, tables, req.base, req.allowed, req.path_length,
                                     cfg.beam_width, self.rng, req.allow_revisit)
            gain = shannon_gain(req, cells, shannon)
            score = gain if cfg.selection == "shannon" else own
            # the first alpha of the sweep wins among candidates tied within TIE_REL
            if best is None or score - best[0] > TIE_REL * max(abs(score), abs(best[0])):
                best = (score, cells, alpha, gain)
        _, cells, alpha, gain = best
        return Plan(cells, float(alpha), float(gain), len(self.alphas(req)))


def sig_alpha_hat(robots_lost: int, robots_total: int, cfg: PlannerConfig) -> float:
    """alpha-hat = alpha_min + (alpha_max - alpha_min) r_lost / r_total (paper Alg. 1, line 2)."""
    if cfg.alpha_schedule == "fixed":
        return cfg.alpha_min
    frac = min(1.0, robots_lost / robots_total) if robots_total > 0 else 1.0
    return cfg.alpha_min + (cfg.alpha_max - cfg.alpha_min) * frac


def sig_alphas(robots_lost: int, robots_total: int, cfg: PlannerConfig) -> list[float]:
    """The sweep {alpha-hat - eps, ..., alpha-hat + eps} in steps of delta, floored, without repeats."""
    a_hat = sig_alpha_hat(robots_lost, robots_total, cfg)
    n = int(math.floor(2.0 * cfg.epsilon / cfg.delta + 1e-9))
    out: list[float] = []
    for k in range(n + 1):
        a = round(max(cfg.alpha_floor, a_hat - cfg.epsilon + k * cfg.delta), 12)
        if a not in out:
            out.append(a)
    return out


class SigPlanner(SweepPlanner):
    name = "sig"

    def alphas(self, req: PlanRequest) -> list[float]:
        return sig_alphas(req.robots_lost, req.robots_total, self.cfg)


def tid_trigger(deployment: int, entropy_history: Sequence[float], cfg: PlannerConfig) -> bool:
    """Entropy-progress trigger of BAPP-TID before deployment (or round) d (SPEC section 6).

    `entropy_history[k]` is the normalised map entropy after deployment k (index 0 is the
    initial 1.0), so it holds at least d values. With dH = H_{d-1-tau} - H_{d-1}: no trigger
    while d - 1 < tau; for d <= d_T trigger when dH < theta_early; later when
    dH < max(eps_min, eps_max - kappa d).
    """
    d = deployment
    if d - 1 < cfg.tau:
        return False
    dh = entropy_history[d - 1 - cfg.tau] - entropy_history[d - 1]
    if d <= cfg.d_T:
        return dh < cfg.theta_early
    return dh < max(cfg.eps_min, cfg.eps_max - cfg.kappa * d)


class TidPlanner(SweepPlanner):
    name = "tid"

    def alphas(self, req: PlanRequest) -> list[float]:
        return [float(a) for a in self.cfg.alphas]

    def wants_hifi(self, deployment: int, entropy_history: Sequence[float]) -> bool:
        return bool(self.cfg.trigger) and tid_trigger(deployment, entropy_history, self.cfg)


REGISTRY: dict[str, Callable[[PlannerConfig, np.random.Generator], Planner]] = {
    "random": RandomPlanner,
    "std_itp": StdItpPlanner,
    "sig": SigPlanner,
    "tid": TidPlanner,
}


def make_planner(cfg: PlannerConfig, rng: np.random.Generator) -> Planner:
    try:
        factory = REGISTRY[cfg.name]
    except KeyError:
        raise ValueError(f"planner.name={cfg.name!r}: must be one of {', '.join(REGISTRY)}") from None
    return factory(cfg, rng)
