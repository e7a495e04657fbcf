"""One robot's path, built move by move: the moves it may make and where they lead.

Shared by the environments (one walk per deployed robot) and the learned planner (a walk on
the window of its plan request). No gymnasium here: the learned planner runs on the core
install.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from bapp.model.search import Grid

# bapp.model.search (numba) is imported where a walk starts: the learned planner's module is
# imported wherever planners are listed, and the parent of a pool run never plans


def moves(allow_stay: bool) -> tuple:
    """The actions, in order: (row step, column step) to the 8 neighbours, and stay (0, 0) in
    the middle when the grid allows it (the planners' move order)."""
    return tuple((dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if allow_stay or (dr, dc) != (0, 0))


_TABLES: dict = {}


def move_table(rows: int, cols: int, allow_stay: bool) -> np.ndarray:
    """(cells, actions): the flat cell each action leads to from each cell, -1 off the grid."""
    key = (int(rows), int(cols), bool(allow_stay))
    table = _TABLES.get(key)
    if table is None:
        rr, cc = np.divmod(np.arange(rows * cols, dtype=np.int64), cols)
        cols_out = []
        for dr, dc in moves(allow_stay):
            r2, c2 = rr + dr, cc + dc
            ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
            cols_out.append(np.where(ok, r2 * cols + c2, -1))
        table = np.stack(cols_out, axis=1)
        table.setflags(write=False)
        if len(_TABLES) > 16:
            _TABLES.clear()
        _TABLES[key] = table
    return table


_LISTS: dict = {}


def move_lists(rows: int, cols: int, allow_stay: bool) -> list:
    """:func:`move_table` as Python lists, one per cell (stepping reads them a cell at a time)."""
    key = (int(rows), int(cols), bool(allow_stay))
    lists = _LISTS.get(key)
    if lists is None:
        lists = move_table(rows, cols, allow_stay).tolist()
        if len(_LISTS) > 16:
            _LISTS.clear()
        _LISTS[key] = lists
    return lists


class Walk:
    """A path of at most ``T`` cells from ``base`` through the cells of ``allowed`` (flat bool).

    Its first cell is one of the planners' start cells: a neighbour of the base in the region,
    or, when the region touches no neighbour of the base, its entry cell (the region's cell
    nearest the base), which the walk takes by itself (no move leads there). The walk ends
    when it holds T cells or no move is allowed (``done``); a region with no cell gives an
    empty path, done at once.
    """

    __slots__ = ("table", "lists", "allowed", "_ok", "revisit", "T", "pos", "path", "visited", "done", "_mask",
                 "base", "n_actions")

    def __init__(self, grid: "Grid", allowed: np.ndarray, base: int, T: int, revisit: bool):
        from bapp.model.search import start_cells

        self.table = move_table(grid.rows, grid.cols, grid.allow_stay)
        self.lists = move_lists(grid.rows, grid.cols, grid.allow_stay)
        self.n_actions = self.table.shape[1]
        self.allowed = allowed
        # per cell, 1 while the walk may enter it (allowed, and not visited unless revisits are on)
        self._ok = bytearray(np.ascontiguousarray(allowed, dtype=np.bool_).tobytes())
        self.revisit = bool(revisit)
        self.T = int(T)
        self.base = self.pos = int(base)
        self.path: list[int] = []
        self.visited = np.zeros(grid.rows * grid.cols, dtype=bool)
        self.done = False
        self._mask = None
        first = start_cells(grid, allowed, base)
        if first.size == 0 or self.T < 1:
            self.done = True
        elif first.size == 1 and int(first[0]) not in self.lists[self.pos]:
            self._enter(int(first[0]))  # the entry cell: the path starts there

    @property
    def steps_left(self) -> int:
        return 0 if self.done else self.T - len(self.path)

    def mask(self) -> np.ndarray:
        """int8 per action, 1 = allowed (all 0 once the walk is done); do not modify it."""
        m = self._mask
        if m is None:
            if self.done:
                m = bytes(self.n_actions)
            else:
                ok = self._ok
                m = bytes([c >= 0 and ok[c] for c in self.lists[self.pos]])
            m = self._mask = np.frombuffer(m, dtype=np.int8)
        return m

    def move(self, action: int) -> int:
        """Take an allowed action; returns the cell entered."""
        cell = self.lists[self.pos][action]
        self._enter(cell)
        return cell

    def _enter(self, cell: int) -> None:
        self.path.append(cell)
        self.visited[cell] = True
        if not self.revisit:
            self._ok[cell] = 0
        self.pos = cell
        self._mask = None
        if len(self.path) >= self.T or not self.mask().any():
            self.done = True
            self._mask = None

    def stop(self) -> None:
        """End the path here (a planner's path shorter than T)."""
        self.done = True
        self._mask = None

    def cells(self) -> np.ndarray:
        return np.asarray(self.path, dtype=np.int64)
