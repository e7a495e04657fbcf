"""The atlas's reference count: trials a fixed z-test needs for a claim's cheapest statement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from bapp import verdicts as V
from benchmarks.atlas_reach import cheapest, fixed_trials


def comparison(mean, sd, margin=0.01, key="c"):
    return V.Comparison(key=key, metric="auc_entropy", n=100, mean=mean, sd=sd, margin=margin,
                        p_better=1.0, p_worse=1.0, p_equiv=1.0)


@pytest.mark.parametrize("gap,sd,level", [(0.05, 0.1, 0.025), (1.0, 6.0, 0.025), (0.004, 0.02, 0.05)])
def test_the_z_test_at_that_many_trials_has_the_stated_power(gap, sd, level):
    n = math.ceil(fixed_trials(gap, sd, level))
    rng = np.random.default_rng(1)
    means = rng.normal(gap, sd / math.sqrt(n), size=40_000)
    z = means / (sd / math.sqrt(n))
    power = np.mean(z > norm.isf(level))
    assert 0.79 < power < 0.83  # 80 %, and a little more from rounding n up


def test_a_truth_on_the_null_side_is_never_reached():
    assert fixed_trials(0.0, 0.1, 0.025) == math.inf
    assert fixed_trials(-0.01, 0.1, 0.025) == math.inf


def test_the_cheapest_statement_follows_the_truth():
    # a lead five margins wide: "holds"
    which, n = cheapest([V.Requirement("a", (comparison(0.05, 0.1),))])
    assert which == V.HOLDS and n == pytest.approx(((1.959964 + 0.841621) * 0.1 / 0.05) ** 2, rel=1e-5)
    # a lead of half a margin: within delta (each side at alpha) is nearer than the sign
    which, n = cheapest([V.Requirement("a", (comparison(0.005, 0.1),))])
    assert which == V.NO_DIFFERENCE and n == pytest.approx(((1.644854 + 0.841621) * 0.1 / 0.005) ** 2, rel=1e-5)
    # one of two needed leads is a clear deficit: "does not hold", on that comparison alone
    which, n = cheapest([V.Requirement("a", (comparison(0.05, 0.1, key="a"),)),
                         V.Requirement("b", (comparison(-0.03, 0.1, key="b"),))])
    assert which == V.FAILS and n == pytest.approx(fixed_trials(0.03, 0.1, 0.025))


def test_an_any_requirement_needs_only_its_easiest_comparison():
    easy, hard = comparison(0.05, 0.1, key="e"), comparison(0.02, 0.1, key="h")
    _, n_any = cheapest([V.Requirement("r", (easy, hard), mode="any")])
    _, n_all = cheapest([V.Requirement("r", (easy, hard), mode="all")])
    assert n_any == pytest.approx(fixed_trials(0.05, 0.1, 0.025))
    assert n_all == pytest.approx(fixed_trials(0.02, 0.1, 0.025)) and n_all > n_any
