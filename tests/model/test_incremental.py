"""Incremental beam scoring (issue 22) against the full-path kernel it replaces.

With ``search.INCREMENTAL[0]`` on (the default, see bapp.model.search), the beam search of
self-avoiding Shannon-form objectives (shannon, be_prior) scores each candidate from its
parent's running state: the closed form of ``information._finish_sa``
expanded in S (``_series_row``, ``_series_gain``), and selects with ``_select_fast``. The
full-path kernel (``search.INCREMENTAL[0] = False``) is the reference: the series must agree
with the closed form within the error bound ``search._score_error`` the selection guards its
tie boundaries with, the selection must keep the same candidates in the same order, and every
plan must be the same path with the same score.
"""

from __future__ import annotations

import numpy as np
import pytest

from bapp.model import search
from bapp.information import SERIES_TERMS, _closed_form, _series_gain, _series_row, _tables_unchecked
from bapp.model.search import Grid, _score_error, _select, _select_fast, allowed_cells, beam_search, random_walk


def _series_score(t, path):
    """The series value of one whole path from its cells' rows (-1: the series declines)."""
    rows = np.zeros((len(path), SERIES_TERMS))
    rho = 0.0
    for k, c in enumerate(path):
        rho = max(rho, _series_row(t.p[c], t.r[c], t.q[c], rows[k]))
    coef = rows.sum(axis=0)[None, :]
    log_S = t.log_s1[path].sum() + t.log_path
    lin = -(t.ent_p0[path].sum() + t.cterm[path].sum())
    return _series_gain(np.exp(log_S), lin, coef, 0, np.zeros((1, SERIES_TERMS)), 0, len(path), rho)


@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
@pytest.mark.parametrize("objective, alpha", [("shannon", 1.0), ("be_prior", 0.4), ("be_prior", 1.7)])
def test_series_equals_closed_form(objective, alpha, failure_model):
    rng = np.random.default_rng(11)
    used = 0
    worst = 0.0
    for case in range(60):
        rows, cols = 8, 8
        grid = Grid(rows, cols)
        base = grid.flat((4, 4))
        belief = rng.uniform(0, 1, rows * cols)
        if case % 3 == 1:  # a mostly known map: most cells near 0 (safe) or near 1
            belief = np.where(rng.random(rows * cols) < 0.7, rng.choice([1e-4, 0.02, 0.98], rows * cols), belief)
        if case % 3 == 2:
            belief[rng.random(rows * cols) < 0.3] = 0.0  # exactly known cells
        belief[base] = 0.0
        lam = rng.uniform(0.2, 1.0, rows * cols)
        gamma = float(rng.uniform(0.005, 0.3))
        t = _tables_unchecked(belief, lam, gamma, objective, alpha, failure_model)
        allowed = allowed_cells(grid, None, base)
        for T in (1, 2, 4, 8, 15, 30):
            path = random_walk(grid, base, allowed, T, rng)
            ref = _closed_form(path, path.size, t.log_path, t.log_s1, t.ent_p0, t.cterm, t.p, t.r, t.q)
            s = _series_score(t, path)
            if s < 0.0:
                continue
            used += 1
            worst = max(worst, abs(s - ref) / max(abs(ref), 1e-300))
    assert worst <= 1e-12, worst
    assert used >= 100  # the series does score most of the longer paths


@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
def test_score_error_bounds_series_against_closed_form(failure_model, hard_map):
    """What the guarded selection relies on: wherever the series scores a path, it is within
    _score_error of the closed form (hard maps included: near-certain cells, equal beliefs,
    lethality near 1, long paths), and the bound is not so loose that it would send every
    step to the closed form (it stays far below the tie tolerance of typical scores)."""
    rng = np.random.default_rng(5)
    worst, used, loose = 0.0, 0, []
    for case in range(120):
        n = 100
        belief, lam = hard_map(rng, case, n)
        t = _tables_unchecked(belief, lam, float(rng.uniform(0.001, 0.3)), "shannon", 1.0, failure_model)
        for T in (2, 5, 10, 20, 40):
            path = rng.choice(n, size=T, replace=False)
            ref = _closed_form(path, T, t.log_path, t.log_s1, t.ent_p0, t.cterm, t.p, t.r, t.q)
            s = _series_score(t, path)
            if s < 0.0:
                continue
            used += 1
            S = float(np.exp(t.log_s1[path].sum() + t.log_path))
            bound = _score_error(S, s, t.ent_p0[path].sum(), t.cterm[path].sum(), T)
            worst = max(worst, abs(s - ref) / bound)
            loose.append(bound / max(abs(ref), 1e-300))
    assert used >= 200
    assert worst <= 1.0, worst
    assert np.median(loose) < 1e-11  # 4 x the bound is the band: 1 % of TIE_REL at most for a median path


