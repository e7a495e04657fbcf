"""Scores of a belief map kept up to date from the cells that changed (docs/model.md §9 and §12).

Every round a mission reports the normalised entropy, the Brier score and the log loss of the
whole map, although a round changes only the cells its paths visited. Recomputing them costs
three passes of logarithms over the map (about 40 ms a round at 1000x1000); here each score
is a sum of per-cell terms, the terms are kept in an array, and a round recomputes only the
terms of its changed cells and the partial sums above them.

The sums are bit-for-bit those of ``numpy.sum`` on the whole term array: :class:`PairwiseSum`
keeps the tree of partial sums of numpy's pairwise summation (blocks of at most 128 values
summed with eight accumulators, larger ranges split in two halves rounded down to a multiple
of 8, as numpy's ``pairwise_sum`` does), so updating one block and its ancestors gives the
very number a fresh ``numpy.sum`` (and ``numpy.mean``, which divides that sum) would.
numpy documents pairwise summation but not its block layout, so a test compares the two on
every map shape it runs (tests/model/test_scores.py): if a numpy release changed the layout,
that test, not the results, would show it.

Core library: numpy and numba only, no I/O.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from bapp.entropy import shannon

_BLOCK = 128  # numpy's PW_BLOCKSIZE: ranges of at most this many values are summed directly
_CLIP = 1e-12  # the log loss clips beliefs to [1e-12, 1 - 1e-12] (docs/model.md §12)


@njit(cache=True, nogil=True)
def _block_sum(a, lo, n):
    """numpy's pairwise_sum on a[lo:lo+n] for n <= 128: eight accumulators, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    stop = n - (n % 8)
    while i < stop:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@lru_cache(maxsize=8)
def _layout(n: int):
    """The tree of numpy's pairwise summation of n values, nodes in post-order (children first).

    Returns (lo, size, left, right, parent, leaf_lo, leaf_node): per node its first value, its
    number of values, its children (-1 for a block) and its parent (-1 for the root); and the
    blocks' first values and node ids in the order of the values.
    """
    lo_, size_, left_, right_ = [], [], [], []
    stack = [(0, n, 0)]  # (lo, size, state): iterative post-order, so no recursion limit applies
    done: list[int] = []
    while stack:
        lo, size, state = stack.pop()
        if size <= _BLOCK:
            lo_.append(lo), size_.append(size), left_.append(-1), right_.append(-1)
            done.append(len(lo_) - 1)
            continue
        half = size // 2
        half -= half % 8
        if state == 0:
            stack.append((lo, size, 1))
            stack.append((lo + half, size - half, 0))
            stack.append((lo, half, 0))
        else:
            r = done.pop()
            left = done.pop()
            lo_.append(lo), size_.append(size), left_.append(left), right_.append(r)
            done.append(len(lo_) - 1)
    lo = np.array(lo_, dtype=np.int64)
    size = np.array(size_, dtype=np.int64)
    left = np.array(left_, dtype=np.int64)
    right = np.array(right_, dtype=np.int64)
    parent = np.full(lo.size, -1, dtype=np.int64)
    inner = np.flatnonzero(left >= 0)
    parent[left[inner]] = inner
    parent[right[inner]] = inner
    leaves = np.flatnonzero(left < 0)
    leaves = leaves[np.argsort(lo[leaves], kind="stable")]
    arrays = (lo, size, left, right, parent, lo[leaves].copy(), leaves)
    for a in arrays:
        a.setflags(write=False)
    return arrays


@njit(cache=True, nogil=True)
def _build_sums(a, lo, size, left, right, sums):
    for k in range(lo.size):  # post-order: both children of a node come before it
        if left[k] < 0:
            sums[k] = _block_sum(a, lo[k], size[k])
        else:
            sums[k] = sums[left[k]] + sums[right[k]]


@njit(cache=True, nogil=True)
def _update_sums(a, cells, lo, size, left, right, parent, leaf_lo, leaf_node, sums, stamp, tick):
    """Recompute the blocks holding `cells` and every partial sum above them."""
    dirty = np.empty(lo.size, dtype=np.int64)
    m = 0
    for c in cells:
        k = leaf_node[np.searchsorted(leaf_lo, c, side="right") - 1]
        while k >= 0 and stamp[k] != tick:
            stamp[k] = tick
            dirty[m] = k
            m += 1
            k = parent[k]
    order = np.sort(dirty[:m])  # post-order ids: children before parents
    for k in order:
        if left[k] < 0:
            sums[k] = _block_sum(a, lo[k], size[k])
        else:
            sums[k] = sums[left[k]] + sums[right[k]]


