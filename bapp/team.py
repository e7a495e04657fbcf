"""Radial partitioning of the grid around the base, and entropy-aware base relocation
(SPEC section 7, paper Alg. 2).

Angles are those of cell centres seen from the base centre, measured counter-clockwise from
the +column axis with rows growing downwards (so "up" on the plotted map is +90 degrees),
starting at ``offset`` radians. Sector labels are 0..n-1; the base cell is labelled -1.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .config import RELOCATION_SCORES
from .entropy import shannon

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


def sector_entropy(belief, labels, n: int) -> np.ndarray:
    """Total Shannon entropy of each sector's cells."""
    h = np.asarray(shannon(belief), dtype=np.float64)
    out = np.zeros(n)
    mask = labels >= 0
    np.add.at(out, labels[mask], h[mask])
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
             offset: float = 0.0, mode: str = "radial", score: str = "all_sectors") -> tuple[int, int]:
    """Paper Alg. 2: the best safe, safely reachable cell within Chebyshev r_s of the base.

    Candidates are scanned row by row; the first best score wins. The base stays when no
    candidate qualifies.
    """
    b = np.asarray(belief)
    rows, cols = b.shape
    reach = safe_reachable(b, base, tau_safe)
    best, best_score = (int(base[0]), int(base[1])), -math.inf
    for dr in range(-search_radius, search_radius + 1):
        for dc in range(-search_radius, search_radius + 1):
            r, c = base[0] + dr, base[1] + dc
            if not (0 <= r < rows and 0 <= c < cols) or not reach[r, c]:
                continue
            s = relocation_score(b, (r, c), n, explore_radius, offset, mode, score)
            if s > best_score:
                best, best_score = (int(r), int(c)), s
    return best