@pytest.mark.parametrize("seed", range(30))
def test_guarded_select_is_exact_or_declines(seed):
    """Scores known only to within E of the true ones, selected with band 4 E: either the
    selection declines (-1) or it keeps what the true scores keep, in the same order."""
    rng = np.random.default_rng(500 + seed)
    n, W = int(rng.integers(2, 600)), int(rng.integers(1, 70))
    tol_step = search.TIE_REL
    if seed % 3 == 0:  # gaps spread around the tolerance: many decisions near the edge
        true = 1.0 - np.cumsum(rng.uniform(0.5 * tol_step, 1.5 * tol_step, n))[rng.permutation(n)]
    elif seed % 3 == 1:
        true = rng.integers(0, 5, n) * 0.2 + rng.uniform(-1e-12, 1e-12, n)
    else:
        true = rng.random(n)
    E = float(rng.choice([1e-13, 1e-11, 1e-10]))
    seen = rng.uniform(-E, E, n) + true
    hashes = rng.integers(0, 2**62, n)
    hashes[rng.random(n) < 0.2] = 7  # duplicates
    noise = rng.random(max(n, 8))
    key_a, key_b = np.empty(n), np.empty(n)
    sel_a, sel_b = np.empty(W, dtype=np.int64), np.empty(W, dtype=np.int64)
    h_a, h_b = np.empty(W, dtype=np.int64), np.empty(W, dtype=np.int64)
    na = _select(true, hashes, n, search.TIE_REL, noise, key_a, sel_a, h_a, W)
    nb = _select_fast(seen, hashes, n, search.TIE_REL, noise, key_b, sel_b, h_b, W, 4.0 * E)
    if nb >= 0:
        assert na == nb
        assert (sel_a[:na] == sel_b[:nb]).all()
    elif seed % 3 == 2:
        pytest.fail("uniform scores put no decision within the band of the tolerance")


def test_series_declines_where_it_cannot_vouch():
    """A short path with a large chance of return (x = S max(r, q) near 1) is left to the closed form."""
    belief = np.array([0.0, 0.02, 0.01])
    t = _tables_unchecked(belief, np.full(3, 0.9), 0.01, "shannon", 1.0)
    assert _series_score(t, np.array([1, 2])) == -1.0


