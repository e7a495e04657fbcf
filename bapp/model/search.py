"""Path generation over a region of the grid: beam search (forward search with belief
rollout, SPEC section 5) and the uniform random walk.

Cells are flat indices ``row * cols + col``. A region is a boolean mask of the cells a
robot may enter; the base cell is never enterable. A path starts next to the base; when no
region cell touches the base (a narrow sector) the robot is carried to the region's entry
cell (the region cell nearest the base, lowest index on ties), which becomes c_1.

The beam keeps at most ``beam_width`` partial paths per step. Two partial paths with the same
cells (as a multiset) and the same last cell have the same score and the same futures, so
only one of them is kept; ties in score are broken by random keys drawn from the planner's
generator; "equal" means within 1e-9 of the largest |score| of the step (see
:data:`TIE_REL`): far above the rounding of the objective (about 1e-15 relative for the closed
form, 1e-10 for the direct formula at the tiny survival probabilities of long paths) and
far below differences that matter.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from numba import njit

from bapp.model import pcg
from bapp._scratch import ZeroedMask
from bapp.information import SERIES_EPS, SERIES_TERMS, CellTables, _closed_form, _finish_sa, _score_path, _series_gain, _series_row

_HASH_KEYS = np.random.default_rng(0x5EED_BA99).integers(1, 2**63 - 1, size=(2, 1 << 16), dtype=np.int64)
# True: self-avoiding Shannon-form scores use the closed form of information._finish_sa;
# False: the direct formula. Both agree to ~1e-15; the switch exists so tests can check that
# the fast path changes no decision.
CLOSED_FORM = [True]
# True: self-avoiding Shannon-form beams score each candidate from its parent's running state
# (bapp.information._series_gain, O(1) in the path length) and select with _select_fast; False:
# the full-path kernel _beam_kernel, the reference the tests and the bench compare with. The
# two choose the same paths: the series is within _score_error of the closed form, and a step
# whose tie grouping depends on a difference smaller than that (a candidate within the error of
# the edge of its tie group) is scored again with the closed form, the reference's own scores,
# before it selects. Without that guard, rounding moved one tie in 13,997 fig3 deployments.
INCREMENTAL = [True]
# steps the incremental beam has selected, those it scored again with the closed form, the
# candidates it made, and those it scored (the rest were pruned by their brackets, see PRUNE):
# a diagnostic for the bench (threads planning at once may lose a count)
RESCORED = np.zeros(4, dtype=np.int64)
# True: beam_search makes its tie-break keys in the kernel from a PCG64 generator's stream
# (bapp.model.pcg) instead of drawing the whole block; False: it draws the block (the same keys, the
# same stream afterwards; the switch exists so tests and the bench can compare the two)
LAZY_KEYS = [True]
# True: a step of the incremental beam that makes more candidates than it keeps scores them in
# two passes: a bracket of each from its series' first eight terms, then the series only for
# those whose bracket reaches the tie group of the last one kept (_bracket, _prune; the same
# selection). False: every candidate's series at once (the tests compare the two).
PRUNE = [True]
TIE_REL = 1e-9  # scores within 1e-9 of the step's largest |score| count as ties


@dataclass(frozen=True)
class Grid:
    """Shape and move set of the grid, with a neighbour table (cells, K) padded with -1.

    A grid can be a window of a larger map: ``origin`` is the map cell of its top-left cell
    and ``full`` the map's (rows, cols) (None: the grid is the whole map). Planning works in
    the window's own flat indices; only the beam's hash keys are those of the map cells, so
    a window plans exactly as the whole map would (see :func:`bapp.model.team.round_frame`).
    """

    rows: int
    cols: int
    allow_stay: bool = False
    origin: tuple = (0, 0)
    full: tuple | None = None

    @property
    def n_cells(self) -> int:
        return self.rows * self.cols

    def flat(self, rc) -> int:
        return int(rc[0]) * self.cols + int(rc[1])

    def rc(self, flat):
        flat = np.asarray(flat, dtype=np.int64)
        return np.stack([flat // self.cols, flat % self.cols], axis=-1)

    @property
    def neighbours(self) -> np.ndarray:
        return _neighbour_table(self.rows, self.cols, self.allow_stay)


_NBR_CACHE: dict = {}


def _neighbour_table(rows, cols, allow_stay):
    """Row c: the in-bounds neighbours of cell c in move order, packed to the left, then -1."""
    key = (rows, cols, allow_stay)
    table = _NBR_CACHE.get(key)
    if table is None:  # threads may build one twice; each returns its own, never a missing key
        moves = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if allow_stay or (dr, dc) != (0, 0)]
        rr, cc = np.divmod(np.arange(rows * cols, dtype=np.int64), cols)
        table = np.full((rows * cols, len(moves)), -1, dtype=np.int64)
        k = np.zeros(rows * cols, dtype=np.int64)  # next free slot of each row
        cells = np.arange(rows * cols)
        for dr, dc in moves:
            r2, c2 = rr + dr, cc + dc
            ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
            table[cells[ok], k[ok]] = r2[ok] * cols + c2[ok]
            k += ok
        table.setflags(write=False)
        if len(_NBR_CACHE) >= 16:  # windows change shape from round to round: keep the cache small
            _NBR_CACHE.clear()
        _NBR_CACHE[key] = table
    return table


def start_cells(grid: Grid, allowed: np.ndarray, base: int) -> np.ndarray:
    """Cells a path may start with: allowed neighbours of the base (ascending), else the entry
    cell (the allowed cell nearest the base, lowest index on ties); empty for an empty region.
    The kernel :func:`_start_cells_into` computes them, the one the round's batch calls."""
    allowed = np.asarray(allowed)
    if allowed.dtype != np.bool_ or allowed.shape != (grid.n_cells,):
        raise ValueError(f"allowed must be a flat bool mask of {grid.n_cells} cells; got {allowed.dtype} {allowed.shape}")
    if not 0 <= int(base) < grid.n_cells:
        raise ValueError(f"base must be a flat cell index in [0, {grid.n_cells}); got {base!r}")
    nbrs = grid.neighbours
    out = np.empty(nbrs.shape[1], dtype=np.int64)
    return out[:_start_cells_into(nbrs, allowed, int(base), grid.cols, out)]


def allowed_cells(grid: Grid, region: np.ndarray | None, base: int) -> np.ndarray:
    """Flat boolean mask of enterable cells: inside the region, never the base."""
    if region is None:
        allowed = np.ones(grid.n_cells, dtype=bool)
    else:
        region = np.asarray(region, dtype=bool)
        if region.shape != (grid.rows, grid.cols):
            raise ValueError(f"region must be a bool mask of shape {(grid.rows, grid.cols)}; got {region.shape}")
        allowed = region.ravel().copy()
    allowed[base] = False
    return allowed


#: per thread: ``starts``, the last mask :func:`region_rows` made there, its rows' start cells
#: and its row views, (mask, first, counts, views); ``mask``, the memory it fills (bapp._scratch)
_REGIONS = threading.local()


