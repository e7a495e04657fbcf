import itertools

import numpy as np
import pytest

from bapp.model.config import ConfigError, MissionConfig
from bapp.joint import JointBelief
from bapp.model.mission import initial_belief, simulate, streams
from bapp.model.mutual_info import mutual_info
from configs import mission_config


def _cfg(**over):
    return mission_config({"grid": {"rows": 5, "cols": 5}, "rounds": 12, "path_length": 5}, **over)


JOINT_COLUMNS = {"entropy_joint", "brier_joint", "logloss_joint", "mf_gap", "joint_stderr", "joint_rhat", "joint_converged"}


@pytest.mark.parametrize("planner", ["random", "std_itp", "sig", "tid"])
@pytest.mark.parametrize("extra", [{}, {"team": {"explorers": 3}, "grid": {"rows": 7, "cols": 7}}])
def test_track_joint_changes_no_decision(planner, extra):
    plain = simulate(_cfg(planner={"name": planner}, **extra), 3, 1)
    tracked = simulate(_cfg(planner={"name": planner}, belief={"track_joint": True}, **extra), 3, 1)
    assert len(plain) == len(tracked)
    for a, b in zip(plain, tracked):
        assert set(b) - set(a) == JOINT_COLUMNS
        assert {k: b[k] for k in a} == a
        assert np.isfinite([b[k] for k in JOINT_COLUMNS]).all()


def test_rows_without_tracking_have_no_joint_columns_but_logloss():
    rows = simulate(_cfg(planner={"name": "std_itp"}), 0, 0)
    assert all("logloss" in r and not (JOINT_COLUMNS & set(r)) for r in rows)


