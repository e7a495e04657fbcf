"""World, belief update, planners and the joint belief of a mission follow world.failure_model,
and belief.lethality / belief.malfunction are what the model assumes, not what the world does
(docs/model.md §10)."""

import numpy as np
import pytest

from bapp import belief as B
from bapp.model.config import ConfigError
from bapp.information import path_gain
from bapp.model.mission import model_malfunction, simulate
from configs import mission_config


def cfg_of(**kw):
    return mission_config({"rounds": 8, "grid": {"rows": 6, "cols": 6}, "path_length": 6, "lethality": 0.8,
            "robots": {"explorer_malfunction": 0.2}}, **kw)


def _replay(cfg, states, records, lam, gamma, failure_model):
    """The belief after each round, rebuilt from the recorded paths with belief.update."""
    b = np.full((cfg.grid.rows, cfg.grid.cols), cfg.prior)
    b[cfg.base_cell] = 0.0
    by_round = {}
    for r in records:
        by_round.setdefault(r["round"], []).append(r)
    for state in states:
        for r in by_round[state.round]:
            flat = np.array(r["path_cells"], dtype=np.int64)
            if flat.size:
                cells = np.stack([flat // cfg.grid.cols, flat % cfg.grid.cols], 1)
                b = B.update(b, cells, r["failed"], lam, gamma, failure_model=failure_model)
        np.testing.assert_allclose(state.belief, b, rtol=0, atol=1e-13)


@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
def test_the_mission_updates_and_plans_with_the_worlds_failure_model(failure_model):
    cfg = cfg_of(planner={"name": "std_itp"}, world={"failure_model": failure_model})
    states = []
    recs = simulate(cfg, 1, 0, observer=states.append)
    _replay(cfg, states, recs, 0.8, 0.2, failure_model)
    # the planned gain of round 1 is path_gain under the same failure model
    first = recs[0]
    flat = np.array(first["path_cells"])
    belief = np.full((6, 6), 0.5)
    belief[cfg.base_cell] = 0.0
    cells = np.stack([flat // 6, flat % 6], 1)
    assert first["gain"] == pytest.approx(path_gain(belief, cells, 0.8, 0.2, failure_model=failure_model), abs=1e-12)
    other = "per_path" if failure_model == "per_step" else "per_step"
    assert abs(first["gain"] - path_gain(belief, cells, 0.8, 0.2, failure_model=other)) > 1e-6


def test_per_path_changes_the_worlds_failures():
    """per_path robots malfunction at most once, so over many trials far fewer of them fail
    than per_step robots at gamma = 0.2 over 6 steps (1 - 0.8^6 = 0.74 vs 0.2 on safe ground)."""
    rates = {}
    for fm in ("per_step", "per_path"):
        cfg = cfg_of(planner={"name": "random"}, rounds=1, world={"failure_model": fm, "density": 0.0})
        rates[fm] = np.mean([simulate(cfg, 0, t)[0]["failed"] for t in range(200)])
    assert rates["per_step"] > 0.6 and rates["per_path"] < 0.3


def test_mismatch_keeps_the_worlds_draws_and_updates_with_the_assumed_values():
    """The random walk ignores the belief, so with belief.lethality and belief.malfunction set the
    paths and the failures stay exactly those of the matched mission, while the belief is the
    update with the assumed lambda and gamma."""
    plain = cfg_of(planner={"name": "random"})
    mis = cfg_of(planner={"name": "random"}, belief={"lethality": 0.5, "malfunction": 0.05})
    a, states = simulate(plain, 2, 3), []
    b = simulate(mis, 2, 3, observer=states.append)
    assert [r["path_cells"] for r in a] == [r["path_cells"] for r in b]
    assert [r["failed"] for r in a] == [r["failed"] for r in b]
    assert any(r["failed"] for r in b) and not all(r["failed"] for r in b)
    assert [r["entropy"] for r in a] != [r["entropy"] for r in b]
    _replay(mis, states, b, 0.5, 0.05, "per_step")


def test_assumed_malfunction_is_the_explorers_only():
    cfg = cfg_of(belief={"malfunction": 0.03})
    assert model_malfunction("explorer", cfg) == 0.03
    assert model_malfunction("hifi", cfg) == cfg.robots.hifi_malfunction
    assert model_malfunction("explorer", cfg_of()) == 0.2


def test_the_planner_assumes_the_mismatched_values():
    """std_itp's planned gain is path_gain with the assumed lambda and gamma, not the world's."""
    cfg = cfg_of(planner={"name": "std_itp"}, belief={"lethality": 0.6, "malfunction": 0.05})
    r = simulate(cfg, 0, 0)[0]
    flat = np.array(r["path_cells"])
    belief = np.full((6, 6), 0.5)
    belief[cfg.base_cell] = 0.0
    cells = np.stack([flat // 6, flat % 6], 1)
    assert r["gain"] == pytest.approx(path_gain(belief, cells, 0.6, 0.05), abs=1e-12)
    assert r["malfunction"] == 0.2  # the row keeps the robot's own gamma


@pytest.mark.parametrize("key, value, match", [
    ("world", {"failure_model": "per_cell"}, "world.failure_model='per_cell'"),
    ("belief", {"lethality": 1.5}, "belief.lethality=1.5"),
    ("belief", {"malfunction": 1.0}, "belief.malfunction=1.0"),
])
def test_bad_failure_keys_are_refused_in_one_line(key, value, match):
    with pytest.raises(ConfigError, match=match) as e:
        cfg_of(**{key: value})
    assert "\n" not in str(e.value)


def test_joint_belief_follows_the_failure_model():
    """belief.track_joint: with the failure model and the assumed gamma passed to the joint
    belief, on a short mission whose components are enumerated exactly, the joint marginals
    after one round equal the mean-field ones (one path: the update is exact)."""
    cfg = cfg_of(planner={"name": "random"}, rounds=1, world={"failure_model": "per_path"},
                 belief={"track_joint": True, "malfunction": 0.1})
    for t in range(10):
        r = simulate(cfg, 0, t)[0]
        assert r["mf_gap"] == pytest.approx(0.0, abs=1e-12)


def test_the_mutual_info_planner_scores_under_the_failure_model(monkeypatch):
    import bapp.model.mutual_info as mi

    seen = []
    original = mi.beam_search_mi

    def spy(*args, **kw):
        seen.append(args[10] if len(args) > 10 else kw.get("failure_model", "per_step"))
        return original(*args, **kw)

    monkeypatch.setattr(mi, "beam_search_mi", spy)
    cfg = cfg_of(rounds=3, planner={"name": "std_itp", "objective": "mutual_info"},
                 belief={"model": "joint", "mi_samples": 16}, world={"failure_model": "per_path"})
    simulate(cfg, 0, 0)
    assert seen == ["per_path"] * 3
