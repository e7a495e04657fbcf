"""A sweep planner's whole-round batch (SweepPlanner.plan_many, bapp.model.search._sweep_batch)
against planning the robots one by one.

The batch must return ``[planner.plan(r) for r in reqs]`` exactly (cells, alpha, gain,
candidates, alpha_decisive) and leave the planner's generator where those calls leave it,
for any thread count; where it cannot promise that, it declines (None) and the round is
planned robot by robot.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from bapp.model import planners, search, team
from bapp.model.base import PlanRequest
from bapp.model.planners import SweepPlanner, TidPlanner, make_planner
from bapp.model.registry import make_config
from bapp.model.search import Grid


@pytest.fixture(autouse=True)
def _reference_plan(monkeypatch):
    """``planner.plan`` here is the robot-by-robot reference (planners.BATCH off); the batch
    is called as plan_many, and as plan_round, which asks for it."""
    monkeypatch.setattr(planners, "BATCH", [False])


def _round(seed, n_robots, rows=12, cols=12, kinds=(0.05,), T=6, objective_lam=None):
    """The requests of one team round: sectors around a base, mixed malfunctions, some sectors
    with no cell by the base (an entry cell) or none at all."""
    rng = np.random.default_rng(seed)
    grid = Grid(rows, cols)
    base_rc = (int(rng.integers(0, rows)), int(rng.integers(0, cols)))
    base = grid.flat(base_rc)
    labels = team.sectors((rows, cols), base_rc, n_robots)
    belief = rng.uniform(0, 1, rows * cols) if seed % 3 else np.full(rows * cols, 0.5)
    belief[base] = 0.0
    lam = objective_lam if objective_lam is not None else rng.uniform(0.3, 1.0, rows * cols)
    reqs = []
    for j in range(n_robots):
        allowed = search.allowed_cells(grid, labels == j, base)
        if j % 7 == 6:
            allowed[:] = False  # an empty region: no path, no draws
        reqs.append(PlanRequest(grid, belief, lam, float(kinds[j % len(kinds)]), allowed, base, T, 3, 10))
    return reqs


def _twins(name, seed, rng_seed, **keys):
    cfg = make_config(name, **keys)
    return make_planner(cfg, np.random.default_rng(rng_seed)), make_planner(cfg, np.random.default_rng(rng_seed))


def _same_plans(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.array_equal(x.cells, y.cells) and x.cells.dtype == y.cells.dtype
        assert x.alpha == y.alpha and x.gain == y.gain and x.candidates == y.candidates
        assert x.alpha_decisive == y.alpha_decisive


@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("name, keys", [
    ("tid", {}),
    ("tid", {"selection": "own"}),
    ("tid", {"objective": "shannon"}),
    ("tid", {"beam_width": 1}),
    ("sig", {"alpha_min": 0.9, "alpha_max": 0.9}),  # a sweep around 1: batched
])
def test_batch_is_the_robot_by_robot_plans(name, keys, threads):
    batched = 0
    for seed in range(6):
        reqs = _round(seed, n_robots=int(np.random.default_rng(seed).integers(1, 16)), kinds=(0.05, 0.01))
        a, b = _twins(name, seed, 100 + seed, **keys)
        many = a.plan_many(reqs, threads)
        one = [b.plan(r) for r in reqs]
        assert many is not None
        batched += 1
        _same_plans(many, one)
        assert a.rng.bit_generator.state == b.rng.bit_generator.state
        assert any(p.cells.size for p in many)
    assert batched == 6


def test_a_round_through_plan_round_is_the_same_for_any_thread_count():
    reqs = _round(4, n_robots=40, rows=20, cols=20, kinds=(0.05, 0.2, 0.01), T=8)
    ref = None
    for threads in (1, 2, 5):
        planner = make_planner(make_config("tid"), np.random.default_rng(9))
        plans = team.plan_round(planner, reqs, threads)
        state = planner.rng.bit_generator.state
        if ref is None:
            ref = (plans, state)
            slow = make_planner(make_config("tid"), np.random.default_rng(9))  # plan: the reference
            _same_plans(plans, [slow.plan(r) for r in reqs])
            assert slow.rng.bit_generator.state == state
        else:
            _same_plans(plans, ref[0])
            assert state == ref[1]


def test_batch_declines_what_it_cannot_plan_exactly():
    reqs = _round(1, n_robots=5)
    tid = make_planner(make_config("tid"), np.random.default_rng(0))
    start = tid.rng.bit_generator.state

    def declined(planner, rs):
        before = copy.deepcopy(planner.rng.bit_generator.state)
        out = planner.plan_many(rs)
        same = str(planner.rng.bit_generator.state) == str(before)
        return out is None and same

    assert declined(make_planner(make_config("tid", objective="be_literal"), np.random.default_rng(0)), reqs)
    assert declined(make_planner(make_config("sig"), np.random.default_rng(0)), reqs)  # alpha-hat 0.3 +- 0.2: no 1
    assert declined(make_planner(make_config("tid"), np.random.Generator(np.random.MT19937(0))), reqs)
    buffered = make_planner(make_config("tid"), np.random.default_rng(0))
    buffered.rng.integers(0, 5, dtype=np.int32)
    assert declined(buffered, reqs)
    revisit = [PlanRequest(**{**r.__dict__, "allow_revisit": True}) for r in reqs]
    assert declined(tid, revisit)
    other_belief = reqs[:2] + [PlanRequest(**{**reqs[2].__dict__, "belief": reqs[2].belief.copy()})]
    assert declined(tid, other_belief)
    was = search.LAZY_KEYS[0]
    search.LAZY_KEYS[0] = False
    try:
        assert declined(tid, reqs)
    finally:
        search.LAZY_KEYS[0] = was
    assert tid.rng.bit_generator.state == start

    class Custom(TidPlanner):  # plans otherwise: its own plan must run
        def plan(self, req):
            return SweepPlanner.plan(self, req)

    assert declined(Custom(make_config("tid"), np.random.default_rng(0)), reqs)
    assert tid.plan_many([]) is None


def test_a_declined_round_is_still_planned_robot_by_robot():
    reqs = _round(2, n_robots=6)
    a, b = _twins("sig", 2, 5)  # the default sig sweep holds no alpha = 1: declined
    assert a.plan_many(reqs) is None
    _same_plans(team.plan_round(a, reqs, 2), [b.plan(r) for r in reqs])


def _start_cells_by_definition(grid, allowed, base):
    """the model page's start cells from their definition, in plain Python: the allowed neighbours of the
    base in ascending order, else the allowed cell nearest the base (lowest index on ties)."""
    br, bc = divmod(base, grid.cols)
    near = sorted(c for c in range(grid.n_cells) if allowed[c] and c != base
                  and max(abs(c // grid.cols - br), abs(c % grid.cols - bc)) <= 1)
    if near:
        return near
    cand = [c for c in range(grid.n_cells) if allowed[c]]
    if not cand:
        return []
    return [min(cand, key=lambda c: ((c // grid.cols - br) ** 2 + (c % grid.cols - bc) ** 2, c))]


def test_start_cells_are_their_definition():
    """search.start_cells (the kernel _start_cells_into, which the batch calls) against the
    definition, on random sparse regions, where the nearest-cell fallback meets ties in distance."""
    rng = np.random.default_rng(8)
    ties = 0
    for case in range(400):
        rows, cols = int(rng.integers(1, 9)), int(rng.integers(1, 9))
        grid = Grid(rows, cols, allow_stay=bool(case % 5 == 0))
        base = int(rng.integers(0, rows * cols))
        region = rng.random((rows, cols)) < rng.choice([0.05, 0.2, 0.6])
        if case % 2:  # no cell by the base: the nearest-cell fallback
            br, bc = divmod(base, cols)
            region[max(br - 1, 0):br + 2, max(bc - 1, 0):bc + 2] = False
        allowed = search.allowed_cells(grid, region, base)
        got = search.start_cells(grid, allowed, base)
        assert got.dtype == np.int64
        assert got.tolist() == _start_cells_by_definition(grid, allowed, base), case
        cand = np.flatnonzero(allowed)
        if got.size == 1 and cand.size > 1:
            d2 = (cand // cols - base // cols) ** 2 + (cand % cols - base % cols) ** 2
            ties += int((d2 == d2.min()).sum() > 1)
    assert ties >= 20


def test_start_cells_refuses_a_bad_mask_or_base():
    grid = Grid(4, 4)
    allowed = search.allowed_cells(grid, None, 5)
    with pytest.raises(ValueError, match="allowed must be a flat bool mask of 16 cells"):
        search.start_cells(grid, allowed[:10], 5)
    with pytest.raises(ValueError, match="allowed must be a flat bool mask"):
        search.start_cells(grid, allowed.astype(int), 5)
    for base in (-1, 16):
        with pytest.raises(ValueError, match=r"base must be a flat cell index in \[0, 16\)"):
            search.start_cells(grid, allowed, base)


def test_plan_of_one_robot_goes_through_the_batch(monkeypatch):
    """With BATCH on (the default), plan(req) is the batch's plan of that one robot."""
    calls = []
    real = search._sweep_batch
    monkeypatch.setattr(search, "_sweep_batch", lambda *a: calls.append(1) or real(*a))
    reqs = _round(5, n_robots=4)
    a, b = _twins("tid", 5, 3)
    one = [b.plan(r) for r in reqs]  # BATCH off (the fixture)
    assert not calls
    monkeypatch.setattr(planners, "BATCH", [True])
    _same_plans([a.plan(r) for r in reqs], one)
    assert len(calls) == len(reqs)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
