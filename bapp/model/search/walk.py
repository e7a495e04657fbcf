"""The uniform random walk, the paths of the random baseline."""

from __future__ import annotations


import numpy as np

from bapp.model.search.grid import Grid, start_cells


# ---------------------------------------------------------------------------- random walk
#: walks started before the random baseline gives up on reaching T steps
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
