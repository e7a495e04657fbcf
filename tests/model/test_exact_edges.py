"""The model at its numerical edges, against brute force in exact or 60-digit arithmetic.

The references are independent of bapp's formulas: Bayes over every hazard layout in exact
rationals (:class:`fractions.Fraction`: a float is a rational, and so is every probability of a
path outcome), and the behavioral entropy in 60-digit decimals (:mod:`decimal` has ln and exp).
The cases are those of issue 21 item 7: survival factors far below 1, where the old
``1 - [p (1 - a) + (1 - p)(1 - b)]`` cancelled; w(1 - p) for a small p; a subnormal lethality.
"""

from __future__ import annotations

import itertools
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np
import pytest

from bapp import entropy, information, joint
from bapp.model import team
from bapp.belief import update
from bapp.information import path_gain


def exact_outcome(p, lam, gamma, n):
    """P(return) and both posteriors per cell, in exact rationals (per_step failure model)."""
    p = [Fraction(float(x)) for x in p]
    lam = [Fraction(float(x)) for x in lam]
    g = Fraction(float(gamma))
    m = len(p)
    S, p0, p1 = Fraction(0), [Fraction(0)] * m, [Fraction(0)] * m
    for x in itertools.product((0, 1), repeat=m):
        prior, survive = Fraction(1), Fraction(1)
        for i in range(m):
            prior *= p[i] if x[i] else 1 - p[i]
            survive *= (1 - lam[i]) ** int(n[i]) if x[i] else (1 - g) ** int(n[i])
        S += prior * survive
        for i in range(m):
            if x[i]:
                p0[i] += prior * survive
                p1[i] += prior * (1 - survive)
    return S, [v / S for v in p0], ([v / (1 - S) for v in p1] if S != 1 else None)


def _dec(x) -> Decimal:
    x = Fraction(x) if not isinstance(x, Fraction) else x
    return Decimal(x.numerator) / Decimal(x.denominator)


def exact_behavioral(p, alpha) -> Decimal:
    """H_B(p) = w(p) t(p) + w(1 - p) t(1 - p), t = beta (-ln q)^alpha, w = e^-t, at 60 digits."""
    a = _dec(float(alpha))
    p = _dec(p)
    beta = Decimal(2).ln() ** (1 - a)
    total = Decimal(0)
    for q in (p, 1 - p):
        if 0 < q < 1:
            t = beta * (-q.ln()) ** a
            total += (-t).exp() * t
    return total


def rel(got, ref) -> float:
    return float(abs(Decimal(float(got)) - ref) / abs(ref))


@pytest.fixture(autouse=True)
def _sixty_digits():
    with localcontext() as ctx:
        ctx.prec = 60
        yield


# ----------------------------------------------------------------------------- belief update
def test_return_over_a_likely_hazard_keeps_every_digit():
    # survival of the cell s = p a + (1 - p) b ~ 2e-12: 1 - [p(1-a) + (1-p)(1-b)] kept 4 digits
    p, lam, gamma = 1 - 1e-12, 1 - 1e-12, 0.01
    got = update(np.array([[p, 0.5]]), np.array([[0, 0]]), False, lam, gamma)[0, 0]
    _, post0, _ = exact_outcome([p], [lam], gamma, [1])
    assert rel(got, _dec(post0[0])) < 1e-14  # was 0.50251060 against 0.50251256 (rel 4e-6)


def test_possible_return_of_tiny_probability_is_not_refused():
    # P(return) = 4.5e-19: the old survival factor of cell (0, 0) came out as 0
    belief = np.array([[1.0, 0.5]])
    cells = np.array([[0, 0], [0, 0], [0, 1]])
    lam, gamma = 1 - 1e-9, 0.1
    got = update(belief, cells, False, lam, gamma)
    S, post0, _ = exact_outcome([1.0, 0.5], [lam, lam], gamma, [2, 1])
    assert 4e-19 < S < 5e-19
    assert got[0, 0] == 1.0  # a certain hazard stays certain
    assert rel(got[0, 1], _dec(post0[1])) < 1e-14
    # the mission's copy of the update (one map copy per round) gives the same numbers
    lam_map = np.full(belief.shape, lam)
    via_team = team.apply_outcomes(belief, [np.array([0, 0, 1])], [False], lam_map, [gamma])
    np.testing.assert_array_equal(via_team, got)


