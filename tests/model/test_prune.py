"""Two-pass scoring of a beam step (issue 22): brackets, pruning, and the selection over what
is left (bapp.model.search._bracket, _prune, _floor_of_top, _repeats, _by_score, _select_live).

The incremental beam brackets each candidate from the first eight terms of its series, rules
out those that cannot reach the tie group of the last candidate kept, and computes the series
for the rest only. Each piece is checked here against a brute-force or reference version, and
the beam with pruning against the beam without it and against the full-path kernel.
"""

from __future__ import annotations

import numpy as np
import pytest

from bapp.model import search
from bapp.information import SERIES_TERMS, _closed_form, _series_row, _tables_unchecked
from bapp.model.search import (_RANK_MAX, Grid, _bracket, _by_score, _floor_of_top, _prune, _repeats, _select_fast, _select_live,
                         _select_scratch, allowed_cells, beam_search)


def _select_all(score, hashes, W, noise):
    n = score.shape[0]
    sel, sh = np.empty(W, dtype=np.int64), np.empty(W, dtype=np.int64)
    k = _select_fast(score, hashes, n, search.TIE_REL, noise, np.empty(n), sel, sh, W)
    return sel[:k].copy(), sh[:k].copy()


def _select_some(score, hashes, live, n_live, W, noise):
    n = score.shape[0]
    sel, sh = np.empty(W, dtype=np.int64), np.empty(W, dtype=np.int64)
    k = _select_live(score, hashes, live, n_live, search.TIE_REL, noise, np.empty(n), sel, sh, W, -1.0,
                     _select_scratch(n, W), 1)
    return sel[:k].copy(), sh[:k].copy()


def _step(rng, kind):
    """A step's candidates: scores, hashes with repeats (a repeated cell set scores the same
    up to rounding) and brackets around the scores of varied width."""
    n = int(rng.integers(2, 520))
    W = int(rng.integers(1, 80))
    if kind == 0:
        score = rng.random(n)
    elif kind == 1:  # few values: large tie groups
        score = rng.integers(0, 5, n) * 0.2 + rng.uniform(-1e-11, 1e-11, n)
    elif kind == 2:  # a chain of near-ties around the tolerance
        score = 1.0 - np.cumsum(rng.uniform(0.2e-9, 1.5e-9, n))[rng.permutation(n)]
    else:  # gains of long paths: tiny, spread over decades, with zeros
        score = np.where(rng.random(n) < 0.2, 0.0, 10.0 ** rng.uniform(-12, -1, n))
    hashes = rng.integers(1, 2**62, n)
    rep = rng.random(n) < float(rng.choice([0.0, 0.1, 0.4]))
    for j in np.flatnonzero(rep)[1:]:  # a repeat of an earlier candidate: its hash and its score
        i = int(rng.integers(0, j))
        hashes[j] = hashes[i]
        score[j] = score[i] * (1.0 + float(rng.choice([0.0, 2e-16, -2e-16])))
    width = float(rng.choice([0.0, 1e-15, 1e-10, 1e-3, 0.3])) * (np.abs(score) + 1e-300)
    lo = score - rng.random(n) * width
    hi = score + rng.random(n) * width
    return score, hashes, lo, hi, W


def _repeat_count(hashes):
    return int(hashes.shape[0] - np.unique(hashes).shape[0])


@pytest.mark.parametrize("seed", range(60))
def test_selection_after_pruning_is_the_selection_of_all(seed):
    """Whatever the brackets (exact, tight, loose), pruning keeps every candidate the selection
    of all keeps, in the same order: the scores of the pruned ones are never read (they are
    set to NaN here)."""
    rng = np.random.default_rng(7000 + seed)
    score, hashes, lo, hi, W = _step(rng, seed % 4)
    n = score.shape[0]
    noise = rng.random(max(n, 8))
    live = np.empty(n, dtype=np.int64)
    dups = _repeat_count(hashes)
    for extra in (0, int(rng.integers(1, 20))):  # D itself, or any bound above it
        n_live = _prune(lo, hi, n, W, search.TIE_REL, live, dups + extra)
        assert 1 <= n_live <= n and np.all(np.diff(live[:n_live]) > 0)
        hidden = np.full(n, np.nan)
        hidden[live[:n_live]] = score[live[:n_live]]
        got = _select_some(hidden, hashes, live, n_live, W, noise)
        want = _select_all(score, hashes, W, noise)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_pruning_rules_out_most_candidates_of_tight_brackets():
    """Not a vacuous guard: with brackets of 1e-10 relative width and no repeats, only
    candidates near the top W stay."""
    rng = np.random.default_rng(3)
    score = rng.random(500)
    lo, hi = score * (1 - 1e-10), score * (1 + 1e-10)
    live = np.empty(500, dtype=np.int64)
    n_live = _prune(lo, hi, 500, 64, search.TIE_REL, live, 0)
    assert n_live == 64  # distinct scores, brackets far narrower than their gaps
    assert set(live[:64]) == set(np.argsort(-score)[:64])


