"""Compiled routes give the bits of the numpy code they replace.

bapp.beliefs.mean_field_round runs a round's paths through a numba kernel and hands back to the
numpy route (bapp.belief.posteriors) only the paths it declines. It may not change a result:
the planners break ties within a relative 1e-9, and a moved last bit could move one.
"""

from __future__ import annotations

import numpy as np
import pytest

from bapp import beliefs
from bapp.belief import ImpossibleOutcome

# numpy has vectorised float64 exp and log only with AVX-512; there its last bits may differ
# from the C library's, which the kernel calls
_AVX512 = bool(np._core._multiarray_umath.__cpu_features__.get("AVX512F", False))


def _same(a, b):
    if _AVX512:
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-300)
    else:
        assert np.array_equal(a, b, equal_nan=True)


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