@pytest.mark.parametrize("failed", [False, True])
def test_update_matches_exact_bayes_across_magnitudes(failed):
    rng = np.random.default_rng(21)
    worst = 0.0
    for _ in range(60):
        m = int(rng.integers(1, 4))
        # beliefs and lethalities from 1e-12 to 1 - 1e-12, revisits up to 3
        p = np.where(rng.random(m) < 0.5, 10.0 ** rng.uniform(-12, 0, m), 1 - 10.0 ** rng.uniform(-12, -0.5, m))
        lam = 1 - 10.0 ** rng.uniform(-12, -0.1, m)
        n = rng.integers(1, 4, m)
        gamma = float(rng.choice([0.0, 0.01, 0.1]))
        cells = np.array([[0, i] for i in range(m) for _ in range(n[i])])
        got = update(p.reshape(1, m), cells, failed, lam.reshape(1, m), gamma)[0]
        S, post0, post1 = exact_outcome(p, lam, gamma, n)
        ref = post1 if failed else post0
        for i in range(m):
            if ref[i] > 0:
                worst = max(worst, rel(got[i], _dec(ref[i])))
    assert worst < 1e-13


# ----------------------------------------------------------------------------- cell tables
def test_cell_tables_survival_is_exact_when_small():
    p = np.array([1 - 1e-12, 0.999, 0.5, 1e-9])
    lam = np.array([1 - 1e-12, 1 - 1e-9, 0.999, 0.9])
    t = information.cell_tables(p.reshape(1, -1), lam.reshape(1, -1), 0.01)
    for i in range(p.size):
        S, post0, _ = exact_outcome([p[i]], [lam[i]], 0.01, [1])
        assert rel(np.exp(t.log_s1[i]), _dec(S)) < 1e-14
        a = Fraction(1) - Fraction(float(lam[i]))
        assert rel(t.r[i], _dec(a / S)) < 1e-14


# ----------------------------------------------------------------------------- behavioral entropy
@pytest.mark.parametrize("p", [1e-40, 1e-20, 1e-12, 1e-6, 0.3, 0.5, 1 - 1e-12])
@pytest.mark.parametrize("alpha", [0.3, 1.0, 2.0])
def test_behavioral_entropy_is_exact_for_small_p(p, alpha):
    # w(1 - p) used to be built from the rounded 1 - p: relative error 5e-9 at p = 1e-12
    assert rel(entropy.behavioral(p, alpha), exact_behavioral(p, alpha)) < 1e-14


def test_be_literal_gain_is_exact_for_small_beliefs():
    """be_literal on cells of small belief: up to 3.6e-6 relative error before log1p."""
    rng = np.random.default_rng(7)
    for k in range(12):
        m = 3
        p = 10.0 ** rng.uniform(-14, -3, m)
        lam = rng.uniform(0.1, 0.95, m)
        alpha = (0.3, 0.6, 2.0)[k % 3]
        S, post0, post1 = exact_outcome(p, lam, 0.05, [1] * m)
        ref = sum(exact_behavioral(x, alpha) for x in p)
        ref -= _dec(S) * sum(exact_behavioral(x, alpha) for x in post0)
        ref -= (1 - _dec(S)) * sum(exact_behavioral(x, alpha) for x in post1)
        got = path_gain(p.reshape(1, m), np.array([[0, i] for i in range(m)]), lam.reshape(1, m), 0.05,
                        "be_literal", alpha)
        assert rel(got, ref) < 1e-12, (k, got, ref)


# ----------------------------------------------------------------------------- subnormal lethality
@pytest.mark.parametrize("objective", ["shannon", "be_prior", "be_literal"])
def test_subnormal_lethality_raises_no_floating_point_error(objective):
    """The example hypothesis found (tests/model/test_information.py::test_gain_properties):
    lethality 5e-324 made numpy 2.4's log1p report an underflow under errstate(all='raise')."""
    belief = np.full((3, 3), 0.5)
    cells = np.array([[0, 0], [0, 1], [1, 1]])
    with np.errstate(all="raise"):
        g = path_gain(belief, cells, 5e-324, 0.1, objective, 0.5)
        t = information._tables_unchecked(belief.ravel(), np.full(9, 5e-324), 0.1, objective, 0.5)
        new = update(belief, cells, True, 5e-324, 0.1)
        for model in ("per_step", "per_path"):  # the joint belief's and mutual_info's terms
            la, _, _ = joint.log_survival_terms(model, np.full(3, 5e-324), np.ones(3), 0.1)
            assert np.all(la <= 0.0)
    assert np.isfinite(g) and np.all(np.isfinite(t.log1m_lam))
    # lethality 5e-324 is 0 to every digit a double holds
    assert g == pytest.approx(path_gain(belief, cells, 0.0, 0.1, objective, 0.5), abs=1e-15)
    np.testing.assert_allclose(new, update(belief, cells, True, 0.0, 0.1), rtol=0, atol=1e-15)

