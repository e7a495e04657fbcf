"""The four planners of the paper behind one interface (docs/model.md §6).

A planner is a strategy object that owns an injected ``numpy.random.Generator`` and turns a
:class:`PlanRequest` (the belief the robot leaves with, its region, its malfunction rate and
the mission's loss count) into a :class:`Plan`.

* ``random``  — uniform random self-avoiding walk (baseline);
* ``std_itp`` — beam search on the Shannon objective (the classical planner), or on the
                mutual information of the outcome under the joint posterior (objective
                ``mutual_info``, docs/model.md §11);
* ``sig``     — BAPP-SIG, paper Alg. 1: alpha-hat follows robot losses, a narrow sweep
                around it, the best candidate by the selection score;
* ``tid``     — BAPP-TID: a broad alpha sweep with the same selection, plus the
                entropy-progress trigger for high-fidelity deployments.

Each is registered, with its config class (:mod:`bapp.model.config`) and its look in the figures,
by :func:`bapp.model.registry.register_planner`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import numpy as np

from bapp.model.base import Plan, PlannerConfig, PlanRequest, Planner
from bapp.model.config import RandomConfig, SigConfig, StdItpConfig, SweepConfig, TidConfig
from bapp.model.registry import make_planner, register_planner

if TYPE_CHECKING:
    from bapp.information import CellTables

# The kernels (bapp.information, bapp.model.search: numba) are imported where a plan is made, so
# importing this module registers the planners without loading numba: the parent of a
# pool run lists and configures planners but never plans.

__all__ = ["PlanRequest", "Plan", "Planner", "PlannerConfig", "RandomPlanner", "StdItpPlanner", "SweepPlanner",
           "SigPlanner", "TidPlanner", "make_planner", "shannon_gain", "sig_alpha_hat", "sig_alphas", "tid_trigger"]


def shannon_tables(req: PlanRequest) -> CellTables:
    from bapp.information import _tables_unchecked

    return _tables_unchecked(req.belief, req.lethality, req.malfunction, "shannon", 1.0, req.failure_model)


def shannon_gain(req: PlanRequest, cells: np.ndarray, tables: CellTables | None = None) -> float:
    from bapp.information import score_flat

    if cells.size == 0:
        return 0.0
    t = tables if tables is not None else shannon_tables(req)
    return float(score_flat(t, cells[None, :].astype(np.int64), np.array([cells.size], dtype=np.int64))[0])


@register_planner(name="random", config=RandomConfig)
class RandomPlanner(Planner):
    cfg: RandomConfig

    def plan(self, req: PlanRequest) -> Plan:
        from bapp.model.search import random_walk

        cells = random_walk(req.grid, req.base, req.allowed, req.path_length, self.rng, req.allow_revisit)
        return Plan(cells, math.nan, shannon_gain(req, cells), 1)


@register_planner(name="std_itp", config=StdItpConfig)
class StdItpPlanner(Planner):
    cfg: StdItpConfig

    def plan(self, req: PlanRequest) -> Plan:
        from bapp.model.search import beam_search

        tables = shannon_tables(req)
        if self.cfg.objective == "mutual_info":
            from bapp.model.mutual_info import beam_search_mi

            if req.posterior_samples is None:
                raise ValueError("planner.objective=mutual_info needs posterior samples (belief.model=joint)")
            cells, _ = beam_search_mi(req.grid, req.posterior_samples, req.lethality, req.malfunction, req.base,
                                      req.allowed, req.path_length, self.cfg.beam_width, self.rng,
                                      req.allow_revisit, req.failure_model)
            return Plan(cells, 1.0, shannon_gain(req, cells, tables), 1)
        cells, score = beam_search(req.grid, tables, req.base, req.allowed, req.path_length,
                                   self.cfg.beam_width, self.rng, req.allow_revisit)
        return Plan(cells, 1.0, float(score), 1)


# True: a sweep planner plans through its batch kernel (SweepPlanner.plan_many) wherever that
# kernel applies, one robot or a round; False: one beam search per alpha from Python
# (SweepPlanner._plan_each), the reference the tests compare the batch with
BATCH = [True]


class SweepPlanner(Planner):
    """Plan one path per alpha with the behavioural objective; deploy the best by selection."""

    cfg: SweepConfig

    def __init__(self, cfg: SweepConfig, rng: np.random.Generator):
        super().__init__(cfg, rng)
        from bapp.information import TableCache

        # the robots of a team round share one belief: their per-alpha tables are computed once
        self._cache = TableCache()

    def alphas(self, req: PlanRequest) -> list[float]:  # pragma: no cover - interface
        raise NotImplementedError

    def _tables(self, req: PlanRequest, objective: str, alpha: float) -> CellTables:
        return self._cache.get(req.belief, req.lethality, req.malfunction, objective, alpha, req.failure_model)

    def plan(self, req: PlanRequest) -> Plan:
        if BATCH[0]:
            plans = self.plan_many([req])
            if plans is not None:
                return plans[0]
        return self._plan_each(req)

    def _plan_each(self, req: PlanRequest) -> Plan:
        """One beam search per alpha from Python, then the choice among the paths: the
        reference :meth:`plan_many` reproduces, and the plan of what it declines."""
        from bapp.model.search import TIE_REL, beam_search, start_cells

        cfg = self.cfg
        first = start_cells(req.grid, req.allowed, req.base)  # the same region for every alpha
        shannon = self._tables(req, "shannon", 1.0)
        alphas = self.alphas(req)
        # alpha = 1 outside the sweep (SIG, mostly): its reference plan gets a generator seeded
        # from where the planner's stream stands now, without drawing from it (the same for a
        # thread clone at that position)
        ref_rng = None if 1.0 in alphas else _reference_rng(self.rng)
        best = shannon_score = None
        for alpha in alphas:
            if cfg.objective == "shannon" or alpha == 1.0:
                tables = shannon
            else:
                tables = self._tables(req, cfg.objective, alpha)
            cells, own = beam_search(req.grid, tables, req.base, req.allowed, req.path_length,
                                     cfg.beam_width, self.rng, req.allow_revisit, first)
            gain = shannon_gain(req, cells, shannon)
            score = gain if cfg.selection == "shannon" else own
            if alpha == 1.0 and shannon_score is None:
                shannon_score = score
            # the first alpha of the sweep wins among candidates tied within TIE_REL
            if best is None or _beats(score, best[0], TIE_REL):
                best = (score, cells, alpha, gain)
        if shannon_score is None:  # alpha = 1 is not in the sweep: plan it for the column only
            cells, own = beam_search(req.grid, shannon, req.base, req.allowed, req.path_length,
                                     cfg.beam_width, ref_rng, req.allow_revisit, first)
            shannon_score = shannon_gain(req, cells, shannon) if cfg.selection == "shannon" else own
        score, cells, alpha, gain = best
        return Plan(cells, float(alpha), float(gain), len(alphas),
                    alpha_decisive=bool(_beats(score, shannon_score, TIE_REL)))


    def plan_many(self, reqs: Sequence[PlanRequest], threads: int = 1) -> list[Plan] | None:
        """The plans of a round's robots, ``[self.plan(r) for r in reqs]``, from one kernel call
        per thread (bapp.model.search._sweep_batch, which holds no lock), or None when this round
        must be planned robot by robot.

        Every search reads its tie-break keys from the planner's PCG64 stream at the position
        the robot-by-robot run would have reached, and the stream ends where that run leaves
        it, so the plans and the draws are the same for any thread count. Only the common case
        is batched: the incremental kernel's objectives (shannon, be_prior) without revisits,
        requests that differ only in region and malfunction, an alpha sweep that holds 1 (SIG
        plans the alpha = 1 path on another generator otherwise) and a PCG64 generator; the
        rest returns None."""
        from bapp.model import pcg, search
        from bapp._split import run_parts
        from bapp.model.search import TIE_REL

        reqs = list(reqs)
        cfg = self.cfg
        if type(self).plan is not SweepPlanner.plan or type(self)._tables is not SweepPlanner._tables:
            return None  # a subclass that plans otherwise: its own plan, robot by robot
        if not reqs or not (search.INCREMENTAL[0] and search.CLOSED_FORM[0] and search.LAZY_KEYS[0]):
            return None
        if cfg.objective not in ("shannon", "be_prior") or cfg.beam_width < 1:
            return None
        r0 = reqs[0]
        T = r0.path_length
        if not (isinstance(T, (int, np.integer)) and T >= 1):
            return None
        alphas = self.alphas(r0)
        if 1.0 not in alphas:
            return None
        for r in reqs:
            if (r.allow_revisit or r.grid != r0.grid or r.belief is not r0.belief or r.lethality is not r0.lethality
                    or r.base != r0.base or r.path_length != T or r.failure_model != r0.failure_model
                    or self.alphas(r) != alphas):
                return None
        stream = pcg.stream_state(self.rng)
        if stream is None:
            return None
        # the tables: every robot's Shannon tables and one per alpha of the sweep, by malfunction,
        # numbered in the order the robots first ask for them
        keys, index = [], {}

        def table(req, objective, alpha):
            key = (req.malfunction, objective, alpha, req.failure_model)
            if key not in index:
                index[key] = len(keys)
                keys.append(key)
            return index[key]

        A = len(alphas)
        own_tab = np.empty((len(reqs), A), dtype=np.int64)
        sh_tab = np.empty(len(reqs), dtype=np.int64)
        by_gamma: dict = {}  # a robot's table numbers depend on its malfunction only
        for i, r in enumerate(reqs):
            row = by_gamma.get(r.malfunction)
            if row is None:
                sh = table(r, "shannon", 1.0)
                row = by_gamma[r.malfunction] = (sh, [sh if (cfg.objective == "shannon" or alpha == 1.0)
                                                      else table(r, cfg.objective, alpha) for alpha in alphas])
            sh_tab[i] = row[0]
            own_tab[i] = row[1]
        grid = r0.grid
        nbrs = grid.neighbours
        allowed = _rows_of_one([r.allowed for r in reqs])
        if allowed is None:
            allowed = np.stack([r.allowed for r in reqs])
        starts = search.known_starts(allowed)  # the mask's start cells, when the round's frame found them
        # what self._tables would give (a subclass that overrides it was sent away above); with
        # the start cells known, only at the cells the robots' paths can reach
        reach = None if starts is None else search._reach_cells(allowed, starts[0], starts[1], grid.cols, int(T))
        tabs, log_paths = self._cache.stacked(r0.belief, r0.lethality, keys, threads, cells=reach)
        # each robot's draws: one (T, W K) block per alpha (start cells are at most K, and the
        # region has one unless it is empty)
        block = T * cfg.beam_width * nbrs.shape[1]
        nonempty = allowed.any(axis=1) if starts is None else starts[1] > 0
        draws = np.where(nonempty, A * block, 0).astype(np.int64)
        offsets = np.concatenate([[0], np.cumsum(draws)[:-1]]).astype(np.int64)
        paths = np.empty((len(reqs), A, T), dtype=np.int64)
        lengths = np.empty((len(reqs), A), dtype=np.int64)
        own = np.empty((len(reqs), A))
        gain = np.empty((len(reqs), A))
        hkeys = search._hash_keys(grid)
        args = (int(T), int(cfg.beam_width), TIE_REL, nbrs, hkeys)

        def run(lo, hi, counts):
            search._sweep_batch(*args, allowed[lo:hi], int(r0.base), grid.cols, tabs, log_paths, own_tab[lo:hi],
                                sh_tab[lo:hi], stream, offsets[lo:hi], paths[lo:hi], lengths[lo:hi], own[lo:hi],
                                gain[lo:hi], counts, bool(search.PRUNE[0]),
                                *(() if starts is None else (starts[0][lo:hi], starts[1][lo:hi])))

        n_threads = max(1, min(int(threads), len(reqs)))
        if n_threads == 1:
            run(0, len(reqs), search.RESCORED)
        else:
            cuts = np.linspace(0, len(reqs), n_threads + 1).round().astype(int)
            # a counter of its own per thread: the kernel bumps it every beam step, and one
            # shared cache line written by both threads cost a fifth of a 500-robot round's
            # kernel time (and the unsynchronised sums lost counts)
            counts = np.zeros((n_threads, 8), dtype=np.int64)  # 64 bytes a thread: a line each
            run_parts(lambda j: run(cuts[j], cuts[j + 1], counts[j, :4]), n_threads)
            search.RESCORED += counts[:, :4].sum(axis=0)
        self.rng.bit_generator.advance(int(draws.sum()))
        # each robot's choice among its alphas: _plan_each's loop over _beats, in one kernel
        best = np.empty(len(reqs), dtype=np.int64)
        decisive = np.empty(len(reqs), dtype=np.bool_)
        search._choose(gain if cfg.selection == "shannon" else own, list(alphas).index(1.0), TIE_REL, best, decisive)
        rr = np.arange(len(reqs))
        chosen = paths[rr, best]  # each robot's chosen path, in one new array: its rows are the plans' cells
        n_cells = lengths[rr, best].tolist()
        g = gain[rr, best].tolist()
        a = [float(alphas[k]) for k in best.tolist()]
        dec = decisive.tolist()
        return [Plan(chosen[i, :n_cells[i]], a[i], g[i], A, alpha_decisive=dec[i]) for i in range(len(reqs))]


def _rows_of_one(arrays):
    """The 2-D array whose rows 0, 1, ... these arrays are, in order, or None: a team round's
    regions come as the rows of one mask (bapp.model.team.RoundFrame.allowed_rows), which the batch
    kernel can take as it is instead of a copy."""
    from bapp.model.search import _REGIONS

    known = getattr(_REGIONS, "starts", None)  # this thread's last region mask and its row views
    if known is not None and len(arrays) == len(known[3]) and all(a is v for a, v in zip(arrays, known[3])):
        return known[0]
    for mask in (arrays[0].base,) + ((known[0],) if known is not None else ()):
        if _is_rows(mask, arrays):
            return mask
    return None


def _is_rows(mask, arrays) -> bool:
    """Whether ``arrays`` are rows 0, 1, ... of the C-contiguous 2-D array ``mask``, by their memory."""
    if not (isinstance(mask, np.ndarray) and mask.ndim == 2 and mask.flags.c_contiguous
            and mask.shape[0] == len(arrays) and mask.dtype == arrays[0].dtype):
        return False
    owner = mask if mask.base is None else mask.base  # what a view of mask names as its base
    start, step = mask.ctypes.data, mask.strides[0]
    for j, a in enumerate(arrays):
        if a.base is not owner or a.shape != mask.shape[1:] or a.ctypes.data != start + j * step:
            return False
    return True


def _beats(score: float, other: float, tie_rel: float) -> bool:
    """``score`` is higher than ``other`` by more than the relative tie tolerance."""
    return score - other > tie_rel * max(abs(score), abs(other))


def _reference_rng(rng: np.random.Generator) -> np.random.Generator:
    """A generator determined by ``rng``'s current state that leaves ``rng`` untouched."""
    st = rng.bit_generator.state
    words = [int(st["state"]["state"]), int(st["state"]["inc"])] if "state" in st.get("state", {}) else [0]
    ints = [w >> (32 * k) & 0xFFFFFFFF for w in words for k in range(4)]
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(ints, spawn_key=(1,))))