def test_the_repeat_count_is_needed():
    """A mutant that ignores repeats (D = 0) prunes a candidate the selection keeps: the
    W best brackets belong to one cell set, so only one of them counts."""
    n, W = 40, 4
    score = np.linspace(1.0, 0.5, n)
    hashes = np.arange(1, n + 1, dtype=np.int64)
    hashes[:W] = 99  # the top four are one cell set
    score[:W] = 1.0
    lo, hi = score.copy(), score.copy()
    live = np.empty(n, dtype=np.int64)
    noise = np.random.default_rng(0).random(n)
    want = _select_all(score, hashes, W, noise)
    n_ok = _prune(lo, hi, n, W, search.TIE_REL, live, _repeat_count(hashes))
    assert np.array_equal(_select_some(score, hashes, live, n_ok, W, noise)[0], want[0])
    n_bad = _prune(lo, hi, n, W, search.TIE_REL, live, 0)
    assert not np.array_equal(_select_some(score, hashes, live, n_bad, W, noise)[0], want[0])


def test_pruning_declines_on_bounds_that_are_not_numbers():
    lo, hi = np.linspace(0, 1, 100), np.linspace(0, 1, 100) + 1e-9
    live = np.empty(100, dtype=np.int64)
    for bad in ("lo_nan", "lo_inf", "hi_nan"):
        a, b = lo.copy(), hi.copy()
        (a if bad.startswith("lo") else b)[17] = np.inf if bad == "lo_inf" else np.nan
        assert _prune(a, b, 100, 10, search.TIE_REL, live, 0) == 100
    assert _prune(lo, hi, 100, 99, search.TIE_REL, live, 1) == 100  # W + D >= n: nothing to rule out


