import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from bapp.belief import ImpossibleOutcome, update
from bruteforce import distinct_counts, layouts_posterior


def _random_case(rng, shape=(4, 4), max_cells=10, revisit=True):
    rows, cols = shape
    belief = rng.random(shape)
    lam = rng.random(shape)
    gamma = rng.random() * 0.6
    k = int(rng.integers(1, max_cells + 1))
    flat = rng.choice(rows * cols, size=k, replace=False)
    if revisit and rng.random() < 0.5:
        flat = np.concatenate([flat, rng.choice(flat, size=int(rng.integers(1, 4)))])
        rng.shuffle(flat)
    cells = np.stack([flat // cols, flat % cols], axis=1)
    return belief, lam, gamma, cells, flat


@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
@pytest.mark.parametrize("seed", range(60))
def test_update_equals_brute_force_bayes(seed, failure_model):
    rng = np.random.default_rng(seed)
    belief, lam, gamma, cells, flat = _random_case(rng)
    uniq, n = distinct_counts(flat)
    S, post0, post1 = layouts_posterior(belief.ravel()[uniq], lam.ravel()[uniq], gamma, n, failure_model)
    for failed, post in ((False, post0), (True, post1)):
        new = update(belief, cells, failed, lam, gamma, failure_model=failure_model)
        np.testing.assert_allclose(new.ravel()[uniq], post, rtol=0, atol=1e-12)
        off = np.ones(belief.size, bool)
        off[uniq] = False
        np.testing.assert_array_equal(new.ravel()[off], belief.ravel()[off])


def test_update_scalar_lethality_equals_constant_map():
    rng = np.random.default_rng(7)
    belief, _, gamma, cells, _ = _random_case(rng)
    a = update(belief, cells, True, 0.8, gamma)
    b = update(belief, cells, True, np.full(belief.shape, 0.8), gamma)
    np.testing.assert_array_equal(a, b)


def test_update_does_not_mutate_input():
    belief = np.full((3, 3), 0.5)
    keep = belief.copy()
    update(belief, np.array([[0, 0], [0, 1]]), True, 0.9, 0.1)
    np.testing.assert_array_equal(belief, keep)


def test_return_clears_and_failure_raises_single_cell():
    b = np.full((1, 2), 0.5)
    ret = update(b, np.array([[0, 1]]), False, 0.9, 0.1)
    fail = update(b, np.array([[0, 1]]), True, 0.9, 0.1)
    # one cell: P(h | returned) = 0.5*0.1 / (0.5*0.1 + 0.5*0.9)
    assert ret[0, 1] == pytest.approx(0.1, abs=1e-15)
    assert fail[0, 1] == pytest.approx(0.9, abs=1e-15)


def test_fixed_points_zero_and_one():
    b = np.array([[0.0, 1.0, 0.4]])
    cells = np.array([[0, 0], [0, 1], [0, 2]])
    for failed in (False, True):
        new = update(b, cells, failed, 0.5, 0.1)
        assert new[0, 0] == 0.0 and new[0, 1] == 1.0


def test_impossible_outcomes_are_errors_not_nan():
    b = np.array([[1.0, 0.3]])
    with pytest.raises(ImpossibleOutcome):
        update(b, np.array([[0, 0]]), False, 1.0, 0.1)  # returned over a certain lethal hazard
    with pytest.raises(ImpossibleOutcome):
        update(np.array([[0.0, 0.3]]), np.array([[0, 0]]), True, 0.9, 0.0)  # failure cannot happen


def test_near_certain_return_keeps_precision():
    # S = 1 - 1e-13: the failure posterior must still be the exact Bayes answer
    b = np.array([[1e-13, 0.5]])
    new = update(b, np.array([[0, 0]]), True, 1.0, 0.0)
    assert new[0, 0] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(belief=np.full((2, 2), 1.5)), "belief"),
        (dict(belief=np.full(4, 0.5)), "belief"),
        (dict(cells=np.zeros((0, 2), int)), "empty"),
        (dict(cells=np.array([[2, 0]])), "inside"),
        (dict(cells=np.array([[0, -1]])), "inside"),
        (dict(cells=np.array([0, 1])), "shape"),
        (dict(lethality=1.2), "lethality"),
        (dict(lethality=np.full((3, 3), 0.5)), "lethality"),
        (dict(malfunction=1.0), "malfunction"),
        (dict(malfunction=-0.1), "malfunction"),
        (dict(failed="yes"), "failed"),
    ],
)
def test_update_rejects_bad_input(kwargs, match):
    args = dict(belief=np.full((2, 2), 0.5), cells=np.array([[0, 0]]), failed=True, lethality=0.9, malfunction=0.1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        update(**args)


@settings(max_examples=200, deadline=None)
@given(
    belief=hnp.arrays(np.float64, (3, 3), elements=st.floats(0, 1)),
    lam=st.floats(0, 1, exclude_max=True),
    gamma=st.floats(0, 1, exclude_max=True),
    failed=st.booleans(),
    flat=st.lists(st.integers(0, 8), min_size=1, max_size=9),
)
def test_update_properties(belief, lam, gamma, failed, flat):
    cells = np.array([[c // 3, c % 3] for c in flat])
    with np.errstate(all="raise"):
        try:
            new = update(belief, cells, failed, lam, gamma)
        except ImpossibleOutcome:
            return
    assert np.all(np.isfinite(new)) and np.all((new >= 0) & (new <= 1))


def test_logloss_by_hand():
    from bapp.belief import logloss
    b = np.array([[0.5, 0.9], [0.0, 1.0]])
    x = np.array([[1, 0], [1, 1]])
    # cells: -ln 0.5, -ln 0.1, -ln 1e-12 (clipped), -ln(1 - 1e-12)
    want = (np.log(2) + np.log(10) + 12 * np.log(10) - np.log1p(-1e-12)) / 4
    assert logloss(b, x) == pytest.approx(want, rel=1e-12)
    assert logloss(np.array([0.0, 1.0]), np.array([0, 1])) == pytest.approx(1e-12, rel=1e-3)


def test_per_path_differs_from_per_step_and_revisits_do_not_add_malfunction():
    b = np.full((1, 3), 0.5)
    once = np.array([[0, 1]])
    thrice = np.array([[0, 1], [0, 2], [0, 1], [0, 2]])
    # per_path: a safe cell's visits cost nothing, so a return teaches the same whatever the
    # visit count of a lambda-0 cell; per_step: each step on it could have failed
    lam = np.array([[0.9, 0.0, 0.0]])
    a = update(b, once, False, lam, 0.3, failure_model="per_path")
    c = update(b, thrice, False, lam, 0.3, failure_model="per_path")
    np.testing.assert_allclose(a[0, 1], 0.5, atol=1e-15)
    np.testing.assert_allclose(c[0, 1:], 0.5, atol=1e-15)
    s = update(b, thrice, False, lam, 0.3, failure_model="per_step")
    assert np.all(s[0, 1:] > 0.5)  # a hazard (lambda 0) is no risk, a safe cell a 30 % risk per step
    with pytest.raises(ValueError, match="failure_model must be one of per_step, per_path"):
        update(b, once, False, lam, 0.3, failure_model="per_trip")
