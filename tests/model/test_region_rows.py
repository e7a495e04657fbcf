"""A team round's region mask in one pass (bapp.model.search.region_rows), the memory it and the
stacked tables keep between rounds (bapp._scratch), and the batch's tables at the cells its
robots can reach only.

The mask and its start cells must be those of allowed_cells and start_cells robot by robot;
memory kept between rounds must never change an array somebody still holds; and a batch
that computes its tables at the reachable cells only must plan exactly as one that computes
them everywhere, even when every other cell holds NaN.
"""

from __future__ import annotations

import gc

import numpy as np
import pytest

from bapp import _scratch
from bapp.model import planners, search, team
from bapp.model.base import PlanRequest
from bapp.information import TableCache, _tables_unchecked
from bapp.model.planners import make_planner
from bapp.model.registry import make_config
from bapp.model.search import Grid


def _labels(rng, rows, cols, kind):
    if kind == "sectors":
        base = (int(rng.integers(0, rows)), int(rng.integers(0, cols)))
        return team.sectors((rows, cols), base, int(rng.integers(1, 30))), base
    base = (int(rng.integers(0, rows)), int(rng.integers(0, cols)))
    if kind == "sparse":  # labels far apart, up to the int64 ends: the binary-search route of _region_mark
        big = np.iinfo(np.int64)
        return rng.choice(np.array([-7, 3, 10**9, -(10**9), big.max, big.min]), size=(rows, cols)), base
    return rng.integers(-1, 6, size=(rows, cols)), base


@pytest.mark.parametrize("kind", ["sectors", "random", "sparse"])
def test_region_rows_are_allowed_cells_and_their_start_cells(kind):
    rng = np.random.default_rng({"sectors": 1, "random": 2, "sparse": 3}[kind])
    for _ in range(25):
        rows, cols = int(rng.integers(1, 14)), int(rng.integers(1, 14))
        grid = Grid(rows, cols, allow_stay=bool(rng.integers(0, 2)))
        labels, base_rc = _labels(rng, rows, cols, kind)
        base = grid.flat(base_rc)
        pool = np.unique(labels.ravel())
        # repeated regions, regions with no cell, and every region a label has
        regions = list(rng.choice(np.concatenate([pool, [42, -3]]), size=int(rng.integers(0, 9))))
        mask = search.region_rows(grid, labels, regions, base)
        assert mask.shape == (len(regions), grid.n_cells) and mask.dtype == np.bool_
        assert not mask.flags.writeable
        first, counts = search.known_starts(mask)
        for j, r in enumerate(regions):
            want = search.allowed_cells(grid, labels == r, base)
            assert np.array_equal(mask[j], want)
            assert np.array_equal(first[j, :counts[j]], search.start_cells(grid, want, base))


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_a_new_mask_clears_the_last_ones_cells_and_never_touches_a_held_one():
    rng = np.random.default_rng(5)
    grid = Grid(9, 11)
    held = []
    for step in range(30):
        labels, base_rc = _labels(rng, 9, 11, "sectors" if step % 2 else "random")
        base = grid.flat(base_rc)
        regions = list(range(int(rng.integers(0, 12))))
        mask = search.region_rows(grid, labels, regions, base)
        for j, r in enumerate(regions):
            assert np.array_equal(mask[j], search.allowed_cells(grid, labels == r, base))
        if step % 5 == 0:  # a caller keeps a row (a planner that stores its requests)
            held.append((mask[0].copy() if len(regions) else None, mask[0] if len(regions) else None))
        del mask
        gc.collect()
    for copy, row in held:
        if row is not None:
            assert np.array_equal(row, copy)


def test_a_held_mask_row_cannot_be_made_writeable():
    grid = Grid(6, 6)
    labels = team.sectors((6, 6), (2, 2), 4)
    mask = search.region_rows(grid, labels, [0, 1, 2, 3], grid.flat((2, 2)))
    row = mask[1]
    with pytest.raises(ValueError):
        row.flags.writeable = True
    with pytest.raises(ValueError):
        mask[0, 0] = True


def test_known_starts_answers_for_the_last_mask_only():
    grid = Grid(8, 8)
    labels = team.sectors((8, 8), (3, 4), 5)
    a = search.region_rows(grid, labels, [0, 1, 2], grid.flat((3, 4)))
    assert search.known_starts(a) is not None
    assert search.known_starts(a.copy()) is None
    assert search.region_row_views(a.copy()) is None
    b = search.region_rows(grid, labels, [3, 4], grid.flat((3, 4)))
    assert search.known_starts(a) is None and search.known_starts(b) is not None
    views = search.region_row_views(b)
    assert len(views) == 2 and all(v.base is b.base for v in views)


def test_reusable_hands_out_the_buffer_again_only_when_nothing_holds_it():
    r = _scratch.Reusable()
    a = r.take((4, 3), np.float64)
    a[:] = 1.0
    b = r.take((4, 3), np.float64)  # a is alive: another buffer
    assert not np.shares_memory(a, b)
    b[:] = 2.0
    assert np.all(a == 1.0)
    addr = b.ctypes.data
    del b
    c = r.take((2, 5), np.float64)  # nothing holds the last one: the same memory
    assert c.ctypes.data == addr
    view = c[1:]
    del c
    d = r.take((2, 5), np.float64)  # a view of it is alive
    assert d.ctypes.data != addr and view.ctypes.data == addr + 5 * 8