def sig_alpha_hat(robots_lost: int, robots_total: int, cfg: SigConfig) -> float:
    """alpha-hat = alpha_min + (alpha_max - alpha_min) r_lost / r_total (paper Alg. 1, line 2)."""
    if cfg.alpha_schedule == "fixed":
        return cfg.alpha_min
    frac = min(1.0, robots_lost / robots_total) if robots_total > 0 else 1.0
    return cfg.alpha_min + (cfg.alpha_max - cfg.alpha_min) * frac


def sig_alphas(robots_lost: int, robots_total: int, cfg: SigConfig) -> list[float]:
    """The sweep {alpha-hat - eps, ..., alpha-hat + eps} in steps of delta, floored, without repeats."""
    a_hat = sig_alpha_hat(robots_lost, robots_total, cfg)
    n = int(math.floor(2.0 * cfg.epsilon / cfg.delta + 1e-9))
    out: list[float] = []
    for k in range(n + 1):
        a = round(max(cfg.alpha_floor, a_hat - cfg.epsilon + k * cfg.delta), 12)
        if a not in out:
            out.append(a)
    return out


@register_planner(name="sig", config=SigConfig)
class SigPlanner(SweepPlanner):
    cfg: SigConfig

    def alphas(self, req: PlanRequest) -> list[float]:
        return sig_alphas(req.robots_lost, req.robots_total, self.cfg)


def tid_trigger(deployment: int, entropy_history: Sequence[float], cfg: TidConfig) -> bool:
    """Entropy-progress trigger of BAPP-TID before deployment (or round) d (docs/model.md §6).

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


@register_planner(name="tid", config=TidConfig)
class TidPlanner(SweepPlanner):
    cfg: TidConfig

    def alphas(self, req: PlanRequest) -> list[float]:
        return [float(a) for a in self.cfg.alphas]

    def wants_hifi(self, deployment: int, entropy_history: Sequence[float]) -> bool:
        return bool(self.cfg.trigger) and tid_trigger(deployment, entropy_history, self.cfg)
