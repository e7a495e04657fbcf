import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bapp.entropy import behavioral, prelec, shannon


def test_shannon_known_values():
    assert shannon(0.5) == pytest.approx(np.log(2), abs=1e-15)
    assert shannon(0.0) == 0.0 and shannon(1.0) == 0.0
    p = 0.2
    assert shannon(p) == pytest.approx(-p * np.log(p) - (1 - p) * np.log(1 - p), rel=1e-14)


@pytest.mark.parametrize(
    "alpha, expected",
    [(0.5, (0.563, 0.669, 0.693)), (2.0, (0.019, 0.411, 0.693))],
)
def test_behavioral_check_values_of_spec(alpha, expected):
    got = behavioral(np.array([0.1, 0.3, 0.5]), alpha)
    np.testing.assert_allclose(got, expected, atol=5e-4)


@pytest.mark.parametrize("alpha", np.geomspace(0.05, 5, 37))
def test_prelec_fixed_points(alpha):
    assert prelec(0.5, alpha) == pytest.approx(0.5, abs=1e-15)
    assert prelec(0.0, alpha) == 0.0
    assert prelec(1.0, alpha) == 1.0


def test_alpha_one_is_identity_and_shannon():
    p = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(prelec(p, 1.0), p, atol=1e-15)
    np.testing.assert_allclose(behavioral(p, 1.0), shannon(p), atol=1e-15)


def test_prelec_shape_by_alpha():
    # alpha < 1 overweights small probabilities, alpha > 1 underweights them
    assert prelec(0.05, 0.5) > 0.05 > prelec(0.05, 2.0)
    assert prelec(0.95, 0.5) < 0.95 < prelec(0.95, 2.0)


def test_vectorised_and_not_mutating():
    p = np.array([[0.1, 0.9], [0.0, 1.0]])
    keep = p.copy()
    for out in (shannon(p), prelec(p, 0.7), behavioral(p, 0.7)):
        assert out.shape == p.shape
    np.testing.assert_array_equal(p, keep)


@pytest.mark.parametrize("bad", [-0.1, 1.5, np.nan])
def test_rejects_bad_probabilities(bad):
    for fn in (shannon, lambda x: prelec(x, 1.0), lambda x: behavioral(x, 1.0)):
        with pytest.raises(ValueError, match=r"\[0, 1\]"):
            fn(np.array([0.2, bad]))


@pytest.mark.parametrize("alpha", [0.0, -1.0, np.inf, np.nan])
def test_rejects_bad_alpha(alpha):
    with pytest.raises(ValueError, match="alpha"):
        prelec(0.3, alpha)
    with pytest.raises(ValueError, match="alpha"):
        behavioral(0.3, alpha)


@settings(max_examples=300, deadline=None)
@given(p=st.floats(0, 1), alpha=st.floats(0.05, 5))
def test_properties_no_nan_and_ranges(p, alpha):
    with np.errstate(all="raise"):  # no numpy warning either
        w = prelec(p, alpha)
        hb = behavioral(p, alpha)
        h = shannon(p)
    assert 0.0 <= w <= 1.0
    assert np.isfinite(hb) and hb >= 0.0
    assert 0.0 <= h <= np.log(2) + 1e-15
    # symmetric in p <-> 1 - p (where 1 - p is exact in floating point)
    if 1.0 - (1.0 - p) == p:
        assert behavioral(1 - p, alpha) == pytest.approx(hb, abs=1e-12)