@pytest.mark.parametrize("seed", range(40))
def test_select_fast_keeps_what_select_keeps(seed):
    """Same kept indices in the same order: ties (scores equal within TIE_REL, large tie groups),
    duplicate hashes, fewer candidates than W, and the fallback past the best 2W."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 700))
    W = int(rng.integers(1, 100))
    kind = seed % 4
    if kind == 0:
        score = rng.random(n)
    elif kind == 1:  # few distinct values: large tie groups
        score = rng.integers(0, 4, n) * 0.25 + rng.uniform(-1e-11, 1e-11, n)
    elif kind == 2:  # a chain of near-ties across the tolerance
        score = 1.0 - np.cumsum(rng.uniform(0.2e-9, 1.5e-9, n))[rng.permutation(n)]
    else:
        score = np.where(rng.random(n) < 0.5, 0.0, rng.random(n))
    n_hash = max(1, n // int(rng.integers(1, 4)))
    hashes = rng.integers(0, 2**62, n_hash)[rng.integers(0, n_hash, n)]
    noise = rng.random(max(n, 8))
    key_a, key_b = np.empty(n), np.empty(n)
    sel_a, sel_b = np.empty(W, dtype=np.int64), np.empty(W, dtype=np.int64)
    h_a, h_b = np.empty(W, dtype=np.int64), np.empty(W, dtype=np.int64)
    na = _select(score, hashes, n, search.TIE_REL, noise, key_a, sel_a, h_a, W)
    nb = _select_fast(score, hashes, n, search.TIE_REL, noise, key_b, sel_b, h_b, W)
    assert na == nb
    assert (sel_a[:na] == sel_b[:nb]).all() and (h_a[:na] == h_b[:nb]).all()


def _plan_both(grid, t, base, allowed, T, W, seed):
    was = search.INCREMENTAL[0]
    search.INCREMENTAL[0] = True
    try:
        fast = beam_search(grid, t, base, allowed, T, W, np.random.default_rng(seed))
        search.INCREMENTAL[0] = False
        ref = beam_search(grid, t, base, allowed, T, W, np.random.default_rng(seed))
    finally:
        search.INCREMENTAL[0] = was
    return fast, ref


@pytest.mark.parametrize("seed", range(12))
def test_incremental_plans_are_the_reference_plans(seed):
    """Random grids, beliefs (with known cells), lethality maps, both failure models, both
    Shannon-form objectives, region masks (narrow sectors: the entry-cell start), path
    lengths and beam widths: the same path and the same score, bit for bit."""
    rng = np.random.default_rng(1000 + seed)
    for case in range(15):
        rows, cols = int(rng.integers(2, 13)), int(rng.integers(2, 13))
        grid = Grid(rows, cols)
        base = int(rng.integers(rows * cols))
        belief = rng.uniform(0, 1, rows * cols)
        if case % 3 == 0:
            belief = np.where(rng.random(rows * cols) < 0.6, rng.uniform(0, 0.02, rows * cols), belief)
        if case % 3 == 1:
            belief = np.round(belief, 1)  # equal beliefs: many tied candidates
        if case % 6 == 2:  # beliefs a few 1e-9 apart: gains that differ by about the tie tolerance
            belief = 0.5 * (1.0 + 1e-9 * rng.integers(0, 4, rows * cols))
        belief[base] = 0.0
        lam = rng.uniform(0.3, 1.0, rows * cols) if case % 2 else np.full(rows * cols, 0.9)
        fm = "per_path" if case % 4 == 0 else "per_step"
        objective = "be_prior" if case % 2 else "shannon"
        t = _tables_unchecked(belief, lam, float(rng.uniform(0.01, 0.3)), objective, float(rng.uniform(0.3, 1.5)), fm)
        region = None
        if case % 5 == 4:  # a wedge that may not touch the base
            rr, cc = np.divmod(np.arange(rows * cols), cols)
            region = ((rr + cc) % 3 != 0).reshape(rows, cols) if case % 2 else (rr > rows // 2).reshape(rows, cols)
        allowed = allowed_cells(grid, region, base)
        T, W = int(rng.integers(1, 20)), int(rng.integers(1, 80))
        (pf, sf), (pr, sr) = _plan_both(grid, t, base, allowed, T, W, int(rng.integers(2**31)))
        assert np.array_equal(pf, pr), (case, pf, pr)
        assert sf == sr


def test_incremental_kernel_is_the_one_used():
    """The switch reaches the kernel: with it on, a Shannon plan never calls the full-path kernel."""
    grid = Grid(6, 6)
    base = grid.flat((3, 3))
    t = _tables_unchecked(np.full(36, 0.4), np.full(36, 0.8), 0.1, "shannon", 1.0)
    calls = []
    original, was = search._beam_kernel, search.INCREMENTAL[0]
    search._beam_kernel = lambda *a: calls.append(1) or original(*a)
    search.INCREMENTAL[0] = True
    try:
        beam_search(grid, t, base, allowed_cells(grid, None, base), 6, 8, np.random.default_rng(0))
        assert not calls
        beam_search(grid, t, base, allowed_cells(grid, None, base), 6, 8, np.random.default_rng(0), allow_revisit=True)
        assert calls  # revisits take the general kernel
    finally:
        search._beam_kernel = original
        search.INCREMENTAL[0] = was


def test_incremental_is_the_default():
    """The guarded incremental beam plans by default (it gives the reference's plans)."""
    assert search.INCREMENTAL[0] is True
