"""Compiled routes give the bits of the numpy or cell-by-cell code they replace.

bapp.model.beliefs.mean_field_round runs a round's paths through a numba kernel and hands back to the
numpy route (bapp.belief.posteriors) only the paths it declines; the cell tables' loop takes
once what does not change from cell to cell; the be_prior tables' Prelec weighting is a loop
instead of numpy's array operations. None may change a result: the planners break ties within
a relative 1e-9, and a moved last bit could move one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from bapp.model import beliefs
from bapp import information
from bapp.belief import ImpossibleOutcome
from bapp.entropy import prelec, prelec_beta

# numpy has vectorised float64 exp and log only with AVX-512; there its last bits may differ
# from the C library's, which the kernel calls
_AVX512 = bool(np._core._multiarray_umath.__cpu_features__.get("AVX512F", False))


def _same(a, b):
    if _AVX512:
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-300)
    else:
        assert np.array_equal(a, b, equal_nan=True)


def _same_weight(a, b, alpha):
    """As _same, for Prelec weights w = exp(-y), y = beta (-ln p)^alpha. With AVX-512 numpy's
    log, power and exp each round differently from the C library's; the power scales the
    relative error of -ln p by alpha and exp turns y's relative error into w's, times y = -ln w.
    So the two may differ by a few ulp times (alpha + 2) (1 + |ln w|) (512 ulp seen at
    w = 8e-212), not by a fixed 1e-13."""
    if not _AVX512:
        assert np.array_equal(a, b, equal_nan=True)
        return
    assert np.isfinite(a).all() and np.isfinite(b).all()
    with np.errstate(divide="ignore"):
        y = np.where(b > 0, -np.log(np.where(b > 0, b, 1.0)), 0.0)
    tol = 4 * np.finfo(float).eps * (1 + (alpha + 2) * y) * b
    np.testing.assert_array_less(np.abs(a - b), tol + 1e-300)


def _random_round(rng, it):
    n = int(rng.integers(4, 60))
    kind = it % 5
    b = rng.uniform(0, 1, n)
    if kind == 1:
        b = 10.0 ** rng.uniform(-300, 0, n)  # tiny priors: the log-space survival
    elif kind == 2:
        b = 1 - 10.0 ** rng.uniform(-17, 0, n)  # near-certain hazards
    elif kind >= 3:
        b[rng.random(n) < 0.2] = 0.0
        b[rng.random(n) < 0.2] = 1.0
    lam = (rng.choice([0.7, 0.9, 1.0, 0.0, 1e-300, 1 - 1e-16], size=n) if it % 2
           else np.full(n, rng.uniform(0, 1)))
    R = int(rng.integers(1, 12))
    # lengths beyond ROUND_KERNEL_MAX (64) now and then, repeated cells always likely
    paths = [rng.integers(0, n, size=int(rng.integers(0, 90 if it % 7 == 0 else 20))) for _ in range(R)]
    failed = rng.random(R) < 0.5
    gammas = rng.choice([0.0, 0.01, 0.1, 0.5, 1e-300, 1 - 1e-12], size=R)
    return b, lam, paths, failed, gammas, ("per_path" if it % 3 == 0 else "per_step")


def _run(fn, b, lam, paths, failed, gammas, fm):
    b = b.copy()
    try:
        return b, fn(b, paths, failed, lam, gammas, fm), None
    except ImpossibleOutcome as exc:
        return b, None, str(exc)


def test_the_compiled_round_is_the_numpy_round_bit_for_bit(monkeypatch):
    declined = []
    real = beliefs._path_update
    monkeypatch.setattr(beliefs, "_path_update", lambda *a: declined.append(1) or real(*a))
    rng = np.random.default_rng(20261218)
    raised = paths_total = kernel_declined = 0
    for it in range(1500):
        b, lam, paths, failed, gammas, fm = _random_round(rng, it)
        n_before = len(declined)
        kb, kt, ke = _run(beliefs.mean_field_round, b, lam, paths, failed, gammas, fm)
        n_kernel_declined = len(declined) - n_before
        nb, nt, ne = _run(beliefs._mean_field_round_numpy, b, lam, paths, failed, gammas, fm)
        assert ke == ne  # the same outcome refused, with the same message
        _same(kb, nb)  # the paths before a refused one are applied on both routes
        if ke is None:
            assert np.array_equal(kt, nt)
        raised += ke is not None
        paths_total += sum(1 for p in paths if p.size)
        kernel_declined += n_kernel_declined
    assert raised >= 20  # impossible outcomes were met (lethality 1 and certain hazards)
    assert 0 < kernel_declined < 0.3 * paths_total  # the kernel took most paths, numpy the rest


def test_the_kernel_declines_long_paths_and_keeps_the_order_of_the_round():
    rng = np.random.default_rng(3)
    n = 200
    b0 = rng.uniform(0.05, 0.95, n)
    lam = np.full(n, 0.8)
    # one long path (numpy route) between short ones on the same cells: the order matters
    paths = [np.arange(10), np.arange(100), np.arange(5, 15), np.array([], dtype=np.int64)]
    failed = [True, False, True, False]
    gammas = [0.01, 0.01, 0.0, 0.1]
    b1, b2 = b0.copy(), b0.copy()
    t1 = beliefs.mean_field_round(b1, paths, failed, lam, gammas)
    t2 = beliefs._mean_field_round_numpy(b2, paths, failed, lam, gammas)
    _same(b1, b2)
    assert np.array_equal(t1, np.arange(100)) and np.array_equal(t2, t1)
    assert not np.array_equal(b1[:15], b0[:15])


@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
def test_the_compiled_round_is_the_numpy_round_on_deep_survivals(failure_model):
    # a cell visited again and again by a near-certain malfunction: survivals from 1e-12 down
    # past 1e-300, across the kernel's switch between p a / s and its log-space form
    for k in range(1, 60):
        for p0 in (1 - 1e-16, 1 - 1e-13, 0.5, 1e-3):
            for lam0 in (1.0, 1 - 1e-16, 0.999):
                b = np.array([p0, 0.3, 0.6])
                lam = np.array([lam0, 0.5, 0.5])
                paths = [np.array([0] * k + [1]), np.array([2, 0])]
                for failed in ([False, True], [True, False]):
                    kb, _, ke = _run(beliefs.mean_field_round, b, lam, paths, failed, [1 - 1e-12, 0.1], failure_model)
                    nb, _, ne = _run(beliefs._mean_field_round_numpy, b, lam, paths, failed, [1 - 1e-12, 0.1],
                                     failure_model)
                    assert ke == ne
                    _same(kb, nb)


def test_the_compiled_round_takes_numpys_branch_for_equal_terms():
    # p = 1/2 and lambda = gamma: both terms of the survival's logaddexp are equal (its own branch)
    assert np.log(0.5) == np.log1p(-0.5)
    for k in (2, 3, 5):
        b = np.array([0.5, 0.5])
        for failed in ([False], [True]):
            kb, _, _ = _run(beliefs.mean_field_round, b, np.full(2, 0.5), [np.array([0] * k)], failed, [0.5], "per_step")
            nb, _, _ = _run(beliefs._mean_field_round_numpy, b, np.full(2, 0.5), [np.array([0] * k)], failed, [0.5],
                            "per_step")
            _same(kb, nb)


def test_a_round_refuses_mismatched_lists_and_takes_what_the_kernel_cannot():
    b = np.full(10, 0.5)
    with pytest.raises(ValueError, match="3 paths, 2 outcomes and 3 malfunctions"):
        beliefs.mean_field_round(b, [np.arange(2)] * 3, [True, False], np.full(10, 0.5), [0.1] * 3)
    # a strided belief view goes through numpy, and a cell outside the map raises as before
    big = np.full(20, 0.5)
    view = big[::2]
    beliefs.mean_field_round(view, [np.arange(3)], [True], np.full(10, 0.9), [0.0])
    assert np.all(big[[0, 2, 4]] > 0.5) and np.all(big[6::2] == 0.5) and np.all(big[1::2] == 0.5)
    with pytest.raises(IndexError):
        beliefs.mean_field_round(np.full(10, 0.5), [np.array([3, 10])], [True], np.full(10, 0.9), [0.0])


def _random_probabilities(rng, n, kind, lowest, certain):
    """n probabilities: uniform (kind 0, 3), down to 10**lowest (1), within 1e-17 of 1 (2), and
    a fraction `certain` of exact zeros and of exact ones."""
    p = rng.uniform(0, 1, n)
    if kind == 1:
        p = 10.0 ** rng.uniform(lowest, 0, n)
    elif kind == 2:
        p = 1 - 10.0 ** rng.uniform(-17, 0, n)
    p[rng.random(n) < certain] = 0.0
    p[rng.random(n) < certain] = 1.0
    return p


@njit(cache=False)
def _fill_tables_ref(p, log1m_lam, log1m_gamma, code, alpha, beta, log_s1, ent_p, ent_p0, r, q, cterm):
    # the cell-by-cell loop _fill_tables replaced, from the scalar kernels it still shares:
    # the reference it must reproduce bit for bit
    b = math.exp(log1m_gamma)
    for c in range(p.shape[0]):
        la = log1m_lam[c]
        pc = p[c]
        log_s1[c], s = information._log_survival(pc, la, log1m_gamma)
        ent_p[c] = information._ent(pc, code, alpha, beta)
        if s > 0.0:
            a = math.exp(la)
            ent_p0[c] = information._ent(information._posterior(pc, pc * a / s), code, alpha, beta)
            r[c] = a / s
            q[c] = b / s
        else:
            ent_p0[c] = 0.0
            r[c] = 0.0
            q[c] = 0.0
        lp = math.log(pc) if pc > 0.0 else 0.0
        lq = math.log1p(-pc) if pc < 1.0 else 0.0
        cterm[c] = pc * r[c] * lp + (1.0 - pc) * q[c] * lq


def test_the_cell_tables_loop_is_the_cell_by_cell_loop_bit_for_bit():
    rng = np.random.default_rng(7)
    for it in range(800):
        n = int(rng.integers(1, 200))
        p = _random_probabilities(rng, n, it % 4, lowest=-320, certain=0.1)
        # runs of one lethality (the loop reuses its terms) and changes between cells
        lam = (rng.choice([0.0, 0.7, 0.9, 1.0, 1e-300, 1 - 1e-16], size=n) if it % 2
               else np.repeat(rng.choice([0.7, 1.0, 0.0], size=3), -(-n // 3))[:n])
        with np.errstate(divide="ignore", under="ignore"):
            l1 = np.log1p(-lam)
        g = float(rng.choice([0.0, 0.01, 0.1, 1e-300, 1 - 1e-12]))
        lg = float(np.log1p(-g)) if it % 3 else 0.0
        code = it % 2
        alpha = float(rng.choice([0.25, 0.5, 1.0, 2.0, 5.0]))
        beta = float(prelec_beta(alpha))
        out = []
        for fill in (information._fill_tables, _fill_tables_ref):
            arrays = [np.empty(n) for _ in range(6)]
            fill(p, l1, lg, code, alpha, beta, *arrays)
            out.append(np.array(arrays))
        assert np.array_equal(out[0], out[1], equal_nan=True)
        assert np.array_equal(np.signbit(out[0]), np.signbit(out[1]))


@pytest.mark.parametrize("threads", [1, 2])
def test_stacked_tables_are_the_tables_get_computes(threads):
    rng = np.random.default_rng(11)
    belief = rng.uniform(0.01, 0.99, 400)
    lam = np.full(400, 0.9)
    keys = [(g, obj, a, fm) for g in (0.0, 0.05) for obj, a in (("shannon", 1.0), ("be_prior", 0.5), ("be_prior", 2.0))
            for fm in ("per_step", "per_path")]
    fields = ("p", "log_s1", "ent_p0", "r", "q", "cterm")
    cache = information.TableCache()
    cached = cache.get(belief, lam, *keys[3])  # one already cached: copied in, not made again
    tabs, log_paths = cache.stacked(belief, lam, keys, threads=threads)
    assert tabs.shape == (len(keys), 6, 400) and len(cache._tables) == len(keys)
    assert cache.get(belief, lam, *keys[3]) is cached
    fresh = information.TableCache()
    for g, k in enumerate(keys):
        want = fresh.get(belief, lam, *k)
        for j, field in enumerate(fields):
            assert np.array_equal(tabs[g, j], getattr(want, field))
        assert log_paths[g] == want.log_path
        got = cache.get(belief, lam, *k)  # served from the cache: the stacked rows themselves
        for field in fields + ("ent_p", "log1m_lam"):
            assert np.array_equal(getattr(got, field), getattr(want, field))
        if g != 3:
            assert np.shares_memory(got.log_s1, tabs)
    # another belief array starts the cache afresh
    cache.stacked(belief.copy(), lam, keys[:2], threads=threads)
    assert len(cache._tables) == 2


def test_the_prelec_loop_is_numpys_prelec():
    rng = np.random.default_rng(5)
    alphas = [0.05, 0.25, 0.5, 0.7, 1.5, 2.0, 3.0, 5.0, 1937.0, 2000.0, 1e4]  # 0.5 and 2: numpy's fast powers
    for it in range(1200):
        n = int(rng.integers(1, 300))
        p = _random_probabilities(rng, n, it % 4, lowest=-323, certain=0.05)
        alpha = float(alphas[it % len(alphas)] if it % 3 else rng.uniform(0.01, 10))
        out = np.empty(n)
        information._prelec_into(p, alpha, float(prelec_beta(alpha)), out)
        _same_weight(out, prelec(p, alpha), alpha)
    # and the tables built on it are the tables built on numpy's weighting
    p = rng.uniform(0, 1, 500)
    lam = np.full(500, 0.8)
    for alpha in (0.5, 2.0, 0.3):
        t = information._tables_unchecked(p, lam, 0.01, "be_prior", alpha)
        _same_weight(t.p, prelec(p, alpha), alpha)


def test_the_batch_choice_is_the_sweep_loop_over_beats():
    from bapp.model import search
    from bapp.model.planners import _beats
    from bapp.model.search import TIE_REL

    rng = np.random.default_rng(13)
    R, A = 400, 7
    base = rng.choice([0.0, 1.0, -2.0, 3e-7, 5.0], size=(R, 1))
    # candidates within, at and beyond the tie tolerance of each other, and exact ties
    rel = rng.choice([0.0, 0.3, 0.999, 1.0, 1.001, 3.0, -0.5, -2.0], size=(R, A)) * TIE_REL
    scores = base * (1.0 + rel) + np.where(base == 0.0, rel, 0.0)
    scores[::17] = scores[::17, :1]  # every candidate of a robot the same
    scores[5::17] = 0.0  # ... and all zero: an exact tie at the tolerance (0 > 0 is false)
    for one in (0, 3, A - 1):
        best = np.empty(R, dtype=np.int64)
        decisive = np.empty(R, dtype=np.bool_)
        search._choose(scores, one, TIE_REL, best, decisive)
        for i in range(R):
            b = None
            for k in range(A):
                if b is None or _beats(scores[i, k], scores[i, b], TIE_REL):
                    b = k
            assert best[i] == b
            assert decisive[i] == _beats(scores[i, b], scores[i, one], TIE_REL)
    assert 0 < decisive.sum() < R and len(set(best.tolist())) > 3  # the cases are mixed


def test_a_rounds_regions_are_rows_of_one_mask_the_kernel_takes_as_it_is():
    from bapp.model import team
    from bapp.model.planners import _rows_of_one
    from bapp.model.search import Grid

    grid = Grid(60, 60)
    labels = team.sectors((60, 60), (30, 30), 12)
    frame = team.round_frame(grid, labels, (30, 30), range(12), 6)
    rows = frame.allowed_rows(list(range(12)))
    for j in range(12):
        assert np.array_equal(rows[j], frame.allowed(j))
    assert _rows_of_one([rows[j] for j in range(12)]) is rows
    assert _rows_of_one([rows[j] for j in (1, 0) + tuple(range(2, 12))]) is None  # out of order
    assert _rows_of_one([rows[j] for j in range(11)]) is None  # not every row
    assert _rows_of_one([rows[j].copy() for j in range(12)]) is None
    assert _rows_of_one([frame.allowed(j) for j in range(12)]) is None
