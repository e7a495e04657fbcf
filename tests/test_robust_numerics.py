"""Numerical edge cases the fuzz found beyond tests/test_edge_cases.py: a huge Prelec alpha.

beta = (ln 2)^(1 - alpha) overflows to +inf for alpha above about 1937, and
(-ln p)^alpha underflows to 0 for p > 1/e, so the product gave NaN: ``prelec(0.5, 1e4)`` was
NaN (SPEC section 3: w(0.5) = 0.5 for every alpha), and the planner's be_prior / be_literal
objectives silently scored paths with NaN. The equal form ln 2 ((-ln p)/ln 2)^alpha is used
when beta overflows; below that nothing changes (bit for bit).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bapp import entropy, information

P = np.array([0.0, 1e-300, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1.0 - 1e-16, 1.0])


@pytest.mark.parametrize("alpha", [1937.0, 2000.0, 1e4, 1e100, 1e308])
def test_prelec_and_behavioral_entropy_stay_finite_for_a_huge_alpha(alpha):
    w = entropy.prelec(P, alpha)
    assert np.all(np.isfinite(w))
    # the limit alpha -> inf of w: 0 below 1/2, 1/2 at 1/2, 1 above; w(0) = 0, w(1) = 1
    assert w[5] == pytest.approx(0.5, abs=1e-12) and w[0] == 0.0 and w[-1] == 1.0
    assert np.all(w[1:5] == 0.0) and np.all(w[6:] == 1.0)
    hb = entropy.behavioral(P, alpha)
    assert np.all(np.isfinite(hb)) and hb[5] == pytest.approx(math.log(2))


@pytest.mark.parametrize("alpha", [0.05, 0.3, 1.0, 2.0, 5.0, 50.0])
def test_ordinary_alphas_are_unchanged(alpha):
    p = P[1:-1]
    beta = np.exp((1.0 - alpha) * math.log(math.log(2.0)))  # the formula as it was
    with np.errstate(over="ignore", under="ignore"):
        naive = np.exp(-beta * (-np.log(p)) ** alpha)
    assert np.array_equal(entropy.prelec(p, alpha), naive)


@pytest.mark.parametrize("objective", ["be_prior", "be_literal"])
@pytest.mark.parametrize("alpha", [1e4, 1e308])
def test_path_objectives_stay_finite_for_a_huge_alpha(objective, alpha):
    rng = np.random.default_rng(0)
    b = rng.uniform(0.05, 0.95, size=(5, 5))
    b[2, 2] = 0.0
    cells = np.array([[1, 1], [1, 2], [0, 3], [0, 4]])
    g = information.path_gain(b, cells, 0.9, 0.1, objective=objective, alpha=alpha)
    assert math.isfinite(g) and g >= 0.0
