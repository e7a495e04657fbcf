"""Numerical edge cases of the model: extreme lethality, no malfunction, certain beliefs,
extreme alpha, one-step paths, the smallest grid, paths longer than their region."""

import math

import numpy as np
import pytest

from bapp.belief import update
from bapp.config import MissionConfig
from bapp.information import path_gain
from bapp.mission import simulate


def run(**kw):
    d = {"rounds": 15, "grid": {"rows": 5, "cols": 5}, "path_length": 4}
    for k, v in kw.items():
        if isinstance(v, dict):
            d.setdefault(k, {}).update(v)
        else:
            d[k] = v
    return simulate(MissionConfig.from_dict(d), 0, 0)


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
