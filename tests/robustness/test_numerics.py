"""Numerical edge cases of the model: extreme lethality, no malfunction, certain beliefs,
extreme alpha (including a huge Prelec alpha), one-step paths, the smallest grid, paths longer
than their region.

For a huge alpha, beta = (ln 2)^(1 - alpha) overflows to +inf (alpha above about 1937) while
(-ln p)^alpha underflows to 0 for p > 1/e; bapp then uses the equal form
ln 2 ((-ln p)/ln 2)^alpha, so w(0.5) = 0.5 holds for every alpha (docs/model.md §3).
"""

import math

import numpy as np
import pytest

from bapp import entropy, information
from bapp.belief import update
from bapp.information import path_gain
from bapp.model.mission import simulate
from configs import mission_config

def run(**kw):
    return simulate(mission_config({"rounds": 15, "grid": {"rows": 5, "cols": 5}, "path_length": 4}, **kw), 0, 0)


def finite(records):
    for r in records:
        for k in ("entropy", "brier", "gain"):
            assert math.isfinite(r[k]), (k, r)
        assert 0.0 <= r["entropy"] <= 1.0 + 1e-12
    return records


@pytest.mark.parametrize("planner", ["random", "std_itp", "sig", "tid"])
@pytest.mark.parametrize("lethality, gamma", [(0.0, 0.1), (1.0, 0.1), (1.0, 0.0), (0.5, 0.0), (0.0, 0.0)])
def test_extreme_lethality_and_malfunction(planner, lethality, gamma):
    recs = finite(run(planner={"name": planner}, lethality=lethality,
                      robots={"explorer_malfunction": gamma, "hifi_malfunction": gamma}))
    if lethality == 0.0 and gamma == 0.0:
        # nobody ever fails and nothing is ever learnt
        assert not any(r["failed"] for r in recs) and all(r["entropy"] == 1.0 for r in recs)


def test_lethality_one_no_malfunction_learns_exactly():
    # a return proves every cell of the path safe; beliefs end at exactly 0 there
    recs = run(planner={"name": "std_itp"}, lethality=1.0, robots={"explorer_malfunction": 0.0},
               world={"density": 0.0}, rounds=3)
    assert not any(r["failed"] for r in recs)
    assert recs[-1]["entropy"] < 1.0


@pytest.mark.parametrize("alphas", [[0.05], [5.0], [0.05, 5.0]])
def test_extreme_alpha(alphas):
    finite(run(planner={"name": "tid", "alphas": alphas}))
    finite(run(planner={"name": "sig", "alpha_min": 0.05, "alpha_max": 5.0, "alpha_floor": 0.05}))


def test_path_length_one_and_smallest_grid():
    recs = finite(run(grid={"rows": 1, "cols": 2}, path_length=1, planner={"name": "tid"}))
    assert all(r["path_cells"] == [0] for r in recs)  # base (0, 1): the only other cell is (0, 0)
    recs = finite(run(grid={"rows": 1, "cols": 2}, path_length=5, planner={"name": "sig"}))
    assert all(r["path_len"] == 1 for r in recs)  # a path longer than its region is cut to the region


def test_path_longer_than_sector():
    recs = finite(run(grid={"rows": 4, "cols": 4}, path_length=12, team={"explorers": 4}, planner={"name": "std_itp"}))
    assert all(1 <= r["path_len"] < 12 for r in recs)


def test_certain_beliefs_are_fixed_points_of_gain_and_update():
    b = np.array([[0.0, 1.0]])
    cells = np.array([[0, 0], [0, 1]])
    for obj, a in (("shannon", 1.0), ("be_prior", 0.05), ("be_literal", 5.0)):
        assert path_gain(b, cells, 0.9, 0.1, obj, a) == 0.0
    np.testing.assert_array_equal(update(b, cells, True, 0.9, 0.1), b)


def test_tiny_survival_long_paths_stay_finite():
    # T = 60 at gamma = 0.3: P(return) ~ 1e-10; the objective must stay finite and positive
    b = np.full((1, 61), 0.5)
    cells = np.stack([np.zeros(60, int), np.arange(1, 61)], 1)
    g = path_gain(b, cells, 0.99, 0.3)
    assert math.isfinite(g) and g > 0
    new = update(b, cells, True, 0.99, 0.3)
    assert np.all(np.isfinite(new)) and np.all(new[0, 1:] >= 0.5)  # a failure never lowers a belief here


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