@pytest.mark.parametrize("seed", range(20))
def test_floor_of_top(seed):
    """At least k values at or above theta, and theta at most 1/4000 of the range below the
    k-th largest (12 halvings)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 600))
    a = rng.random(n) if seed % 3 else np.round(rng.random(n), 1)  # with ties
    if seed % 5 == 0:
        a[:] = 0.25
    for k in {1, n, int(rng.integers(1, n + 1))}:
        theta = _floor_of_top(a, n, k)
        kth = np.sort(a)[::-1][k - 1]
        assert np.count_nonzero(a >= theta) >= k
        assert kth - (a.max() - a.min()) / 4000 <= theta <= kth


@pytest.mark.parametrize("seed", range(12))
def test_by_score_orders_highest_first(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, _RANK_MAX + 1))
    c = rng.random(600)
    if seed % 3 == 0:
        c = np.round(c, 1)  # ties
    if seed % 4 == 1:
        c[rng.random(600) < 0.3] = 0.0
        c[rng.random(600) < 0.1] = -0.0
    live = np.sort(rng.choice(600, n, replace=False))
    order = np.full(n, -1, dtype=np.int64)
    assert _by_score(c, live, n, order, np.empty(n))
    assert np.array_equal(np.sort(order), live)  # a permutation of the live candidates
    assert np.all(np.diff(c[order]) <= 0)
    c[live[n // 2]] = np.nan
    assert not _by_score(c, live, n, order, np.empty(n))


def test_repeats_counts_repeated_cell_sets_of_shared_parents():
    rng = np.random.default_rng(4)
    for _ in range(50):
        n, W = int(rng.integers(1, 300)), 40
        parent = rng.integers(0, W, n)
        shared = rng.random(W) < 0.3
        hashes = rng.integers(1, 2**62, n)
        kids = np.flatnonzero(shared[parent])
        for j in kids[1:]:
            if rng.random() < 0.5:
                hashes[j] = hashes[kids[int(rng.integers(0, np.searchsorted(kids, j)))]]
        table, stamp = np.empty(1024, dtype=np.int64), np.zeros(1024, dtype=np.int64)
        want = _repeat_count(hashes[kids]) if kids.size else 0
        assert _repeats(hashes, parent, n, shared, table, stamp, 3) == want
        assert _repeats(hashes, parent, n, shared, table, stamp, 4) == want  # a new stamp: a fresh table


@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
def test_bracket_holds_the_closed_form(failure_model, hard_map):
    """lo <= closed form <= hi for one-cell extensions of random paths on hard maps (known
    cells, equal beliefs, lethality near 1), wherever the series may score them (x < 0.75),
    and the bracket is tight where the series converges fast (what makes pruning pay)."""
    rng = np.random.default_rng(21)
    used, tight = 0, []
    for case in range(80):
        n = 100
        belief, lam = hard_map(rng, case, n)
        objective = "be_prior" if case % 3 == 0 else "shannon"
        t = _tables_unchecked(belief, lam, float(rng.uniform(0.001, 0.3)), objective, float(rng.uniform(0.4, 2)),
                              failure_model)
        rows = np.zeros((n, SERIES_TERMS))
        rhos = np.array([_series_row(t.p[c], t.r[c], t.q[c], rows[c]) for c in range(n)])
        for T in (1, 2, 4, 9, 20):
            path = rng.choice(n, size=T + 1, replace=False)
            par, c = path[:T], int(path[T])
            S = float(np.exp(t.log_s1[par].sum() + t.log_path)) * float(np.exp(t.log_s1[c]))
            rho = max(rhos[par].max(), rhos[c])
            x = S * rho
            if not x < 0.75:
                continue
            s0, sc = t.ent_p0[path].sum(), t.cterm[path].sum()
            lo, hi = np.empty(1), np.empty(1)
            _bracket(S, x, -(s0 + sc), rows[par].sum(axis=0)[None, :], 0, rows, c, s0, sc, T + 1, lo, hi, 0)
            ref = _closed_form(path, T + 1, t.log_path, t.log_s1, t.ent_p0, t.cterm, t.p, t.r, t.q)
            assert lo[0] <= ref <= hi[0], (case, T, lo[0], ref, hi[0])
            used += 1
            if x < 0.3 and ref > 1e-6:
                tight.append((hi[0] - lo[0]) / ref)
    assert used >= 150
    assert len(tight) >= 30 and np.median(tight) < 1e-4


def _plans(grid, t, base, allowed, T, W, seed, prune):
    was = search.PRUNE[0]
    search.PRUNE[0] = prune
    try:
        return beam_search(grid, t, base, allowed, T, W, np.random.default_rng(seed))
    finally:
        search.PRUNE[0] = was


@pytest.mark.parametrize("seed", range(8))
def test_beam_with_pruning_is_the_beam_without(seed):
    """Random maps, both objectives and failure models, ties and near-ties, narrow regions:
    the same path and score with pruning and without, and the pruning does rule candidates out
    (the diagnostic counters: candidates made, candidates scored)."""
    rng = np.random.default_rng(900 + seed)
    made = scored = 0
    for case in range(12):
        rows, cols = int(rng.integers(3, 14)), int(rng.integers(3, 14))
        grid = Grid(rows, cols)
        base = int(rng.integers(rows * cols))
        belief = rng.uniform(0, 1, rows * cols)
        if case % 3 == 1:
            belief = np.round(belief, 1)
        if case % 6 == 2:
            belief = 0.5 * (1.0 + 1e-9 * rng.integers(0, 4, rows * cols))
        belief[base] = 0.0
        lam = rng.uniform(0.3, 1.0, rows * cols) if case % 2 else np.full(rows * cols, 0.9)
        fm = "per_path" if case % 4 == 0 else "per_step"
        objective = "be_prior" if case % 2 else "shannon"
        t = _tables_unchecked(belief, lam, float(rng.uniform(0.01, 0.3)), objective, float(rng.uniform(0.3, 1.5)), fm)
        region = None
        if case % 5 == 4:
            rr, cc = np.divmod(np.arange(rows * cols), cols)
            region = (rr > rows // 2).reshape(rows, cols)
        allowed = allowed_cells(grid, region, base)
        T, W = int(rng.integers(2, 20)), int(rng.integers(1, 80))
        before = search.RESCORED.copy()
        on = _plans(grid, t, base, allowed, T, W, seed * 100 + case, True)
        d = search.RESCORED - before
        made, scored = made + d[2], scored + d[3]
        off = _plans(grid, t, base, allowed, T, W, seed * 100 + case, False)
        assert np.array_equal(on[0], off[0]) and on[1] == off[1], case
    assert 0 < scored < made