def region_rows(grid: Grid, labels: np.ndarray, regions, base: int) -> np.ndarray:
    """``allowed_cells(grid, labels == regions[j], base)`` as row j of one read-only
    (len(regions), cells) mask, and every row's :func:`start_cells`, in one pass over the cells.

    A round's robots each plan in their own sector, so a row is mostly False: the mask is kept
    between rounds (:class:`bapp._scratch.ZeroedMask`), and a round clears the cells the last
    one set and sets its own, instead of writing all 18 MB of a 500-robot round on 1000x1000.
    The entry cells (the region's cells nearest the base) are found in the same pass, rather
    than by a scan of the whole window per robot in the batch kernel (10 of its 23 ms in that
    round). :func:`known_starts` gives the start cells back for the mask just made.
    """
    lab_in, reg_in = np.asarray(labels), np.asarray(regions)
    for key, a in (("labels", lab_in), ("regions", reg_in)):
        if a.size and not (np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_):
            raise ValueError(f"{key} must be integer sector labels; got dtype {a.dtype}")
    lab = np.array(lab_in, dtype=np.int64).ravel()  # a copy: clearing its cells later reads it
    reg = np.array(reg_in, dtype=np.int64).ravel()
    if lab.shape != (grid.n_cells,):
        raise ValueError(f"labels must hold the grid's {grid.n_cells} cells; got {np.shape(labels)}")
    if not 0 <= int(base) < grid.n_cells:
        raise ValueError(f"base must be a flat cell index in [0, {grid.n_cells}); got {base!r}")
    nbrs = grid.neighbours
    base, n, R = int(base), lab.size, reg.size
    local = _REGIONS
    local.starts = None  # the last mask's memory may be handed out again once nothing else holds it
    if getattr(local, "mask", None) is None:
        local.mask = ZeroedMask()
    first = np.empty((R, nbrs.shape[1]), dtype=np.int64)
    counts = np.zeros(R, dtype=np.int64)
    if R:
        uniq, slot, order, ptr, entry = _region_index(reg)
        cols = grid.cols
        lo, hi = int(uniq[0]), int(uniq[-1])  # Python ints: no overflow for labels near the int64 ends
        dense = hi - lo < 4 * (uniq.size + n)  # a table of the labels' span, else a binary search
        # the next call clears what this one sets, from the same (copied) description
        flat = local.mask.take(R * n, lambda buf: _region_mark(lab, uniq, order, ptr, base, cols, n, buf, False, entry,
                                                               dense))
        _region_mark(lab, uniq, order, ptr, base, cols, n, flat, True, entry, dense)
        local.mask.seal()
    else:
        flat = np.zeros(0, dtype=np.bool_)
    rows = flat.reshape(R, n)
    if R:
        _region_starts(rows, slot, entry, nbrs, base, first, counts)
    rows.flags.writeable = False
    local.starts = (rows, first, counts, list(rows))
    return rows


@njit(cache=True, nogil=True)
def _region_index(regions):
    """The distinct regions ascending (uniq), each robot's index among them (slot), the robots
    by region (order: robots ``order[ptr[s]:ptr[s + 1]]`` have region ``uniq[s]``, in robot
    order), and each region's entry cell, -1 until :func:`_region_mark` finds it."""
    R = regions.shape[0]
    by = np.argsort(regions, kind="mergesort")  # stable: robots in order within a region
    n_u = 0
    for i in range(R):
        if i == 0 or regions[by[i]] != regions[by[i - 1]]:
            n_u += 1
    uniq = np.empty(n_u, dtype=np.int64)
    slot = np.empty(R, dtype=np.int64)
    ptr = np.zeros(n_u + 1, dtype=np.int64)
    s = -1
    for i in range(R):
        j = by[i]
        if i == 0 or regions[j] != regions[by[i - 1]]:
            s += 1
            uniq[s] = regions[j]
        slot[j] = s
        ptr[s + 1] += 1
    for s in range(n_u):
        ptr[s + 1] += ptr[s]
    order = np.empty(R, dtype=np.int64)
    for i in range(R):
        order[i] = by[i]
    return uniq, slot, order, ptr, np.full(n_u, -1, dtype=np.int64)