def _team_round(seed, n_robots, side=40, T=7):
    """A team round's requests as the mission builds them: the frame's mask rows."""
    rng = np.random.default_rng(seed)
    grid = Grid(side, side)
    base_rc = (int(rng.integers(0, side)), int(rng.integers(0, side)))
    labels = team.sectors((side, side), base_rc, n_robots)
    frame = team.round_frame(grid, labels, base_rc, range(n_robots), T)
    belief = rng.uniform(0.0, 1.0, grid.n_cells)
    belief[grid.flat(base_rc)] = 0.0
    lam = rng.uniform(0.3, 1.0, grid.n_cells)
    local, lam_local = frame.local(belief).copy(), frame.local(lam).copy()
    mask = frame.allowed_rows(list(range(n_robots)))
    rows = search.region_row_views(mask)
    return [PlanRequest(frame.grid, local, lam_local, (0.05, 0.01)[j % 2], rows[j], frame.base, T, 2, 50)
            for j in range(n_robots)]


@pytest.mark.parametrize("name", ["tid", "sig", "std_itp"])
def test_a_batch_on_the_reachable_cells_is_the_robot_by_robot_plans_with_nan_elsewhere(name, monkeypatch):
    # every buffer the batch takes starts as NaN: a table read outside the reachable cells
    # would change a score, a path or a gain
    take = _scratch.Reusable.take

    def nan_take(self, shape, dtype):
        a = take(self, shape, dtype)
        if np.dtype(dtype).kind == "f":
            a[...] = np.nan
        return a

    monkeypatch.setattr(_scratch.Reusable, "take", nan_take)
    monkeypatch.setattr(planners, "BATCH", [False])  # plan(): robot by robot, on whole tables
    keys = {"sig": {"alpha_min": 1.0, "alpha_max": 1.0}}.get(name, {})
    reached = []
    real = search._reach_cells
    monkeypatch.setattr(search, "_reach_cells", lambda *a: reached.append(1) or real(*a))
    for seed in range(4):
        reqs = _team_round(seed, n_robots=int(np.random.default_rng(seed).integers(2, 40)))
        a = make_planner(make_config(name, **keys), np.random.default_rng(seed))
        b = make_planner(make_config(name, **keys), np.random.default_rng(seed))
        many = a.plan_many(reqs, 1 + seed % 2)
        one = [b.plan(r) for r in reqs]
        if name == "std_itp":
            assert many is None  # Std-ITP has no batch: nothing to compare
            continue
        assert many is not None
        for x, y in zip(many, one):
            assert np.array_equal(x.cells, y.cells) and x.alpha == y.alpha and x.gain == y.gain
            assert x.alpha_decisive == y.alpha_decisive
        assert a.rng.bit_generator.state == b.rng.bit_generator.state
    assert (len(reached) == 4) == (name != "std_itp")


def test_reach_cells_hold_every_cell_a_path_can_enter():
    rng = np.random.default_rng(11)
    for seed in range(10):
        reqs = _team_round(seed, n_robots=int(rng.integers(1, 30)), side=int(rng.integers(5, 30)),
                           T=int(rng.integers(1, 9)))
        mask = planners._rows_of_one([r.allowed for r in reqs])
        first, counts = search.known_starts(mask)
        cells = search._reach_cells(mask, first, counts, reqs[0].grid.cols, reqs[0].path_length)
        assert np.all(np.diff(cells) > 0)
        # a breadth-first walk of at most T cells through each robot's region
        nbrs, T = reqs[0].grid.neighbours, reqs[0].path_length
        want = set()
        for j, r in enumerate(reqs):
            front = set(first[j, :counts[j]].tolist())
            seen = set(front)
            for _ in range(T - 1):
                front = {int(c) for f in front for c in nbrs[f] if c >= 0 and r.allowed[c]} - seen
                seen |= front
            want |= seen
        assert want <= set(cells.tolist())


def test_tables_at_some_cells_are_the_whole_tables_there_and_are_not_cached():
    rng = np.random.default_rng(3)
    n = 300
    belief = rng.uniform(0, 1, n)
    belief[::17] = 0.0
    belief[5::23] = 1.0
    lam = rng.uniform(0.2, 1.0, n)
    cells = np.sort(rng.choice(n, size=90, replace=False)).astype(np.int64)
    keys = [(0.05, "shannon", 1.0, "per_step"), (0.05, "be_prior", 0.4, "per_step"),
            (0.2, "be_prior", 2.0, "per_path")]
    for threads in (1, 2):
        cache = TableCache()
        tabs, log_paths = cache.stacked(belief, lam, keys, threads, cells=cells)
        assert cache._tables == {}
        for g, key in enumerate(keys):
            whole = _tables_unchecked(belief, lam, *key)
            for j, row in enumerate((whole.p, whole.log_s1, whole.ent_p0, whole.r, whole.q, whole.cterm)):
                assert np.array_equal(tabs[g, j, cells], row[cells])
            assert log_paths[g] == whole.log_path
    with pytest.raises(ValueError, match="cells needs out"):
        _tables_unchecked(belief, lam, 0.05, "shannon", 1.0, cells=cells)


def test_region_rows_refuse_labels_and_regions_that_are_not_integers():
    grid = Grid(4, 4)
    labels = np.zeros((4, 4), dtype=np.int64)
    with pytest.raises(ValueError, match="labels must be integer sector labels; got dtype float64"):
        search.region_rows(grid, labels.astype(float) + 0.5, [0], 5)
    with pytest.raises(ValueError, match="regions must be integer sector labels; got dtype float64"):
        search.region_rows(grid, labels, [0.5], 5)
    with pytest.raises(ValueError, match="labels must hold the grid's 16 cells"):
        search.region_rows(grid, labels[:3], [0], 5)
    with pytest.raises(ValueError, match=r"base must be a flat cell index in \[0, 16\)"):
        search.region_rows(grid, labels, [0], 16)
