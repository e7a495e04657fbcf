"""The map scores kept from the changed cells equal the whole-map formulas, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from bapp.belief import logloss
from bapp.entropy import shannon
from bapp.model.mission import initial_belief, simulate
from bapp.model.scores import MapScores, PairwiseSum
from configs import mission_config


@pytest.mark.parametrize("n", [1, 2, 7, 8, 9, 64, 127, 128, 129, 255, 257, 1000, 4099, 65_536, 250_001])
def test_pairwise_sum_is_numpys_sum_after_any_updates(n):
    rng = np.random.default_rng(n)
    a = rng.random(n) * rng.choice([1e-9, 1.0, 1e6], n)  # magnitudes far apart: the order of additions shows
    s = PairwiseSum(a)
    assert s.total == float(np.sum(a))
    for _ in range(25):
        cells = np.unique(rng.integers(0, n, rng.integers(1, 40)))
        a[cells] = rng.random(cells.size) * 1e3
        s.set(cells, a[cells])
        assert s.total == float(np.sum(a))
    assert s.total == float(np.sum(a.reshape(-1, 1) if n % 2 else a.reshape(2, -1) if n > 1 else a))


@pytest.mark.parametrize("shape", [(1, 2), (5, 7), (20, 20), (300, 301)])
def test_map_scores_equal_the_whole_map_formulas(shape):
    rng = np.random.default_rng(1)
    b = np.full(shape, 0.5)
    b.flat[0] = 0.0
    x = (rng.random(shape) < 0.2).astype(np.float64)
    h0 = float(np.sum(shannon(b)))
    m = MapScores(b, x)
    assert m.h0 == h0
    for k in range(30):
        cells = np.unique(rng.integers(0, b.size, rng.integers(1, 60)))
        # probabilities of every kind: exact 0 and 1, the log loss clip, subnormal, ordinary
        b.flat[cells] = rng.choice([0.0, 1.0, 1e-13, 1 - 1e-13, 5e-324, 0.3, 0.99], cells.size) if k % 3 == 0 \
            else rng.random(cells.size)
        m.update(b, cells)
        assert m.entropy == float(np.sum(shannon(b))) / h0
        assert m.brier == float(np.mean((b - x) ** 2))
        assert m.logloss == logloss(b, x)
    m.update(b, None)  # None: any cell may have changed
    assert m.logloss == logloss(b, x)


@pytest.mark.parametrize("over", [
    {"planner": {"name": "tid"}, "grid": {"rows": 30, "cols": 30}, "team": {"explorers": 6, "relocate": True}},
    {"planner": {"name": "sig"}, "belief": {"track": "joint"}, "grid": {"rows": 6, "cols": 6}, "path_length": 6},
    {"planner": {"name": "std_itp"}, "belief": {"model": "joint", "track": "mean_field"}, "grid": {"rows": 6, "cols": 6}},
])
def test_mission_rows_carry_the_scores_of_the_whole_map(over):
    """Replayed from the observer's maps: the rows' numbers are the formulas of docs/model.md §9 and 12."""
    cfg = mission_config({"rounds": 8, "path_length": 5}, **over)
    seen = []
    rows = simulate(cfg, 4, 1, observer=lambda s: seen.append((s.round, s.belief, s.truth)))
    h0 = float(np.sum(shannon(initial_belief(cfg))))
    by_round = {r["round"]: r for r in rows}
    assert len(seen) == len(by_round) == cfg.rounds
    for rnd, b, truth in seen:
        r, x = by_round[rnd], truth.astype(np.float64)
        assert r["entropy"] == float(np.sum(shannon(b))) / h0
        assert r["brier"] == float(np.mean((b - x) ** 2))
        assert r["logloss"] == logloss(b, x)


def test_a_round_evaluates_no_term_of_the_whole_map(monkeypatch):
    """Past the first round's set-up, the scores, the high-fidelity robot's sector and the base's
    move read only the cells that changed: no per-cell term is computed for the whole map again."""
    from bapp.model import scores, team

    sizes: list = []
    for name in ("entropy_terms", "brier_terms", "logloss_terms"):
        real = getattr(scores, name)
        monkeypatch.setattr(scores, name, lambda *a, _f=real: sizes.append(np.size(a[0])) or _f(*a))
    real_shannon = team.shannon
    monkeypatch.setattr(team, "shannon", lambda p: sizes.append(np.size(p)) or real_shannon(p))
    cfg = mission_config({"rounds": 12, "path_length": 6}, planner={"name": "tid", "tau": 1, "theta_early": 1.0},
                         grid={"rows": 40, "cols": 40},
                         team={"explorers": 5, "relocate": True, "relocate_every": 2, "hifi_reusable": True})
    rows = simulate(cfg, 0, 0)
    assert any(r["hifi_triggered"] for r in rows) and len({(r["base_row"], r["base_col"]) for r in rows}) > 1
    assert sorted(sizes)[-3:] == [1600] * 3  # the three terms of the initial map, once
    assert sorted(sizes)[-4] < 1600 // 4


def test_sector_entropy_from_kept_cell_entropy_is_the_same_sum():
    from bapp.model import team

    rng = np.random.default_rng(3)
    b = rng.random((37, 41))
    labels = team.sectors(b.shape, (18, 20), 7)
    h = shannon(b).ravel()
    want = np.zeros(7)
    np.add.at(want, labels[labels >= 0], shannon(b)[labels >= 0])
    np.testing.assert_array_equal(team.sector_entropy(b, labels, 7, h), want)
    np.testing.assert_array_equal(team.sector_entropy(b, labels, 7), want)