class PairwiseSum:
    """The sum of a flat float64 array, equal to ``numpy.sum`` of it, kept up to date when some
    of its values change (:meth:`set`): O(changed values x (128 + tree depth)), not O(n)."""

    def __init__(self, values: np.ndarray):
        self.values = np.array(values, dtype=np.float64, copy=True).ravel()
        self._tree = _layout(self.values.size)
        lo, size, left, right = self._tree[:4]
        self._sums = np.empty(lo.size)
        self._stamp = np.zeros(lo.size, dtype=np.int64)
        self._tick = 0
        _build_sums(self.values, lo, size, left, right, self._sums)

    @property
    def total(self) -> float:
        return float(self._sums[-1])  # post-order: the root is the last node

    def set(self, cells: np.ndarray, new: np.ndarray) -> None:
        """values[cells] = new, then the partial sums above them. `cells` are flat indices."""
        cells = np.asarray(cells, dtype=np.int64)
        if cells.size == 0:
            return
        self.values[cells] = new
        self._tick += 1
        _update_sums(self.values, cells, *self._tree, self._sums, self._stamp, self._tick)


def entropy_terms(b: np.ndarray) -> np.ndarray:
    """Per-cell Shannon entropy (nats), as the map's entropy sums it."""
    return shannon(b)


def brier_terms(b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Per-cell squared error (B - X)^2 of the Brier score."""
    return (b - x) ** 2


def logloss_terms(b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Per-cell log loss of :func:`bapp.belief.logloss`: B clipped to [1e-12, 1 - 1e-12]."""
    bc = np.clip(b, _CLIP, 1.0 - _CLIP)
    return -(x * np.log(bc) + (1.0 - x) * np.log1p(-bc))


class MapScores:
    """Normalised entropy, Brier score and log loss of a belief map against the true layout.

    ``MapScores(belief, truth, h0)`` scores the map as given (h0: the entropy that normalises,
    that of the initial map). After the belief changed, :meth:`update` with the flat indices of
    the cells that changed (None: any may have) brings the scores up to date. The numbers are
    exactly those of the whole-map formulas: ``sum(shannon(B)) / h0``, ``mean((B - X)^2)`` and
    :func:`bapp.belief.logloss`.
    """

    def __init__(self, belief: np.ndarray, truth: np.ndarray, h0: float | None = None):
        b = np.asarray(belief, dtype=np.float64).ravel()
        self._x = np.ascontiguousarray(truth, dtype=np.float64).ravel()
        if self._x.shape != b.shape:
            raise ValueError(f"belief and truth must have the same shape; got {np.shape(belief)} and {np.shape(truth)}")
        self._h = PairwiseSum(entropy_terms(b))
        self._sq = PairwiseSum(brier_terms(b, self._x))
        self._ll = PairwiseSum(logloss_terms(b, self._x))
        self.h0 = self._h.total if h0 is None else float(h0)

    @property
    def cell_entropy(self) -> np.ndarray:
        """Per-cell Shannon entropy of the map (flat, read-only view; do not keep across updates)."""
        v = self._h.values.view()
        v.setflags(write=False)
        return v

    def update(self, belief: np.ndarray, changed: np.ndarray | None = None) -> None:
        b = np.asarray(belief, dtype=np.float64).ravel()
        if changed is None:
            changed = np.arange(b.size)
        cells = np.asarray(changed, dtype=np.int64)
        if cells.size == 0:
            return
        sub, x = b[cells], self._x[cells]
        self._h.set(cells, entropy_terms(sub))
        self._sq.set(cells, brier_terms(sub, x))
        self._ll.set(cells, logloss_terms(sub, x))

    @property
    def entropy(self) -> float:
        return self._h.total / self.h0

    @property
    def brier(self) -> float:
        return self._sq.total / self._x.size

    @property
    def logloss(self) -> float:
        return self._ll.total / self._x.size