@pytest.mark.parametrize("size, exact", [(4, True), (7, False)])
def test_joint_mission_belief_is_the_joint_marginals(size, exact):
    cfg = _cfg(planner={"name": "std_itp"}, belief={"model": "joint"}, grid={"rows": size, "cols": size},
               rounds=10, path_length=6)
    seen = []
    rows = simulate(cfg, 5, 2, observer=lambda s: seen.append(s.belief))
    # replay: the same outcomes into a fresh JointBelief, marginals drawn with the joint stream
    rng = streams(5, 2)["joint"]
    jb = JointBelief(initial_belief(cfg))
    for r, b in zip(rows, seen):
        c = np.asarray(r["path_cells"])
        jb.observe(np.stack([c // size, c % size], axis=1), r["failed"], cfg.lethality, r["malfunction"])
        np.testing.assert_array_equal(jb.marginals(rng), b)
    assert jb.is_exact == exact


def test_track_joint_columns_match_a_replayed_joint_belief():
    cfg = _cfg(planner={"name": "sig"}, belief={"track_joint": True}, grid={"rows": 4, "cols": 4}, path_length=4)
    mf_seen = []
    rows = simulate(cfg, 1, 0, observer=lambda s: mf_seen.append(s.belief))
    jb = JointBelief(initial_belief(cfg))
    for r, mf in zip(rows, mf_seen):
        c = np.asarray(r["path_cells"])
        jb.observe(np.stack([c // 4, c % 4], axis=1), r["failed"], cfg.lethality, r["malfunction"])
        j = jb.marginals()
        assert jb.is_exact
        assert r["mf_gap"] == pytest.approx(float(np.mean(np.abs(mf - j))), abs=1e-15)
        assert r["joint_stderr"] == 0.0


def test_logloss_by_hand_on_a_two_cell_map():
    # 1x2 map, base at (0, 1); the robot steps on (0, 0), a hazard, and fails (or not)
    cfg = MissionConfig.from_dict({"grid": {"rows": 1, "cols": 2}, "rounds": 1, "path_length": 1,
                                   "planner": {"name": "std_itp"}, "belief": {"track_joint": True},
                                   "world": {"hazard": "file", "file": "given.npy"}})
    (row,) = simulate(cfg, 0, 0, hazard_map=np.array([[1, 0]]))
    # posterior of cell 0: failed -> 0.5*0.9 / (1 - S), S = 0.5*0.1 + 0.5*0.9 = 0.5: 0.9; returned -> 0.1
    b = 0.9 if row["failed"] else 0.1
    want = (-np.log(b) - np.log1p(-1e-12)) / 2  # the base cell: B = 0 clipped, X = 0
    assert row["logloss"] == pytest.approx(want, rel=1e-12)
    assert row["logloss_joint"] == pytest.approx(want, rel=1e-12)
    assert row["mf_gap"] == pytest.approx(0.0, abs=1e-15)


# ---------------------------------------------------------------------------- mutual_info
def _brute_mi(prior, observations, path, lam, gamma):
    """I(X; Z) for the outcome of `path` under the exact posterior, by enumeration."""
    p = prior.ravel()
    cells = sorted({int(c) for c in list(path) + [c for o in observations for c in o[0]]})
    post, surv = [], []
    for bits in itertools.product((0, 1), repeat=len(cells)):
        x = dict(zip(cells, bits))
        w = np.prod([p[c] if x[c] else 1 - p[c] for c in cells])
        for opath, failed in observations:
            s = np.prod([(1 - lam) if x[c] else (1 - gamma) for c in opath])
            w *= (1 - s) if failed else s
        post.append(w)
        surv.append(np.prod([(1 - lam) if x[c] else (1 - gamma) for c in path]))
    post = np.array(post) / np.sum(post)
    surv = np.array(surv)

    def h(s):
        s = np.clip(s, 1e-300, 1 - 1e-16)
        return -(s * np.log(s) + (1 - s) * np.log1p(-s))
    return float(h(post @ surv) - post @ h(surv))


def test_mutual_info_equals_brute_force_within_monte_carlo_error():
    prior = np.full((2, 3), 0.4)
    obs = [([0, 1, 2], True), ([1, 4], False), ([2, 5, 4], True)]
    jb = JointBelief(prior)
    for path, failed in obs:
        jb.observe(np.array([[c // 3, c % 3] for c in path]), failed, 0.8, 0.1)
    path = [1, 2, 5, 3]
    want = _brute_mi(prior, obs, path, 0.8, 0.1)
    n = 20000
    x = jb.sample(n, np.random.default_rng(0))
    got = mutual_info(x, np.array([[c // 3, c % 3] for c in path]), 0.8, 0.1)
    # spread of the estimate over independent sample sets
    reps = [mutual_info(jb.sample(n, np.random.default_rng(s)), np.array([[c // 3, c % 3] for c in path]), 0.8, 0.1)
            for s in range(1, 6)]
    se = max(np.std(reps, ddof=1), 1e-4)
    assert abs(got - want) < 4 * se
    assert abs(got - want) < 5e-3


def test_mutual_info_on_a_fresh_belief_is_the_entropy_drop_of_the_outcome():
    # one cell, prior 0.5: I = h(S) - E h(S|X) with S|X in {0.1, 0.9}
    x = np.array([[[True]], [[False]]] * 50)
    got = mutual_info(x, np.array([[0, 0]]), 0.9, 0.1)

    def h(s):
        return -(s * np.log(s) + (1 - s) * np.log(1 - s))
    assert got == pytest.approx(h(0.5) - h(0.1), abs=1e-12)


def test_mutual_info_mission_runs_and_is_deterministic():
    cfg = _cfg(planner={"name": "std_itp", "objective": "mutual_info"}, belief={"model": "joint", "mi_samples": 32})
    a, b = simulate(cfg, 2, 0), simulate(cfg, 2, 0)
    assert a == b
    assert all(r["path_len"] == 5 for r in a)
    plain = simulate(_cfg(planner={"name": "std_itp"}, belief={"model": "joint"}), 2, 0)
    assert [r["path_cells"] for r in plain] != [r["path_cells"] for r in a]


@pytest.mark.parametrize("over, match", [
    ({"planner": {"name": "std_itp", "objective": "mutual_info"}}, "belief.model=joint"),
    ({"planner": {"name": "sig", "objective": "mutual_info"}, "belief": {"model": "joint"}},
     "planner.objective='mutual_info': must be one of shannon, be_prior, be_literal"),
    ({"belief": {"model": "exact"}}, "belief.model"),
    ({"belief": {"track_joint": 1}}, "belief.track_joint"),
    ({"belief": {"exact_max": 40}}, "belief.exact_max"),
    ({"belief": {"samples": 5}}, "belief.samples"),
    ({"belief": {"burn_in": -1}}, "belief.burn_in"),
    ({"belief": {"thin": 0}}, "belief.thin"),
])
def test_belief_config_is_validated(over, match):
    with pytest.raises(ConfigError, match=match):
        _cfg(**over)


def test_joint_stderr_reports_the_sampling_noise_of_large_components():
    cfg = _cfg(planner={"name": "std_itp"}, belief={"track_joint": True}, grid={"rows": 7, "cols": 7},
               rounds=15, path_length=8)
    rows = simulate(cfg, 0, 0)
    assert rows[0]["joint_stderr"] == 0.0  # one path: a component of 8 cells, enumerated
    assert 0.0 < rows[-1]["joint_stderr"] < 0.005