@njit(cache=True, nogil=True)
def _region_mark(labels, uniq, order, ptr, base, cols, n, flat, value, entry, dense):
    """Set ``flat[j * n + c] = value`` for every cell c other than the base labelled with robot
    j's region (robots ``order[ptr[s]:ptr[s + 1]]`` have region ``uniq[s]``, ascending and
    distinct). Setting (value True) also finds each region's entry cell, ``entry[s]`` (-1 on
    entry): its lowest cell of least squared distance to the base, as _start_cells_into scans
    for it. ``dense``: look the labels up in a table of their span (else a binary search)."""
    n_u = uniq.shape[0]
    lo, hi = uniq[0], uniq[n_u - 1]
    lut = np.full(hi - lo + 1 if dense else 0, -1, dtype=np.int64)
    if dense:
        for s in range(n_u):
            lut[uniq[s] - lo] = s
    best_d = np.zeros(n_u, dtype=np.int64)
    br, bc = base // cols, base % cols
    for c in range(labels.shape[0]):
        v = labels[c]
        if v < lo or v > hi or c == base:
            continue
        if dense:
            s = lut[v - lo]
        else:  # labels too spread out for a table: a binary search
            s = np.searchsorted(uniq, v)
            if uniq[s] != v:
                s = -1
        if s < 0:
            continue
        for idx in range(ptr[s], ptr[s + 1]):
            flat[order[idx] * n + c] = value
        if value:
            d = (c // cols - br) ** 2 + (c % cols - bc) ** 2
            if entry[s] < 0 or d < best_d[s]:
                entry[s] = c
                best_d[s] = d


@njit(cache=True, nogil=True)
def _region_starts(rows, slot, entry, nbrs, base, first, counts):
    """Each robot's start cells (:func:`start_cells` of its row ``rows[j]``): the region's
    neighbours of the base, ascending, else the region's entry cell ``entry[slot[j]]`` if it
    has one (found by :func:`_region_mark`, not by a scan of the row)."""
    for j in range(rows.shape[0]):
        n = _base_neighbours_into(nbrs, rows[j], base, first[j])
        if n == 0 and entry[slot[j]] >= 0:
            first[j, 0] = entry[slot[j]]
            n = 1
        counts[j] = n


def region_row_views(mask: np.ndarray) -> list | None:
    """The rows of the mask :func:`region_rows` made last on this thread, as one list of views
    kept with it (a batch recognises its requests' masks as these very objects), or None when
    ``mask`` is not that mask."""
    starts = getattr(_REGIONS, "starts", None)
    if starts is None or mask is not starts[0]:
        return None
    return starts[3]


def known_starts(mask: np.ndarray):
    """``(first, counts)`` of the mask :func:`region_rows` made last when ``mask`` is that very
    (read-only) array: row j's start cells are ``first[j, :counts[j]]``; else None."""
    starts = getattr(_REGIONS, "starts", None)
    if starts is None:
        return None
    rows, first, counts = starts[:3]
    if mask is not rows or mask.flags.writeable:
        return None
    return first, counts


@njit(cache=True, nogil=True)
def _reach_cells(allowed, first, counts, cols, T):
    """The cells, ascending, that a path of T cells of robot i can enter: those of its region
    (``allowed[i]``) within Chebyshev distance T - 1 of one of its start cells
    (``first[i, :counts[i]]``), over every robot. A beam search reads its cell tables there only."""
    R, n = allowed.shape
    rows = n // cols
    reach = max(T - 1, 0)
    mark = np.zeros(n, dtype=np.bool_)
    for i in range(R):
        if counts[i] == 0:
            continue
        r_lo, r_hi = rows, -1
        c_lo, c_hi = cols, -1
        for j in range(counts[i]):
            r, c = first[i, j] // cols, first[i, j] % cols
            r_lo, r_hi = min(r_lo, r), max(r_hi, r)
            c_lo, c_hi = min(c_lo, c), max(c_hi, c)
        for r in range(max(0, r_lo - reach), min(rows, r_hi + reach + 1)):
            for c in range(max(0, c_lo - reach), min(cols, c_hi + reach + 1)):
                if allowed[i, r * cols + c]:
                    mark[r * cols + c] = True
    n_mark = 0
    for c in range(n):
        n_mark += mark[c]
    out = np.empty(n_mark, dtype=np.int64)
    k = 0
    for c in range(n):
        if mark[c]:
            out[k] = c
            k += 1
    return out


# ---------------------------------------------------------------------------- beam search
@njit(cache=True, nogil=True)
def _step_arrays(W, T, max_cand):
    """Scratch of one beam step: the next beam's cells and hashes, the candidates' parent,
    cell, hash, score and sort key, and the indices of the kept ones."""
    return (np.empty((W, T), dtype=np.int64), np.empty(W, dtype=np.int64), np.empty(max_cand, dtype=np.int64),
            np.empty(max_cand, dtype=np.int64), np.empty(max_cand, dtype=np.int64), np.empty(max_cand),
            np.empty(max_cand), np.empty(W, dtype=np.int64))


@njit(cache=True, nogil=True)
def _can_step(beam, b, t, c, allowed, revisit):
    """Whether beam entry b (t cells long) may step into cell c: in the map, in the region,
    and, unless revisits are allowed, not on the path already."""
    if c < 0 or not allowed[c]:
        return False
    if not revisit:
        for j in range(t):
            if beam[b, j] == c:
                return False
    return True


@njit(cache=True, nogil=True)
def _advance(sel, n_new, t, c_parent, c_cell, c_score, beam, beam_hash, beam_score, nb_beam, nb_hash):
    """Make the kept candidates ``sel[:n_new]`` (hashes in ``nb_hash``) the beam: each is its
    parent's t cells plus its own cell."""
    for kept in range(n_new):
        j = sel[kept]
        par = c_parent[j]
        for qq in range(t):
            nb_beam[kept, qq] = beam[par, qq]
        nb_beam[kept, t] = c_cell[j]
    for b in range(n_new):
        for qq in range(t + 1):
            beam[b, qq] = nb_beam[b, qq]
        beam_hash[b] = nb_hash[b]
        beam_score[b] = c_score[sel[b]]


@njit(cache=True, nogil=True)
def _select(c_score, c_hash, n_c, tie_rel, noise_t, c_key, sel, sel_hash, W):
    """The candidates a beam step keeps: indices into ``sel[:n]`` and their hashes into
    ``sel_hash[:n]``; returns n (at most W).

    Ties: sorted best first, a candidate within ``tie_rel`` x (the step's largest |score|) of
    its group's leader joins the group; groups keep their order, and inside a group the
    planner's random keys ``noise_t`` decide. Relative, because long paths have gains of 1e-10
    nats where an absolute tolerance would merge real differences. A candidate whose cell set
    (hash) is already kept is dropped.
    """
    scale = 0.0
    for j in range(n_c):
        a = abs(c_score[j])
        if a > scale:
            scale = a
    tol = tie_rel * scale
    by_score = np.argsort(-c_score[:n_c])
    group = 0
    leader = c_score[by_score[0]]
    for jj in range(n_c):
        j = by_score[jj]
        if leader - c_score[j] > tol:
            group += 1
            leader = c_score[j]
        c_key[j] = group + noise_t[j % noise_t.shape[0]] * 0.5
    order = np.argsort(c_key[:n_c])
    n_new = 0
    for jj in range(n_c):
        j = order[jj]
        h = c_hash[j]
        dup = False
        for qq in range(n_new):
            if sel_hash[qq] == h:
                dup = True
                break
        if dup:
            continue
        sel[n_new] = j
        sel_hash[n_new] = h
        n_new += 1
        if n_new == W:
            break
    return n_new


_RANK_MAX = 128  # up to this many candidates, _by_score ranks them by counting (no branches)


@njit(cache=True, nogil=True)
def _by_score(c_score, live, n, order, vals):
    """``order[:n]``: the candidates ``live[:n]`` (n <= :data:`_RANK_MAX`) by score, highest
    first (equal scores in any order: the selection does not depend on it). Each one's place is
    the number of higher scores plus the equal ones before it: n^2 comparisons in loops the
    compiler vectorises, cheaper at these sizes than a sort whose comparisons the processor
    cannot predict. Returns False when a score is NaN."""
    for jj in range(n):
        v = c_score[live[jj]]
        if v != v:
            return False
        vals[jj] = v
    for a in range(n):
        v = vals[a]
        above = 0
        for b in range(n):
            above += vals[b] > v
        for b in range(a):
            above += vals[b] == v
        order[above] = live[a]
    return True


@njit(cache=True, nogil=True)
def _select_fast(c_score, c_hash, n_c, tie_rel, noise_t, c_key, sel, sel_hash, W, band=-1.0):
    """:func:`_select` with less sorting: the same kept candidates in the same order.

    _select sorts every candidate by key = group + noise / 2, i.e. by tie group (groups in
    score order), then by noise inside a group, and keeps the first W distinct hashes. Here the
    candidates are walked in score order one tie group at a time (a group is complete when
    the next score is more than the tolerance below its leader, so which candidates form a
    group depends only on the scores, as in _select), a group of two or more is ordered by its
    keys (the same numbers), duplicates are found in a small hash table, and it stops at the
    W-th kept candidate.

    ``band`` >= 0 guards scores that carry an error: every grouping decision it takes (a
    candidate within the tolerance of its group's leader, the first one past it) must clear the
    tolerance by more than ``band``, else it returns -1 and keeps nothing. When every score is
    within band / 4 of the one another kernel would compute, a result other than -1 is then
    the one that kernel's scores give (see _beam_kernel_inc). A negative band checks nothing.
    """
    live = np.empty(n_c, dtype=np.int64)
    for j in range(n_c):
        live[j] = j
    work = _select_scratch(n_c, W)
    return _select_live(c_score, c_hash, live, n_c, tie_rel, noise_t, c_key, sel, sel_hash, W, band, work, 1)


@njit(cache=True, nogil=True)
def _select_scratch(n_c, W):
    """Scratch of :func:`_select_live` for up to n_c candidates: their order and scores, a tie
    group, the kept hashes' table (kept index by slot, and the stamp that marks a slot filled,
    so one scratch serves every step without clearing) and the heap."""
    size = 16
    while size < 4 * W:
        size *= 2
    return (np.empty(n_c, dtype=np.int64), np.empty(n_c), np.empty(n_c, dtype=np.int64),
            np.empty(size, dtype=np.int64), np.zeros(size, dtype=np.int64), np.empty(n_c, dtype=np.int64))


@njit(cache=True, nogil=True)
def _sift_down(hp, n, i, c_score):
    """Restore the max-heap of candidate indices ``hp[:n]`` (by score) below position i."""
    j = hp[i]
    v = c_score[j]
    while True:
        child = 2 * i + 1
        if child >= n:
            break
        if child + 1 < n and c_score[hp[child + 1]] > c_score[hp[child]]:
            child += 1
        if not c_score[hp[child]] > v:
            break
        hp[i] = hp[child]
        i = child
    hp[i] = j


@njit(cache=True, nogil=True)
def _pop_until(hp, c_score, order, filled, n_c, upto):
    """Move the heap's best entries to ``order[filled:upto]`` (the heap holds the n_c - filled
    candidates not yet in ``order``); returns the new ``filled``."""
    while filled < upto and filled < n_c:
        order[filled] = hp[0]
        filled += 1
        n_heap = n_c - filled
        if n_heap > 0:
            hp[0] = hp[n_heap]
            _sift_down(hp, n_heap, 0, c_score)
    return filled


@njit(cache=True, nogil=True)
def _group_rest(hp, c_score, order, filled, n_c, leader, tol):
    """Move every candidate still on the heap that belongs to the tie group of ``leader`` (within
    ``tol`` below it) to ``order[filled:]``, in one pass over the heap instead of one sift-down
    each, and make a heap of the others again; returns the new ``filled``. The group's members
    are then ordered by their keys, so the order they are moved in does not matter."""
    n_heap = n_c - filled
    keep = 0
    for i in range(n_heap):
        j = hp[i]
        if leader - c_score[j] > tol:
            hp[keep] = j
            keep += 1
        else:
            order[filled] = j
            filled += 1
    for i in range(keep // 2 - 1, -1, -1):
        _sift_down(hp, keep, i, c_score)
    return filled


@njit(cache=True, nogil=True)
def _bucket_by_key(gbuf, n_g, c_key, group):
    """Reorder ``gbuf[:n_g]`` by bucket of key: the keys of one tie group are group + u / 2 with
    u uniform in [0, 1), so n_g equal buckets hold about one each, and the insertion sort that
    follows has almost nothing to move (numpy's sort of a few hundred keys cost more than the
    rest of the step's selection). Stable; only the buckets' order, the sort decides."""
    count = np.zeros(n_g + 1, dtype=np.int64)
    where = np.empty(n_g, dtype=np.int64)
    for jj in range(n_g):
        b = int((c_key[gbuf[jj]] - group) * (2.0 * n_g))
        b = min(max(b, 0), n_g - 1)
        where[jj] = b
        count[b + 1] += 1
    for b in range(n_g):
        count[b + 1] += count[b]
    sub = gbuf[:n_g].copy()
    for jj in range(n_g):
        b = where[jj]
        gbuf[count[b]] = sub[jj]
        count[b] += 1


@njit(cache=True, nogil=True)
def _select_live(c_score, c_hash, live, n_live, tie_rel, noise_t, c_key, sel, sel_hash, W, band, work, tag):
    """:func:`_select_fast` among the candidates ``live[:n_live]`` only: the others' scores are
    not read. It keeps what _select_fast over all of them keeps when every other candidate is
    certainly in a tie group after the last one kept (see :func:`_prune`). ``work``: a
    :func:`_select_scratch` for at least n_live candidates; ``tag``: a number this scratch has
    not been given before."""
    n_c = n_live
    scale = 0.0
    for jj in range(n_c):
        a = abs(c_score[live[jj]])
        if a > scale:
            scale = a
    tol = tie_rel * scale
    order, vals, gbuf, table, stamp, hp = work
    # the candidates in score order: ranked at once when few; else off a max-heap as the walk
    # reaches them (many ties, as on a map still at its prior, keep hundreds live, and the
    # walk stops after the W-th kept). A NaN score goes the heap's way, as it always did.
    if n_c <= _RANK_MAX and _by_score(c_score, live, n_c, order, vals):
        filled = n_c
    else:
        for jj in range(n_c):
            hp[jj] = live[jj]
        for i in range(n_c // 2 - 1, -1, -1):
            _sift_down(hp, n_c, i, c_score)
        filled = 0
    mask = table.shape[0] - 1
    n_noise = noise_t.shape[0]
    pos = 0
    n_new = 0
    group = 0
    while pos < n_c and n_new < W:
        if pos >= filled:
            filled = _pop_until(hp, c_score, order, filled, n_c, pos + 1)
        leader = c_score[order[pos]]
        n_g = 0
        while pos < n_c:
            if pos >= filled:
                if n_g >= 32:  # a large group off the heap: take the rest of it in one pass
                    filled = _group_rest(hp, c_score, order, filled, n_c, leader, tol)
                if pos >= filled:
                    filled = _pop_until(hp, c_score, order, filled, n_c, pos + 1)
            if leader - c_score[order[pos]] > tol:
                break
            if tol - (leader - c_score[order[pos]]) < band:
                return -1  # a member too near the edge of its group
            gbuf[n_g] = order[pos]
            n_g += 1
            pos += 1
        if pos < n_c and pos >= filled:
            filled = _pop_until(hp, c_score, order, filled, n_c, pos + 1)
        if pos < n_c and (leader - c_score[order[pos]]) - tol < band:
            return -1  # the first candidate past the group too near its edge
        for jj in range(n_g):
            j = gbuf[jj]
            c_key[j] = group + noise_t[j if j < n_noise else j % n_noise] * 0.5
        if n_g > 16:  # a large group (a map still at its prior ties hundreds): bucket its keys first
            _bucket_by_key(gbuf, n_g, c_key, group)
        for jj in range(1, n_g):  # insertion sort (after the buckets, moves within a bucket only)
            j = gbuf[jj]
            kj = c_key[j]
            ii = jj - 1
            while ii >= 0 and c_key[gbuf[ii]] > kj:
                gbuf[ii + 1] = gbuf[ii]
                ii -= 1
            gbuf[ii + 1] = j
        for jj in range(n_g):
            j = gbuf[jj]
            h = c_hash[j]
            slot = (h ^ (h >> 29)) & mask
            dup = False
            while stamp[slot] == tag:
                if sel_hash[table[slot]] == h:
                    dup = True
                    break
                slot = (slot + 1) & mask
            if dup:
                continue
            stamp[slot] = tag
            table[slot] = n_new
            sel[n_new] = j
            sel_hash[n_new] = h
            n_new += 1
            if n_new == W:
                break
        group += 1
    return n_new


@njit(cache=True, nogil=True)
def _keys_start(noise, stream):
    """The tie-break key source of a beam search: the drawn (T, N) block ``noise`` when
    ``stream`` is empty; else ``stream`` is the planner's PCG64 state (:func:`bapp.model.pcg.stream_state`)
    at the block's start, and ``noise`` one (1, N) row of scratch. Returns the running state
    (stream state at the current step's row, increment, the jump of N draws), or nothing."""
    if stream.shape[0] == 0:
        return np.empty(0, dtype=np.uint64)
    out = np.empty(8, dtype=np.uint64)
    out[0], out[1], out[2], out[3] = stream[0], stream[1], stream[2], stream[3]
    out[4], out[5], out[6], out[7] = pcg.jump(stream[2], stream[3], noise.shape[1])
    return out


@njit(cache=True, nogil=True)
def _keys_step(keys, noise, t, n_c):
    """Step t's tie-break keys, of which its n_c candidates read the first n_c: row t of the
    drawn block, or those n_c made from the stream (the doubles the block would hold there),
    the state then moved to row t + 1."""
    if keys.shape[0] == 0:
        return noise[t]
    row = noise[0]
    pcg.fill(keys[0], keys[1], keys[2], keys[3], n_c, row)
    keys[0], keys[1] = pcg.apply_jump(keys[0], keys[1], keys[4], keys[5], keys[6], keys[7])
    return row


_U = 2.0 ** -53  # unit roundoff of a double


@njit(cache=True, nogil=True)
def _score_error(S, s, s0, sc, n):
    """A bound on how far a series score ``s`` of an n-cell path (survival S, sums s0 of H(p^0)
    and sc of cterm) can be from the closed form :func:`bapp.information._finish_sa` computes.

    The closed form adds terms of at most S (t + 1), S (t + 1) and S (|s0| + |sc|) in magnitude
    (by (1 - x) |ln(1 - x)| <= x and p r + (1 - p) q = 1), with a few ulp each and n + 8 roundings
    in a row at most: 8 (n + 8) u times their sum bounds its rounding, with room to spare. The
    series leaves out at most SERIES_EPS of its value and rounds positive terms (100 u of it)."""
    return 8.0 * (n + 8) * _U * S * (2.0 * n + abs(s0) + abs(sc)) + (SERIES_EPS + 100.0 * _U) * abs(s)


_BRACKET_TERMS = 8  # the series' terms k = 1 .. 8 make a candidate's bracket (see _bracket)


@njit(cache=True, nogil=True)
def _bracket(S, x, lin, coef_a, ia, coef_b, ib, s0, sc, n, lo, hi, j):
    """``lo[j] <= closed form <= hi[j]`` for a candidate the series may score (x = S max(r, q)
    < 0.75): the series' first :data:`_BRACKET_TERMS` terms, S lin + sum_k S^k (coef_a[ia] +
    coef_b[ib])[k - 2] for k <= 8 (every term is >= 0, so a lower bound), the remainder bound of
    :func:`bapp.information._series_gain` from k = 9 on, and twice the error bound
    :func:`_score_error` between series and closed form. Eight terms: on fig3 missions (maps
    near their prior, x often near 1/2) two terms left three quarters of the candidates in
    reach of the beam; eight cost about half a series and rule out most of them."""
    a = S * lin
    Sk = S
    for m in range(_BRACKET_TERMS - 1):
        Sk *= S
        a += Sk * (coef_a[ia, m] + coef_b[ib, m])
    x3 = x * x * x
    x9 = x3 * x3 * x3
    tail = 1.001 * n * x9 / (72.0 * (1.0 - x))
    e = 2.0 * _score_error(S, abs(a) + tail, s0, sc, n)
    lo[j] = a - e
    hi[j] = a + tail + e


@njit(cache=True, nogil=True)
def _count_at_least(a, n, v):
    """How many of a[:n] are >= v (a branch-free loop)."""
    k = 0
    for i in range(n):
        k += a[i] >= v
    return k


@njit(cache=True, nogil=True)
def _floor_of_top(a, n, k):
    """A value theta with at least k of a[:n] >= theta, at most 1/4096 of their range below the
    k-th largest (k <= n, the values finite): bisection on the value, each step a count
    that the processor need not predict, instead of a selection whose every comparison it
    mispredicts half the time."""
    lo = a[0]
    hi = a[0]
    for i in range(1, n):
        if a[i] < lo:
            lo = a[i]
        if a[i] > hi:
            hi = a[i]
    if _count_at_least(a, n, hi) >= k:
        return hi
    for _ in range(12):  # count(a >= lo) >= k > count(a >= hi) throughout
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        if _count_at_least(a, n, mid) >= k:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def _repeats(c_hash, c_parent, n_c, shared, table, stamp, tag):
    """How many candidates of a step repeat the cell set (hash) of an earlier one, looking only
    at children of ``shared`` parents (no other candidate can repeat a set); ``table`` slots
    stamped with ``tag`` are filled."""
    mask = table.shape[0] - 1
    n = 0
    for j in range(n_c):
        if not shared[c_parent[j]]:
            continue
        h = c_hash[j]
        sl = (h ^ (h >> 29)) & mask
        while stamp[sl] == tag and table[sl] != h:
            sl = (sl + 1) & mask
        if stamp[sl] == tag:
            n += 1
        else:
            stamp[sl] = tag
            table[sl] = h
    return n


@njit(cache=True, nogil=True)
def _prune(c_lo, c_hi, n_c, W, tie_rel, live, dups):
    """The candidates of a step that may be kept, into ``live``; returns how many.

    With D candidates whose cell set (hash) repeats another's, at least W distinct cell sets
    have a lower bound at or above theta, a value at most the (W + D)-th largest lower bound,
    so the leader of the last tie group the selection keeps is at or above theta too (else
    those W would all sit in earlier groups and fill the beam first). A candidate whose upper
    bound is more than the tie tolerance below theta is then in a later group than every kept
    one: no score of it is needed, and the selection over the rest keeps what it would keep
    over all (:func:`_select_live`). The tolerance is taken from the largest upper bound, which
    is at least the step's largest score.

    ``dups`` is at least D (see :func:`_beam_inc`)."""
    k = W + dups
    if k >= n_c:
        for j in range(n_c):
            live[j] = j
        return n_c
    top = 0.0
    odd = 0
    for j in range(n_c):
        odd += not (math.isfinite(c_lo[j]) and not math.isnan(c_hi[j]))
        top = max(top, c_hi[j])
    if odd > 0:  # a bound that is not a number: nothing to go by
        for j in range(n_c):
            live[j] = j
        return n_c
    theta = _floor_of_top(c_lo, n_c, k)
    cut = (theta - tie_rel * top * (1.0 + 1e-12)) - 1e-15 * abs(theta)
    n = 0
    for j in range(n_c):  # without a branch: write j, keep it when it may be kept
        live[n] = j
        n += not c_hi[j] < cut
    return n


@njit(cache=True, nogil=True)
def _rescore(beam, t, n_c, c_parent, c_cell, st, log_s1, ent_p0, cterm, p, r, q, c_score, buf):
    """The closed form of every candidate of step t >= 1 (parent beam entry, cell), from the
    parents' running sums: the scores the reference kernel gives them, bit for bit."""
    for j in range(n_c):
        b = c_parent[j]
        c = c_cell[j]
        for k in range(t):
            buf[k] = beam[b, k]
        buf[t] = c
        l_s = st[b, 0] + log_s1[c]
        if l_s == -math.inf or l_s == 0.0:
            c_score[j] = 0.0
        else:
            c_score[j] = _finish_sa(buf, t + 1, l_s, st[b, 1] + ent_p0[c], st[b, 2] + cterm[c], p, r, q)


@njit(cache=True, nogil=True)
def _beam_kernel_inc(T, W, tie_rel, first, nbrs, allowed, noise, stream, hkeys, p, log_path, log_s1, ent_p0, r, q,
                     cterm, counts, prune=True):
    """:func:`_beam_kernel` for self-avoiding Shannon-form objectives, each candidate scored from
    its parent's running state (log S, the sums of H(p^0) and cterm, max(r, q) and the series
    coefficients of bapp.information._series_gain); a candidate the series cannot score to
    SERIES_EPS gets the closed form over its path, as in the reference kernel. The returned
    score is the closed form of the best path from the same running sums as the reference's.

    With ``prune``, a step that makes more candidates than the beam keeps brackets each one
    first (:func:`_bracket`) and computes the series only for those :func:`_prune` cannot rule
    out: the same selection, with the series of about a quarter of the candidates on the bench's
    TID plan. ``counts``
    (four entries, see :data:`RESCORED`) gathers the diagnostics."""
    scratch = _inc_scratch(p.shape[0], T, W, nbrs.shape[1], first.shape[0])
    return _beam_inc(T, W, tie_rel, first, nbrs, allowed, noise, stream, hkeys, p, log_path, log_s1, ent_p0, r, q,
                     cterm, counts, scratch, prune)


@njit(cache=True, nogil=True)
def _inc_scratch(n_cells, T, W, K, n_first):
    """The scratch of :func:`_beam_inc` for searches of up to n_first start cells.

    Per cell: each cell's series row slot (-1: none), the path marks (tags below the counter
    never match again), the running tag counter, and the rows (coefficients, max(r, q), s_c and
    the cell of each). A search leaves the slots and marks as it found them, so one scratch
    serves every search of a batch without an O(cells) reset each (a 500-robot round on a
    large map: 3,500 searches of a 36,000-cell window). Then the per-search arrays
    (:func:`_beam_work`), made once: the 30-odd arrays a search used to allocate were half of
    such a round's kernel time, and their allocations did not shorten on two threads (measured)."""
    cap = min(n_cells, W * K * T + n_first)
    return (np.full(n_cells, -1, dtype=np.int32), np.full(n_cells, -1, dtype=np.int64), np.zeros(1, dtype=np.int64),
            np.empty((cap, SERIES_TERMS)), np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int64),
            _beam_work(T, W, K, n_first))


@njit(cache=True, nogil=True)
def _beam_work(T, W, K, n_first):
    """The arrays one beam search of :func:`_beam_inc` works in, for up to n_first start cells:
    the beam and the next one (cells, hashes, running state, series coefficients), the
    candidates (_step_arrays, the two-pass brackets, _select_scratch), and the tables of the
    parents' and children's cell sets. A search sets every value it reads; the stamped tables,
    c_wait and shared, which it reads before it sets them, it clears first."""
    M = SERIES_TERMS
    max_cand = max(W * K, n_first)
    size_set = 16
    while size_set < 2 * W:
        size_set *= 2
    size_child = 16
    while size_child < 2 * max_cand:
        size_child *= 2
    nb_beam, nb_hash, c_parent, c_cell, c_hash, c_score, c_key, sel = _step_arrays(W, T, max_cand)
    return (np.empty((W, T), dtype=np.int64), np.empty(W, dtype=np.int64), nb_beam, nb_hash, c_parent, c_cell,
            c_hash, c_score, c_key, sel, np.empty((W, 4)), np.empty((W, M)), np.empty((W, 4)), np.empty((W, M)),
            np.empty(1, dtype=np.int64), np.empty(T, dtype=np.int64), np.empty(max_cand), np.empty(max_cand),
            np.zeros(max_cand, dtype=np.bool_), np.empty(max_cand), np.empty(max_cand),
            np.empty(max_cand, dtype=np.int64), _select_scratch(max_cand, W), np.empty(size_set, dtype=np.int64),
            np.empty(size_set, dtype=np.int64), np.zeros(size_set, dtype=np.int64), np.zeros(W, dtype=np.bool_),
            np.empty(size_child, dtype=np.int64), np.zeros(size_child, dtype=np.int64))


@njit(cache=True, nogil=True)
def _beam_inc(T, W, tie_rel, first, nbrs, allowed, noise, stream, hkeys, p, log_path, log_s1, ent_p0, r, q,
              cterm, counts, scratch, prune):
    """:func:`_beam_kernel_inc` in the caller's scratch (:func:`_inc_scratch`, made for at
    least ``first.shape[0]`` start cells and these T and W); ``prune``: as :data:`PRUNE`."""
    if counts.shape[0] < 4:  # the kernel writes four counters (numba does not check bounds)
        raise ValueError("counts must hold 4 entries (see bapp.model.search.RESCORED)")
    M = SERIES_TERMS
    K = nbrs.shape[1]
    # series rows of the cells met, filled on first use (slot -1: not yet); no more cells can be
    # met than candidates are made. s_cell: s_c = exp(ln s_c) of each row's cell
    slot, on_path, tag_box, rows, rhos, s_cell, row_cell, work = scratch
    (beam, beam_hash, nb_beam, nb_hash, c_parent, c_cell, c_hash, c_score, c_key, sel,
     st, coef, nst, ncoef, buf, buf_path, c_lo, c_hi, c_wait, c_S, c_rho, live, sel_work,
     set_hash, set_first, set_stamp, shared, child_hash, child_stamp) = work
    # st, nst: the running state per beam entry, and the next beam's (log S, sum H(p^0), sum
    # cterm, max(r, q)); coef, ncoef: their series coefficients. Two-pass scoring (_bracket,
    # _prune): each candidate's bracket, whether its series is still to come (with its S and
    # max(r, q) for it), the candidates that may be kept, and a table of the parents' cell sets
    # (a slot stamped with the step is filled): the stamps and flags start cleared
    c_wait[:] = False
    set_stamp[:] = 0
    shared[:] = False
    child_stamp[:] = 0
    sel_work[4][:] = 0
    n_rows = 0
    tag = tag_box[0]
    set_mask = set_hash.shape[0] - 1
    keys = _keys_start(noise, stream)
    n_beam = 0
    length = 0
    next_try = 0  # the first step that may score in two passes again (the order of work only)
    for t in range(T):
        n_c = 0
        err = 0.0  # the largest error bound of a series score of this step (closed forms: 0)
        defer = False
        if t == 0:
            for j in range(first.shape[0]):
                c = first[j]
                buf[0] = c
                c_parent[n_c] = -1
                c_cell[n_c] = c
                c_hash[n_c] = hkeys[0, c] + hkeys[1, c]
                c_score[n_c] = _finish_sa(buf, 1, log_path + log_s1[c], ent_p0[c], cterm[c], p, r, q)
                n_c += 1
        else:
            # more candidates than the beam keeps can be made: score them in two passes, a
            # cheap bracket of each first, the series only for those that may be kept
            defer = prune and n_beam * K > W and t >= next_try
            # two candidates have the same cell set only when they add the same cell to parents
            # with the same cells: the parents' sets go into a table (a slot stamped with the
            # step is filled, so it is never cleared), and only the children of parents that
            # share a set are looked at for repeats (_repeats)
            shares = 0
            for b in range(n_beam):
                last = beam[b, t - 1]
                h = beam_hash[b] - hkeys[1, last]  # the parent's cell set
                if defer:
                    shared[b] = False
                    sl = (h ^ (h >> 29)) & set_mask
                    while set_stamp[sl] == t and set_hash[sl] != h:
                        sl = (sl + 1) & set_mask
                    if set_stamp[sl] == t:
                        shared[b] = True
                        shared[set_first[sl]] = True
                        shares += 1
                    else:
                        set_stamp[sl] = t
                        set_hash[sl] = h
                        set_first[sl] = b
                ls_b = st[b, 0]
                rho_b = st[b, 3]
                S_b = math.exp(ls_b)
                tag += 1  # the parent's cells, marked: a revisit is one look-up, not a scan of the path
                for j in range(t):
                    on_path[beam[b, j]] = tag
                s0_b = st[b, 1]
                sc_b = st[b, 2]
                for k in range(K):
                    c = nbrs[last, k]
                    if c < 0 or not allowed[c] or on_path[c] == tag:
                        continue
                    sl = slot[c]
                    if sl < 0:
                        rhos[n_rows] = _series_row(p[c], r[c], q[c], rows[n_rows])
                        s_cell[n_rows] = math.exp(log_s1[c])
                        row_cell[n_rows] = c
                        slot[c] = n_rows
                        sl = n_rows
                        n_rows += 1
                    l_s = ls_b + log_s1[c]
                    s0 = s0_b + ent_p0[c]
                    sc = sc_b + cterm[c]
                    wait = False
                    if l_s == -math.inf or l_s == 0.0:
                        s = 0.0  # as the closed form: a certain failure or return tells nothing
                    else:
                        rho = rhos[sl]
                        if rho_b > rho:
                            rho = rho_b
                        # S of the candidate as S_parent s_c: within 2 ulp of exp(log S), and
                        # one product instead of an exp (the closed form below takes exp(log S))
                        S_c = S_b * s_cell[sl]
                        x = S_c * rho
                        if defer and x < 0.75:  # the series may score it: bracket it for now
                            c_S[n_c] = S_c
                            c_rho[n_c] = rho
                            _bracket(S_c, x, -(s0 + sc), coef, b, rows, sl, s0, sc, t + 1, c_lo, c_hi, n_c)
                            wait = True
                            s = math.nan
                        else:
                            s = _series_gain(S_c, -(s0 + sc), coef, b, rows, sl, t + 1, rho)
                            if s < 0.0:  # the series cannot vouch for this one: the closed form
                                beam[b, t] = c
                                s = _finish_sa(beam[b], t + 1, l_s, s0, sc, p, r, q)
                            else:
                                e = _score_error(S_c, s, s0, sc, t + 1)
                                if e > err:
                                    err = e
                    if defer:
                        c_wait[n_c] = wait
                        if not wait:  # the closed form (x >= 0.75: no series)
                            c_lo[n_c] = s
                            c_hi[n_c] = s
                    c_parent[n_c] = b
                    c_cell[n_c] = c
                    c_hash[n_c] = h + hkeys[0, c] + hkeys[1, c]
                    c_score[n_c] = s
                    n_c += 1
        if n_c == 0:
            break
        n_live = n_c
        if defer:
            dups = 0
            if shares > 0:
                dups = _repeats(c_hash, c_parent, n_c, shared, child_hash, child_stamp, t)
            n_live = _prune(c_lo, c_hi, n_c, W, tie_rel, live, dups)
            if 4 * n_live > 3 * n_c:  # it ruled out less than a quarter: score the next steps at once
                next_try = t + 4
            for jj in range(n_live):  # the series for the candidates that may be kept
                j = live[jj]
                if not c_wait[j]:
                    continue
                b = c_parent[j]
                c = c_cell[j]
                sl = slot[c]
                s0 = st[b, 1] + ent_p0[c]
                sc = st[b, 2] + cterm[c]
                S_c = c_S[j]
                s = _series_gain(S_c, -(s0 + sc), coef, b, rows, sl, t + 1, c_rho[j])
                if s < 0.0:
                    for qq in range(t):
                        buf_path[qq] = beam[b, qq]
                    buf_path[t] = c
                    s = _finish_sa(buf_path, t + 1, st[b, 0] + log_s1[c], s0, sc, p, r, q)
                else:
                    e = _score_error(S_c, s, s0, sc, t + 1)
                    if e > err:
                        err = e
                c_score[j] = s
        else:
            for j in range(n_c):
                live[j] = j
        noise_t = _keys_step(keys, noise, t, n_c)
        n_new = _select_live(c_score, c_hash, live, n_live, tie_rel, noise_t, c_key, sel, nb_hash, W, 4.0 * err,
                             sel_work, t + 1)
        counts[0] += 1
        counts[2] += n_c
        counts[3] += n_live
        if n_new < 0:
            counts[1] += 1
            counts[3] += n_c - n_live
            # a grouping decision is closer to the tie tolerance than the series can vouch for:
            # this step's candidates get the closed form, the reference kernel's own scores
            _rescore(beam, t, n_c, c_parent, c_cell, st, log_s1, ent_p0, cterm, p, r, q, c_score, buf_path)
            n_new = _select_fast(c_score, c_hash, n_c, tie_rel, noise_t, c_key, sel, nb_hash, W)
        # the kept candidates' state: their parent's plus their cell's
        for kept in range(n_new):
            j = sel[kept]
            c = c_cell[j]
            sl = slot[c]
            if sl < 0:  # a first cell (t = 0) has no row yet
                rhos[n_rows] = _series_row(p[c], r[c], q[c], rows[n_rows])
                s_cell[n_rows] = math.exp(log_s1[c])
                row_cell[n_rows] = c
                slot[c] = n_rows
                sl = n_rows
                n_rows += 1
            par = c_parent[j]
            if par < 0:
                nst[kept, 0] = log_path + log_s1[c]
                nst[kept, 1] = ent_p0[c]
                nst[kept, 2] = cterm[c]
                nst[kept, 3] = rhos[sl]
                for m in range(M):
                    ncoef[kept, m] = rows[sl, m]
            else:
                nst[kept, 0] = st[par, 0] + log_s1[c]
                nst[kept, 1] = st[par, 1] + ent_p0[c]
                nst[kept, 2] = st[par, 2] + cterm[c]
                nst[kept, 3] = max(st[par, 3], rhos[sl])
                for m in range(M):
                    ncoef[kept, m] = coef[par, m] + rows[sl, m]
        for kept in range(n_new):  # the next beam's cells and hashes (_advance without copying back)
            j = sel[kept]
            par = c_parent[j]
            for qq in range(t):
                nb_beam[kept, qq] = beam[par, qq]
            nb_beam[kept, t] = c_cell[j]
        # the next beam's arrays become the beam's, and the old ones the next scratch
        beam, nb_beam = nb_beam, beam
        beam_hash, nb_hash = nb_hash, beam_hash
        st, nst = nst, st
        coef, ncoef = ncoef, coef
        n_beam = n_new
        length = t + 1
    for i in range(n_rows):  # the scratch as it was found
        slot[row_cell[i]] = -1
    tag_box[0] = tag
    if n_beam == 0:
        return np.empty(0, dtype=np.int64), 0.0
    # the beam is sorted best first; its score as the reference kernel computes it
    best = beam[0, :length].copy()
    return best, _finish_sa(best, length, st[0, 0], st[0, 1], st[0, 2], p, r, q)


@njit(cache=True, nogil=True)
def _beam_kernel(T, W, revisit, tie_rel, closed_form, first, nbrs, allowed, noise, stream, hkeys,
                 p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm, code, alpha, beta):
    n_cells = p.shape[0]
    K = nbrs.shape[1]
    max_cand = max(W * K, first.shape[0])
    beam = np.empty((W, T), dtype=np.int64)
    beam_hash = np.empty(W, dtype=np.int64)
    beam_score = np.empty(W)
    # running sums of the self-avoiding Shannon closed form, per beam entry and candidate
    fast = closed_form and code == 0 and not revisit
    beam_sums = np.zeros((W, 3))
    c_sums = np.zeros((max(W * K, first.shape[0]), 3))
    nb_beam, nb_hash, c_parent, c_cell, c_hash, c_score, c_key, sel = _step_arrays(W, T, max_cand)
    buf = np.empty(T, dtype=np.int64)
    # scratch over cells for the general formula only: the closed form needs none
    n_scratch = 1 if fast else n_cells
    stamp = np.full(n_scratch, -1, dtype=np.int64)
    count = np.zeros(n_scratch, dtype=np.int64)
    distinct = np.empty(T, dtype=np.int64)
    keys = _keys_start(noise, stream)
    tag = 0
    n_beam = 0
    length = 0
    for t in range(T):
        n_c = 0
        if t == 0:
            for j in range(first.shape[0]):
                c = first[j]
                buf[0] = c
                if fast:
                    # log S starts from the failure model's factor on the whole path (0 for per_step)
                    l_s = log_path + log_s1[c]
                    c_sums[n_c, 0] = l_s
                    c_sums[n_c, 1] = ent_p0[c]
                    c_sums[n_c, 2] = cterm[c]
                    s = _finish_sa(buf, 1, l_s, ent_p0[c], cterm[c], p, r, q)
                else:
                    s = _score_path(buf, 1, p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm,
                                    code, alpha, beta, stamp, count, distinct, tag, closed_form)
                    tag += 1
                c_parent[n_c] = -1
                c_cell[n_c] = c
                c_hash[n_c] = hkeys[0, c] + hkeys[1, c]
                c_score[n_c] = s
                n_c += 1
        else:
            for b in range(n_beam):
                last = beam[b, t - 1]
                for k in range(K):
                    c = nbrs[last, k]
                    if not _can_step(beam, b, t, c, allowed, revisit):
                        continue
                    for j in range(t):
                        buf[j] = beam[b, j]
                    buf[t] = c
                    if fast:
                        l_s = beam_sums[b, 0] + log_s1[c]
                        s0 = beam_sums[b, 1] + ent_p0[c]
                        sc = beam_sums[b, 2] + cterm[c]
                        c_sums[n_c, 0] = l_s
                        c_sums[n_c, 1] = s0
                        c_sums[n_c, 2] = sc
                        s = _finish_sa(buf, t + 1, l_s, s0, sc, p, r, q)
                    else:
                        s = _score_path(buf, t + 1, p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm,
                                        code, alpha, beta, stamp, count, distinct, tag, closed_form)
                        tag += 1
                    c_parent[n_c] = b
                    c_cell[n_c] = c
                    c_hash[n_c] = beam_hash[b] - hkeys[1, last] + hkeys[0, c] + hkeys[1, c]
                    c_score[n_c] = s
                    n_c += 1
        if n_c == 0:
            break
        n_new = _select(c_score, c_hash, n_c, tie_rel, _keys_step(keys, noise, t, n_c), c_key, sel, nb_hash, W)
        _advance(sel, n_new, t, c_parent, c_cell, c_score, beam, beam_hash, beam_score, nb_beam, nb_hash)
        for kept in range(n_new):
            for q3 in range(3):
                beam_sums[kept, q3] = c_sums[sel[kept], q3]
        n_beam = n_new
        length = t + 1
    if n_beam == 0:
        return np.empty(0, dtype=np.int64), 0.0
    # the beam is sorted best first
    return beam[0, :length].copy(), beam_score[0]


@njit(cache=True, nogil=True)
def _base_neighbours_into(nbrs, allowed, base, out):
    """The region's neighbours of the base, ascending, written to ``out``; returns how many."""
    n = 0
    for k in range(nbrs.shape[1]):
        c = nbrs[base, k]
        if c >= 0 and c != base and allowed[c]:
            j = n  # insertion: ascending, as np.sort
            while j > 0 and out[j - 1] > c:
                out[j] = out[j - 1]
                j -= 1
            out[j] = c
            n += 1
    return n


@njit(cache=True, nogil=True)
def _start_cells_into(nbrs, allowed, base, cols, out):
    """:func:`start_cells` of one region written to ``out``; returns how many."""
    n = _base_neighbours_into(nbrs, allowed, base, out)
    if n > 0:
        return n
    br, bc = base // cols, base % cols
    best, best_d = -1, 0
    for c in range(allowed.shape[0]):  # the entry cell: nearest the base, lowest index on ties
        if allowed[c]:
            d = (c // cols - br) ** 2 + (c % cols - bc) ** 2
            if best < 0 or d < best_d:
                best, best_d = c, d
    if best < 0:
        return 0
    out[0] = best
    return 1


@njit(cache=True, nogil=True)
def _sweep_batch(T, W, tie_rel, nbrs, hkeys, allowed, base, cols, tabs, log_paths, own_tab, sh_tab, stream, offsets,
                 paths, lengths, own, gain, counts, prune=True, starts=None, n_starts=None):
    """Every alpha's beam search of robots i = 0 .. R - 1 of a round (one region ``allowed[i]``
    each) and the Shannon gain of each path: what :meth:`bapp.model.planners.SweepPlanner.plan`
    does for one robot, in one call that holds no lock.

    Tables by index into ``tabs`` (G, 6, cells: p, log_s1, ent_p0, r, q, cterm) and
    ``log_paths`` (G,): search k of robot i under ``own_tab[i, k]``, its gain under
    ``sh_tab[i]``. Robot i's searches take their tie-break keys from the stream ``stream``
    (:func:`bapp.model.pcg.stream_state`) from draw ``offsets[i]`` on, one (T, N) block each in
    order, as its own planner would draw them (none for an empty region). Writes path k of
    robot i to ``paths[i, k, :lengths[i, k]]``, its own score to ``own[i, k]`` and its gain to
    ``gain[i, k]`` (0 for an empty path): the numbers beam_search and shannon_gain return.
    ``starts``, ``n_starts``: robot i's start cells ``starts[i, :n_starts[i]]`` when known
    (:func:`known_starts`); else the kernel finds them in ``allowed[i]``."""
    R, A = own_tab.shape
    K = nbrs.shape[1]
    first_buf = np.empty(K, dtype=np.int64)
    scratch = _inc_scratch(tabs.shape[2], T, W, K, K)  # at most K start cells
    noise_buf = np.empty((1, max(W * K, K)))  # a search's row of tie-break keys
    for i in range(R):
        if n_starts is None:
            nf = _start_cells_into(nbrs, allowed[i], base, cols, first_buf)
        else:
            nf = n_starts[i]
            for j in range(nf):
                first_buf[j] = starts[i, j]
        if nf == 0:
            for k in range(A):
                lengths[i, k] = 0
                own[i, k] = 0.0
                gain[i, k] = 0.0
            continue
        first = first_buf[:nf]
        n_keys = max(W * K, nf)  # W K: a region has at most K start cells
        noise = noise_buf
        g0 = sh_tab[i]
        for k in range(A):
            st = pcg.advanced(stream, offsets[i] + k * T * n_keys)
            g = own_tab[i, k]
            path, s = _beam_inc(T, W, tie_rel, first, nbrs, allowed[i], noise, st, hkeys, tabs[g, 0], log_paths[g],
                                tabs[g, 1], tabs[g, 2], tabs[g, 3], tabs[g, 4], tabs[g, 5], counts, scratch, prune)
            n = path.shape[0]
            lengths[i, k] = n
            for j in range(n):
                paths[i, k, j] = path[j]
            own[i, k] = s
            if n == 0:
                gain[i, k] = 0.0
            else:
                gain[i, k] = _closed_form(path, n, log_paths[g0], tabs[g0, 1], tabs[g0, 2], tabs[g0, 5], tabs[g0, 0],
                                          tabs[g0, 3], tabs[g0, 4])


@njit(cache=True, nogil=True)
def _choose(scores, one, tie_rel, best, decisive):
    """The alpha sweep's choice for every robot of a batch, as SweepPlanner's loop over
    :func:`bapp.model.planners._beats` makes it: ``best[i]`` is the first candidate k whose score
    ``scores[i, k]`` beats the best so far by more than the relative tie tolerance, and
    ``decisive[i]`` whether it beats candidate ``one`` (the alpha = 1 path) that way."""
    R, A = scores.shape
    for i in range(R):
        b = 0
        bs = scores[i, 0]
        for k in range(1, A):
            s = scores[i, k]
            if s - bs > tie_rel * max(abs(s), abs(bs)):
                b = k
                bs = s
        best[i] = b
        sh = scores[i, one]
        decisive[i] = bs - sh > tie_rel * max(abs(bs), abs(sh))


_NO_STREAM = np.empty(0, dtype=np.uint64)


def beam_setup(grid: Grid, allowed: np.ndarray, base: int, T: int, beam_width: int, rng: np.random.Generator,
               first: np.ndarray | None = None, lazy: bool = False):
    """What every beam search starts from: ``(first cells, neighbour table, tie-break keys,
    stream)``, or None when the region is empty. ``first``: the :func:`start_cells` of
    (grid, allowed, base) when the caller has them (a sweep planner searches the same region
    once per alpha).

    The keys are one (T, N) block of ``rng.random`` draws, N = max(W K, start cells), the same
    for any objective, so two beam searches of one planner consume its stream alike. With
    ``lazy`` and a PCG64 generator they are not drawn: ``stream`` is the generator's state at
    the block's start (:mod:`bapp.model.pcg`), the keys are a (1, N) scratch row the kernel fills
    with the doubles the block would hold, and ``rng`` is advanced past the block here.
    Otherwise ``stream`` is empty and the keys are the block."""
    if T < 1:
        raise ValueError(f"path_length must be >= 1; got {T}")
    if beam_width < 1:
        raise ValueError(f"beam_width must be >= 1; got {beam_width}")
    if first is None:
        first = start_cells(grid, allowed, base)
    if first.size == 0:
        return None
    nbrs = grid.neighbours
    n_keys = max(beam_width * nbrs.shape[1], first.size)
    stream = pcg.stream_state(rng) if lazy else None
    if stream is None:
        return first, nbrs, rng.random((T, n_keys)), _NO_STREAM
    rng.bit_generator.advance(T * n_keys)
    return first, nbrs, np.empty((1, n_keys)), stream


def beam_search(grid: Grid, tables: CellTables, base: int, allowed: np.ndarray, T: int, beam_width: int,
                rng: np.random.Generator, allow_revisit: bool = False, first: np.ndarray | None = None):
    """Best path (flat cells, length <= T) under the objective of `tables`, and its score.

    `allowed` is the flat mask from :func:`allowed_cells`. Returns ``(cells, score)``; the path
    is shorter than T only when the region holds no feasible path of length T, and empty
    when the region is empty. ``first``: as in :func:`beam_setup`. The tie-break keys are made
    in the kernel from the generator's stream when it is a PCG64 (:mod:`bapp.model.pcg`): the same
    keys and the same stream afterwards as drawing them, without the draws no step reads.
    """
    setup = beam_setup(grid, allowed, base, T, beam_width, rng, first, lazy=LAZY_KEYS[0])
    if setup is None:
        return np.empty(0, dtype=np.int64), 0.0
    first, nbrs, noise, stream = setup
    hkeys = _hash_keys(grid)
    t = tables
    if INCREMENTAL[0] and CLOSED_FORM[0] and t.ent_code == 0 and not allow_revisit:
        path, score = _beam_kernel_inc(int(T), int(beam_width), TIE_REL, first, nbrs, allowed, noise, stream, hkeys,
                                       t.p, t.log_path, t.log_s1, t.ent_p0, t.r, t.q, t.cterm, RESCORED, PRUNE[0])
        return path, float(score)
    path, score = _beam_kernel(int(T), int(beam_width), bool(allow_revisit), TIE_REL, CLOSED_FORM[0],
                               first, nbrs, allowed, noise, stream, hkeys,
                               t.p, t.log1m_lam, t.log1m_gamma, t.log_path, t.log_s1, t.ent_p, t.ent_p0,
                               t.r, t.q, t.cterm, t.ent_code, t.alpha, t.beta)
    return path, float(score)


_KEY_CACHE: dict = {}


def _map_keys(n_cells):
    """The two hash keys of every cell of an n_cells map (drawn once per map size)."""
    if n_cells <= _HASH_KEYS.shape[1]:
        return _HASH_KEYS[:, :n_cells]
    keys = _KEY_CACHE.get(n_cells)
    if keys is None:
        keys = np.random.default_rng(0x5EED_BA99).integers(1, 2**63 - 1, size=(2, n_cells), dtype=np.int64)
        if len(_KEY_CACHE) >= 2:
            _KEY_CACHE.clear()
        _KEY_CACHE[n_cells] = keys
    return keys


_WINDOW_KEYS: dict = {}


def _hash_keys(grid: Grid):
    """Hash keys of the grid's cells: those of the map cells a window covers."""
    if grid.full is None:
        return _map_keys(grid.n_cells)
    key = (grid.rows, grid.cols, grid.origin, grid.full)
    keys = _WINDOW_KEYS.get(key)
    if keys is None:
        (r0, c0), (full_rows, full_cols) = grid.origin, grid.full
        idx = ((r0 + np.arange(grid.rows))[:, None] * full_cols + (c0 + np.arange(grid.cols))[None, :]).ravel()
        keys = np.ascontiguousarray(_map_keys(full_rows * full_cols)[:, idx])
        if len(_WINDOW_KEYS) >= 4:
            _WINDOW_KEYS.clear()
        _WINDOW_KEYS[key] = keys
    return keys


# ---------------------------------------------------------------------------- random walk
#: walks started before the random baseline gives up on reaching T steps (SPEC section 6)
WALK_TRIES = 100


def random_walk(grid: Grid, base: int, allowed: np.ndarray, T: int, rng: np.random.Generator,
                allow_revisit: bool = False, tries: int = WALK_TRIES) -> np.ndarray:
    """A random walk of T cells: each step picks uniformly among the feasible moves.

    Self-avoiding unless ``allow_revisit``. A walk trapped before T steps is started again
    from a new first cell, up to ``tries`` walks; then the longest of them (the first, among
    equals) is returned, so the baseline is not handed shorter, safer paths by its traps.
    """
    if T < 1:
        raise ValueError(f"path_length must be >= 1; got {T}")
    first = start_cells(grid, allowed, base)
    if first.size == 0:
        return np.empty(0, dtype=np.int64)
    nbrs = grid.neighbours
    best: list[int] = []
    for _ in range(max(1, tries)):
        path = [int(first[rng.integers(first.size)])]
        visited = {path[0]}
        while len(path) < T:
            nb = nbrs[path[-1]]
            nb = nb[nb >= 0]
            ok = [int(c) for c in nb if allowed[c] and (allow_revisit or c not in visited)]
            if not ok:
                break
            c = ok[int(rng.integers(len(ok)))]
            path.append(c)
            visited.add(c)
        if len(path) > len(best):
            best = path
        if len(best) == T:
            break
    return np.asarray(best, dtype=np.int64)
