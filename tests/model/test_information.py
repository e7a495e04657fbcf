import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from bapp.information import path_gain, path_gains
from bruteforce import distinct_counts, expected_drop

OBJECTIVES = ("shannon", "be_prior", "be_literal")


@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
def test_path_gain_equals_brute_force(seed, objective, failure_model):
    """docs/model.md §2, 4, 10: path_gain (single and batched) equals enumeration over hazard layouts for
    each failure model, with revisits (every third seed) and per-cell lethality; the drop weighs
    both outcomes."""
    rng = np.random.default_rng(seed)
    shape = (4, 4)
    belief, lam = rng.random(shape), rng.random(shape)
    gamma = rng.random() * 0.5
    alpha = float(rng.choice([0.2, 0.5, 0.8, 1.3, 2.0, 4.0]))
    k = int(rng.integers(1, 9))
    flat = rng.choice(16, size=k, replace=False)
    if seed % 3 == 0:  # revisits
        flat = np.concatenate([flat, flat[: int(rng.integers(1, k + 1))]])
    cells = np.stack([flat // 4, flat % 4], 1)
    uniq, n = distinct_counts(flat)
    ref = expected_drop(belief.ravel()[uniq], lam.ravel()[uniq], gamma, n, objective, alpha, failure_model)
    got = path_gain(belief, cells, lam, gamma, objective, alpha, failure_model=failure_model)
    assert got == pytest.approx(ref, abs=1e-12)
    batch = path_gains(belief, cells[None], lam, gamma, objective, alpha, failure_model=failure_model)
    assert batch[0] == pytest.approx(ref, abs=1e-12)


@pytest.mark.parametrize("objective", ["be_prior", "be_literal"])
def test_behavioral_objectives_are_shannon_at_alpha_one(objective):
    rng = np.random.default_rng(3)
    belief = rng.random((5, 5))
    paths = rng.integers(0, 5, size=(200, 7, 2))
    a = path_gains(belief, paths, 0.8, 0.05, "shannon")
    b = path_gains(belief, paths, 0.8, 0.05, objective, 1.0)
    np.testing.assert_array_equal(a, b)


def test_batched_equals_single_and_respects_lengths():
    rng = np.random.default_rng(5)
    belief = rng.random((6, 6))
    paths = rng.integers(0, 6, size=(50, 9, 2))
    lengths = rng.integers(1, 10, size=50)
    for objective, alpha in (("shannon", 1.0), ("be_prior", 0.4), ("be_literal", 2.5)):
        batch = path_gains(belief, paths, 0.9, 0.1, objective, alpha, lengths=lengths)
        single = [path_gain(belief, p[:L], 0.9, 0.1, objective, alpha) for p, L in zip(paths, lengths)]
        np.testing.assert_allclose(batch, single, rtol=0, atol=1e-14)


def test_one_cell_closed_form():
    # one cell, prior p: S = p(1-l) + (1-p)(1-g); gain = H(p) - S H(p0) - (1-S) H(p1)
    p, l, g = 0.3, 0.9, 0.1
    S = p * (1 - l) + (1 - p) * (1 - g)
    H = lambda q: -q * np.log(q) - (1 - q) * np.log(1 - q)  # noqa: E731
    ref = H(p) - S * H(p * (1 - l) / S) - (1 - S) * H(p * l / (1 - S))
    assert path_gain(np.array([[p]]), np.array([[0, 0]]), l, g) == pytest.approx(ref, abs=1e-15)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(objective="kl"), "objective"),
        (dict(alpha=0.0), "alpha"),
        (dict(alpha=-2.0), "alpha"),
        (dict(cells=np.zeros((0, 2), int)), "empty"),
        (dict(cells=np.array([[5, 5]])), "inside"),
        (dict(belief=np.array([[0.5, -0.1]])), "belief"),
        (dict(lethality=np.ones((2, 2))), "lethality"),
        (dict(malfunction=1.0), "malfunction"),
    ],
)
def test_path_gain_rejects_bad_input(kwargs, match):
    args = dict(belief=np.array([[0.5, 0.5]]), cells=np.array([[0, 1]]), lethality=0.9, malfunction=0.1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        path_gain(**args)


def test_path_gains_rejects_bad_shapes():
    b = np.full((3, 3), 0.5)
    with pytest.raises(ValueError, match="paths"):
        path_gains(b, np.zeros((4, 2), int), 0.9, 0.1)
    with pytest.raises(ValueError, match="lengths"):
        path_gains(b, np.zeros((4, 3, 2), int), 0.9, 0.1, lengths=[1, 2, 3, 4, 5][:4][::-1] + [0])


@settings(max_examples=300, deadline=None)
@given(
    belief=hnp.arrays(np.float64, (3, 3), elements=st.floats(0, 1)),
    lam=st.floats(0, 1, exclude_max=True),
    gamma=st.floats(0, 1, exclude_max=True),
    alpha=st.floats(0.05, 5),
    flat=st.lists(st.integers(0, 8), min_size=1, max_size=12),
)
# found by hypothesis in a fresh clone (numpy 2.4: log1p of a subnormal reports an underflow)
@example(belief=np.full((3, 3), 0.5), lam=5e-324, gamma=0.0, alpha=1.0, flat=[0])
def test_gain_properties(belief, lam, gamma, alpha, flat):
    cells = np.array([[c // 3, c % 3] for c in flat])
    with np.errstate(all="raise"):
        shannon = path_gain(belief, cells, lam, gamma, "shannon")
        others = [path_gain(belief, cells, lam, gamma, o, alpha) for o in ("be_prior", "be_literal")]
    assert np.isfinite(shannon) and shannon >= -1e-12  # expected entropy drop is never negative
    assert all(np.isfinite(v) for v in others)
    # the Shannon gain never exceeds the entropy of the path's cells
    from bapp.entropy import shannon as H
    assert shannon <= H(belief.ravel()[np.unique(np.array(flat))]).sum() + 1e-12



@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize("alpha", [0.25, 0.6, 2.0])
def test_certain_cells_carry_no_information(objective, alpha):
    """A cell whose belief is exactly 1 (or 0) keeps it whatever the outcome, so its term is 0.
    be_literal used to take its posterior as 1 - 1 ulp, whose behavioral entropy is large
    (-0.248 nats for one cell visited twice at lambda = 0.0723, alpha = 0.25)."""
    for lam in np.linspace(0.01, 0.99, 60):
        for cells in ([[0, 0]], [[0, 0], [0, 0]], [[0, 0], [0, 0], [0, 0]]):
            for p in (0.0, 1.0):
                # 0 up to the rounding of the closed form (~1e-16); the bug was 0.1 to 0.3
                assert abs(path_gain(np.array([[p]]), np.array(cells), lam, 0.05, objective, alpha)) <= 1e-14
    belief = np.array([[1.0, 0.3, 0.0]])
    lam = np.array([[0.3187, 0.8, 0.5]])
    for flat in ([0, 1, 2], [1, 0], [0, 1, 0, 2]):
        uniq, n = distinct_counts(np.array(flat))
        ref = expected_drop(belief.ravel()[uniq], lam.ravel()[uniq], 0.05, n, objective, alpha)
        cells = np.stack([np.zeros(len(flat), dtype=int), np.array(flat)], 1)
        assert path_gain(belief, cells, lam, 0.05, objective, alpha) == pytest.approx(ref, abs=1e-12)



def test_failure_models_differ_and_per_step_is_the_default():
    rng = np.random.default_rng(7)
    belief = rng.random((4, 4))
    cells = np.array([[0, 0], [0, 1], [1, 1], [1, 2]])
    step = path_gain(belief, cells, 0.8, 0.1)
    assert path_gain(belief, cells, 0.8, 0.1, failure_model="per_step") == step
    per_path = path_gain(belief, cells, 0.8, 0.1, failure_model="per_path")
    assert abs(per_path - step) > 1e-3
    # with gamma = 0 the two models are one and the same
    assert path_gain(belief, cells, 0.8, 0.0, failure_model="per_path") == pytest.approx(
        path_gain(belief, cells, 0.8, 0.0), abs=1e-15)


def test_one_cell_per_path_by_hand():
    # one cell under per_path: S = (1-g)(p(1-l) + 1 - p); a failure is a malfunction or the hazard
    p, l, g = 0.3, 0.9, 0.1
    S = (1 - g) * (p * (1 - l) + 1 - p)
    H = lambda q: -q * np.log(q) - (1 - q) * np.log(1 - q)  # noqa: E731
    p0 = p * (1 - l) * (1 - g) / S
    p1 = p * (1 - (1 - l) * (1 - g)) / (1 - S)
    ref = H(p) - S * H(p0) - (1 - S) * H(p1)
    assert path_gain(np.array([[p]]), np.array([[0, 0]]), l, g, failure_model="per_path") == pytest.approx(ref, abs=1e-15)


def test_path_gain_rejects_an_unknown_failure_model():
    with pytest.raises(ValueError, match="failure_model"):
        path_gain(np.array([[0.5, 0.5]]), np.array([[0, 1]]), 0.9, 0.1, failure_model="per_cell")
