"""The grid, the regions a robot may enter, and where its paths start.

:class:`Grid` (its neighbour table, cached per shape), :func:`start_cells` and
:func:`allowed_cells` of one region, and the one-pass region masks of a team round
(:func:`region_rows` and its numba kernels, the start cells they find on the way), with the cells
a path of T steps can reach from them (:func:`_reach_cells`), which bound the tables a round's
batch computes. The two start-cell kernels at the end are :func:`start_cells` for the compiled
batch, which cannot call Python.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from numba import njit

from bapp._scratch import ZeroedMask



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
