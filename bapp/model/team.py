"""Radial partitioning of the grid around the base, and entropy-aware base relocation
(docs/model.md §7, paper Alg. 2).

Angles are those of cell centres seen from the base centre, measured counter-clockwise from
the +column axis with rows growing downwards (so "up" on the plotted map is +90 degrees),
starting at ``offset`` radians. Sector labels are 0..n-1; the base cell is labelled -1.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numba import njit

from bapp import _split
from bapp.model.beliefs import mean_field_round
from bapp.model.config import RELOCATION_SCORES
from bapp.entropy import shannon
from bapp.model.search import Grid, allowed_cells, region_rows, start_cells

TWO_PI = 2.0 * math.pi


def _angles(shape, base, offset):
    rows, cols = shape
    rr, cc = np.mgrid[0:rows, 0:cols]
    theta = np.arctan2(-(rr - base[0]), cc - base[1]).astype(np.float64)
    return np.mod(theta - offset, TWO_PI)


def sectors(shape, base, n: int, offset: float = 0.0, mode: str = "radial", belief=None) -> np.ndarray:
    """Label every cell with its sector (0..n-1), the base with -1.

    ``radial`` cuts n equal angles. ``entropy_balanced`` orders the cells by angle and cuts so
    that each sector holds an equal share of the map's Shannon entropy (falling back to equal
    angles when the map holds no entropy). ``none`` puts every cell in sector 0.
    """
    rows, cols = shape
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n must be an integer >= 1; got {n!r}")
    base = (int(base[0]), int(base[1]))
    if not (0 <= base[0] < rows and 0 <= base[1] < cols):
        raise ValueError(f"base {base} lies outside the {rows}x{cols} grid")
    labels = np.zeros(shape, dtype=np.int64)
    if mode == "none" or n == 1:
        pass
    elif mode == "radial":
        ang = _angles(shape, base, offset)
        labels = np.minimum((ang / (TWO_PI / n)).astype(np.int64), n - 1)
    elif mode == "entropy_balanced":
        if belief is None:
            raise ValueError("entropy_balanced partitioning needs the belief map")
        ang = _angles(shape, base, offset).ravel()
        h = np.asarray(shannon(belief), dtype=np.float64).ravel().copy()
        h[base[0] * cols + base[1]] = 0.0
        total = h.sum()
        if total <= 0.0:
            return sectors(shape, base, n, offset, "radial")
        order = np.argsort(ang, kind="stable")
        cum = np.cumsum(h[order]) - 0.5 * h[order]  # entropy mass before each cell's midpoint
        lab = np.minimum((cum / total * n).astype(np.int64), n - 1)
        flat = np.empty(rows * cols, dtype=np.int64)
        flat[order] = lab
        labels = flat.reshape(shape)
    else:
        raise ValueError(f"team.partition={mode!r}: must be one of none, radial, entropy_balanced")
    labels = labels.copy()
    labels[base] = -1
    return labels


_ROUND_SECTORS: dict = {}


def round_sectors(shape, base, n: int, offset: float = 0.0, mode: str = "radial", belief=None) -> np.ndarray:
    """:func:`sectors` for a mission round, read-only. Radial and single-region labels depend on
    the base only, so they are computed once per base (the angles of every cell cost 0.2 s at
    1000x1000) and kept until another base or grid asks; entropy-balanced ones every time."""
    if mode == "entropy_balanced" and n > 1:
        labels = sectors(shape, base, n, offset, mode, belief)
        labels.setflags(write=False)
        return labels
    key = (tuple(int(v) for v in shape), (int(base[0]), int(base[1])), int(n), float(offset), mode)
    labels = _ROUND_SECTORS.get(key)
    if labels is None:
        labels = sectors(shape, base, n, offset, mode, belief)
        labels.setflags(write=False)
        _ROUND_SECTORS.clear()  # one map's labels at a time
        _ROUND_SECTORS[key] = labels
    return labels


def sector_entropy(belief, labels, n: int, cell_entropy: np.ndarray | None = None) -> np.ndarray:
    """Total Shannon entropy of each sector's cells, summed in the order of the cells.

    ``cell_entropy``: the per-cell entropy of `belief` when the caller keeps it (a mission's
    :class:`bapp.model.scores.MapScores` does), so that no logarithm of the map is taken again.
    """
    h = np.asarray(shannon(belief) if cell_entropy is None else cell_entropy, dtype=np.float64).ravel()
    lab = np.ascontiguousarray(labels, dtype=np.int64).ravel()
    if h.shape != lab.shape:
        raise ValueError(f"labels must be shaped like the belief; got {np.shape(labels)} and {np.shape(belief)}")
    return _sector_sums(h, lab, int(n))


@njit(cache=True, nogil=True)
def _sector_sums(h, labels, n):
    # one pass in cell order: the additions of numpy.add.at(out, labels[labels >= 0], h[labels >= 0])
    out = np.zeros(n)
    for c in range(h.shape[0]):
        k = labels[c]
        if k >= 0:
            out[k] += h[c]
    return out


def safe_reachable(belief, base, tau_safe: float) -> np.ndarray:
    """Cells reachable from the base by 8-connected moves through cells with belief < tau_safe."""
    b = np.asarray(belief)
    rows, cols = b.shape
    safe = b < tau_safe
    seen = np.zeros_like(safe)
    start = (int(base[0]), int(base[1]))
    seen[start] = True
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and not seen[rr, cc] and safe[rr, cc]:
                    seen[rr, cc] = True
                    queue.append((rr, cc))
    return seen & safe


def relocation_score(belief, candidate, n: int, explore_radius: float, offset: float = 0.0,
                     mode: str = "radial", score: str = "all_sectors") -> float:
    """The mean, over the n sectors around ``candidate``, of the mean Shannon entropy of each
    sector's cells within Euclidean distance r_e of it.

    ``all_sectors`` (the paper's "average entropy in all regions"): a sector with no cell
    within r_e counts 0, so a candidate that would leave robots an empty sector scores lower.
    ``nonempty``: the mean over the non-empty sectors only (-inf when all are empty), which
    rewards cells near the map's edge, where some sectors are empty.
    """
    if score not in RELOCATION_SCORES:
        raise ValueError(f"team.relocation_score={score!r}: must be one of {', '.join(RELOCATION_SCORES)}")
    b = np.asarray(belief)
    labels = sectors(b.shape, candidate, n, offset, mode, b)
    rr, cc = np.mgrid[0:b.shape[0], 0:b.shape[1]]
    near = (rr - candidate[0]) ** 2 + (cc - candidate[1]) ** 2 <= explore_radius**2
    h = np.asarray(shannon(b), dtype=np.float64)
    means = []
    for k in range(n):
        m = near & (labels == k)
        if m.any():
            means.append(h[m].mean())
        elif score == "all_sectors":
            means.append(0.0)
    return float(np.mean(means)) if means else -math.inf


def relocate(belief, base, n: int, search_radius: int, explore_radius: float, tau_safe: float,
             offset: float = 0.0, mode: str = "radial", score: str = "all_sectors",
             cell_entropy: np.ndarray | None = None) -> tuple[int, int]:
    """Paper Alg. 2: the best safe, safely reachable cell within Chebyshev r_s of the base.

    Candidates are scanned row by row; the first best score wins. The base stays when no
    candidate qualifies. ``cell_entropy``: the per-cell entropy of `belief` when the caller
    keeps it (see :func:`sector_entropy`).
    """
    b = np.asarray(belief)
    rows, cols = b.shape
    reach = safe_reachable(b, base, tau_safe)
    local = mode in ("radial", "none") or n == 1  # sectors seen from a candidate depend on its neighbourhood only
    h = None
    if local:
        h = np.asarray(shannon(b) if cell_entropy is None else cell_entropy, dtype=np.float64).reshape(b.shape)
    best, best_score = (int(base[0]), int(base[1])), -math.inf
    for dr in range(-search_radius, search_radius + 1):
        for dc in range(-search_radius, search_radius + 1):
            r, c = base[0] + dr, base[1] + dc
            if not (0 <= r < rows and 0 <= c < cols) or not reach[r, c]:
                continue
            if local:
                s = _relocation_score_near(h, (r, c), n, explore_radius, offset, mode, score)
            else:
                s = relocation_score(b, (r, c), n, explore_radius, offset, mode, score)
            if s > best_score:
                best, best_score = (int(r), int(c)), s
    return best


def _relocation_score_near(h, candidate, n, explore_radius, offset, mode, score="all_sectors") -> float:
    """:func:`relocation_score` for the radial and single-region partitions, from the entropy map
    `h`, computed on the box of cells within r_e of the candidate only: the same labels, the
    same cells in the same order, so the same number."""
    rows, cols = h.shape
    k = int(math.floor(explore_radius))
    r0, r1 = max(0, candidate[0] - k), min(rows, candidate[0] + k + 1)
    c0, c1 = max(0, candidate[1] - k), min(cols, candidate[1] + k + 1)
    rr, cc = np.mgrid[r0:r1, c0:c1]
    if mode == "none" or n == 1:
        labels = np.zeros(rr.shape, dtype=np.int64)
    else:
        theta = np.arctan2(-(rr - candidate[0]), cc - candidate[1]).astype(np.float64)
        labels = np.minimum((np.mod(theta - offset, TWO_PI) / (TWO_PI / n)).astype(np.int64), n - 1)
    labels[candidate[0] - r0, candidate[1] - c0] = -1
    near = (rr - candidate[0]) ** 2 + (cc - candidate[1]) ** 2 <= explore_radius**2
    hb = h[r0:r1, c0:c1]
    means: list = [0.0] * n if score == "all_sectors" else []  # an empty sector counts 0
    for lab in np.unique(labels[near & (labels >= 0)]):
        m = hb[near & (labels == lab)].mean()
        if score == "all_sectors":
            means[lab] = m
        else:
            means.append(m)
    return float(np.mean(means)) if means else -math.inf


# ---------------------------------------------------------------------------- round planning
@njit(cache=True, nogil=True)
def _nearest_of_each(labels, cols, br, bc, n):
    """Per label 0..n-1: the labelled cell nearest (br, bc), lowest flat index on ties (-1: none)."""
    best = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    cell = np.full(n, -1, dtype=np.int64)
    for c in range(labels.shape[0]):
        k = labels[c]
        if k < 0 or k >= n:
            continue
        d2 = (c // cols - br) ** 2 + (c % cols - bc) ** 2
        if d2 < best[k]:
            best[k] = d2
            cell[k] = c
    return cell


_NEAREST: tuple = (None, None, None)  # (labels, (cols, base row, base col, n), nearest cells)


def _nearest(labels, cols, br, bc, n):
    """:func:`_nearest_of_each` of `labels`, kept for the last read-only labels asked (those of
    :func:`round_sectors`, the same array for every round the base stays): a pass over the map
    once per base, not once per round."""
    global _NEAREST
    key = (int(cols), br, bc, int(n))
    cached, ckey, cell = _NEAREST
    if cached is labels and ckey == key and not labels.flags.writeable:
        return cell
    cell = _nearest_of_each(np.ascontiguousarray(labels, dtype=np.int64).ravel(), cols, br, bc, n)
    _NEAREST = (labels, key, cell)  # one tuple: threads see the old entry or the new one whole
    return cell


@dataclass(frozen=True)
class RoundFrame:
    """The part of the map the paths of one round can reach, and the robots' regions in it.

    A path of T cells stays within Chebyshev distance T - 1 of its first cell, so the window
    (every region's start cells widened by T - 1, and the base with its neighbours) holds every
    cell a plan can touch. Cells a plan expands lie at least one cell inside the window's
    edges unless the edge is the map's, so their neighbour lists, in move order, are those of
    the whole map, and a plan in the window is the plan on the map, cell for cell. When the
    window is the whole map the frame is the map itself.
    """

    grid: Grid  # the window (its origin and the map's shape), or the map's grid
    base: int  # the base, flat in the window
    labels: np.ndarray  # (rows, cols) sector labels of the window
    window: tuple  # (r0, r1, c0, c1) of the map
    whole: bool  # the window is the whole map

    def local(self, flat_map: np.ndarray) -> np.ndarray:
        """The window's part of a flat map array (the array itself when the window is the map)."""
        if self.whole:
            return flat_map
        r0, r1, c0, c1 = self.window
        cols = self.grid.full[1]
        return np.ascontiguousarray(flat_map.reshape(-1, cols)[r0:r1, c0:c1]).ravel()

    def allowed(self, region: int) -> np.ndarray:
        """Flat mask of the window's cells in sector `region`, base excluded."""
        return allowed_cells(self.grid, self.labels == region, self.base)

    def allowed_rows(self, regions) -> np.ndarray:
        """``allowed(regions[j])`` as row j of one read-only (len(regions), cells) array; the
        rows' start cells are found on the way (:func:`bapp.model.search.region_rows`)."""
        return region_rows(self.grid, self.labels, regions, self.base)

    def to_map(self, cells: np.ndarray) -> np.ndarray:
        """Flat window cells to flat map cells."""
        if self.whole:
            return cells
        r0, _, c0, _ = self.window
        r, c = np.divmod(np.asarray(cells, dtype=np.int64), self.grid.cols)
        return (r + r0) * self.grid.full[1] + (c + c0)


def round_frame(grid: Grid, labels: np.ndarray, base, regions, T: int) -> RoundFrame:
    """The :class:`RoundFrame` of a round whose robots plan paths of T cells in `regions`
    (sector labels) around `base`: one pass over the map, then nothing that grows with it."""
    rows, cols = grid.rows, grid.cols
    br, bc = int(base[0]), int(base[1])
    wanted = np.unique(np.asarray(regions, dtype=np.int64))
    n_lab = int(wanted[-1]) + 1 if wanted.size else 0
    nearest = _nearest(labels, cols, br, bc, n_lab)
    r_lo, r_hi, c_lo, c_hi = br - 1, br + 1, bc - 1, bc + 1
    reach = max(int(T) - 1, 0)
    # the start cells are the region's neighbours of the base, else its entry cell: all lie
    # within the box of the base's neighbours, or are the entry cell; a region with an entry
    # cell widens the window by the reach around both
    entry = nearest[wanted[wanted >= 0]] if wanted.size else nearest[:0]
    entry = entry[entry >= 0]
    if entry.size:
        er, ec = np.divmod(entry, cols)
        r_lo, r_hi = min(br - 1, int(er.min())) - reach, max(br + 1, int(er.max())) + reach
        c_lo, c_hi = min(bc - 1, int(ec.min())) - reach, max(bc + 1, int(ec.max())) + reach
    r0, r1 = max(0, r_lo), min(rows, r_hi + 1)
    c0, c1 = max(0, c_lo), min(cols, c_hi + 1)
    if (r0, r1, c0, c1) == (0, rows, 0, cols):
        return RoundFrame(grid, br * cols + bc, labels, (0, rows, 0, cols), True)
    window = Grid(r1 - r0, c1 - c0, grid.allow_stay, origin=(r0, c0), full=(rows, cols))
    return RoundFrame(window, (br - r0) * (c1 - c0) + (bc - c0), labels[r0:r1, c0:c1], (r0, r1, c0, c1), False)


def apply_outcomes(belief: np.ndarray, paths, failed, lethality: np.ndarray, malfunctions,
                   failure_model: str = "per_step") -> np.ndarray:
    """The belief after the round's outcomes, applied one after another (docs/model.md §7).

    The same arithmetic as :func:`bapp.belief.update` path by path, on one copy of the map
    instead of one per robot (:func:`bapp.model.beliefs.mean_field_round`). Paths are flat cells; an
    empty path changes nothing.
    """
    new = np.array(belief, dtype=np.float64, copy=True)
    mean_field_round(new.ravel(), paths, failed, np.asarray(lethality, dtype=np.float64).ravel(), malfunctions,
                     failure_model)
    return new


def _draws(planner, req) -> int | None:
    """Uniform numbers `planner.plan(req)` takes from its generator, or None when not known ahead.

    A beam search draws one (T, max(W K, start cells)) block of tie-break keys, none for an
    empty region; std_itp runs one search, the sweeps one per alpha; the random walk draws
    as it goes.
    """
    from bapp.model.planners import StdItpPlanner, SweepPlanner

    if isinstance(planner, StdItpPlanner):
        searches = 1
    elif isinstance(planner, SweepPlanner):
        searches = len(planner.alphas(req))
    else:
        return None
    first = start_cells(req.grid, req.allowed, req.base)
    if first.size == 0:
        return 0
    keys = max(planner.cfg.beam_width * req.grid.neighbours.shape[1], first.size)
    return searches * req.path_length * keys


def _advanced(state: dict, draws: int) -> np.random.Generator:
    bg = np.random.PCG64()
    bg.state = state
    bg.advance(draws)
    return np.random.Generator(bg)


def plan_round(planner, requests, threads: int = 1) -> list:
    """Plan every robot of a round; on `threads` threads when that cannot change a plan.

    The robots are independent given the round's belief (docs/model.md §7) except for the
    planner's generator, which they use one after another. Each robot gets its own generator
    started where the sequential run would have left it (the PCG64 stream advanced by the
    draws of the robots before it), so the plans are those of ``threads=1`` for any thread
    count. After the round every generator must have drawn exactly what was counted ahead;
    if not (or when draws cannot be counted ahead: the random planner, another bit
    generator), the round is planned sequentially.

    First the planner may plan the whole round itself (:meth:`bapp.model.base.Planner.plan_many`:
    the sweep planners' batch kernel, which splits the robots between the threads and holds
    no lock); the clones above are for the rounds it declines.
    """
    requests = list(requests)
    many = getattr(planner, "plan_many", None)
    if callable(many):
        plans = many(requests, threads)
        if plans is not None:
            return plans
    if threads <= 1 or len(requests) < 2:
        return [planner.plan(r) for r in requests]
    bitgen = planner.rng.bit_generator
    draws = [_draws(planner, r) for r in requests]
    if type(bitgen) is not np.random.PCG64 or any(d is None for d in draws):
        return [planner.plan(r) for r in requests]
    state = bitgen.state
    offsets = np.concatenate([[0], np.cumsum(draws)]).tolist()
    clones = []
    for off in offsets[:-1]:
        clone = copy.copy(planner)  # shares the config and the round's table cache
        clone.rng = _advanced(state, off)
        clones.append(clone)
    # where each robot's stream must end: where the next one's starts, and the round's end
    ends = [c.rng.bit_generator.state for c in clones[1:]] + [_advanced(state, offsets[-1]).bit_generator.state]
    # the robots dealt out in turn, one share a thread (each robot's plan depends on its own
    # clone only, so which thread plans it changes nothing)
    share = min(threads, len(requests))
    plans = [None] * len(requests)

    def deal(j):
        for i in range(j, len(requests), share):
            plans[i] = clones[i].plan(requests[i])

    _split.run_parts(deal, share)
    if any(c.rng.bit_generator.state != end for c, end in zip(clones, ends)):
        bitgen.state = state  # a planner drew other than counted: the sequential plans instead
        return [planner.plan(r) for r in requests]
    bitgen.state = ends[-1]
    return plans
