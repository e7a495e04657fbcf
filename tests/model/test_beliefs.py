"""Belief models behind one protocol (bapp.model.beliefs): selection, tracking, plug-ins."""

from __future__ import annotations

import numpy as np
import pytest

from bapp.model import beliefs
from bapp.model.beliefs import BeliefModel, MeanField, belief_names, model_class, register_belief
from bapp.model.config import ConfigError
from bapp.model.mission import initial_belief, simulate
from bapp.model.team import apply_outcomes
from configs import mission_config


def _cfg(**over):
    return mission_config({"grid": {"rows": 6, "cols": 6}, "rounds": 8, "path_length": 5}, **over)


DECISION = ("round", "robot", "kind", "alpha", "path_cells", "failed", "robots_lost", "gain")


def test_builtin_models_are_registered_and_selected_by_name():
    assert belief_names()[:2] == ("mean_field", "joint")
    assert model_class("mean_field") is MeanField and model_class("joint").samples()
    assert not MeanField.samples()
    with pytest.raises(ConfigError, match=r"belief.model='particle': no such belief model; allowed: mean_field, joint"):
        _cfg(belief={"model": "particle"})


def test_mean_field_model_is_the_spec_update_in_place():
    cfg = _cfg()
    prior = initial_belief(cfg)
    m = beliefs.make_belief("mean_field", prior, cfg.belief, None)
    paths = [np.array([1, 2, 8, 2]), np.array([], dtype=np.int64), np.array([7, 13])]
    failed, gammas, lam = [True, False, False], [0.1, 0.1, 0.01], np.full(prior.shape, 0.7)
    changed = m.observe(paths, failed, lam, gammas, "per_step")
    np.testing.assert_array_equal(m.marginals(), apply_outcomes(prior, paths, failed, lam, gammas))
    assert changed.tolist() == [1, 2, 7, 8, 13]
    assert not m.marginals().flags.writeable


@pytest.mark.parametrize("planner", ["std_itp", "tid"])
def test_track_joint_is_track_joint_spelled_generally(planner):
    """belief.track=joint gives the very rows of docs/model.md §11's belief.track_joint=true, and under
    model=joint track=mean_field those of model=joint track_joint=true: same random streams."""
    for model, other in (("mean_field", "joint"), ("joint", "mean_field")):
        old = simulate(_cfg(planner={"name": planner}, belief={"model": model, "track_joint": True}), 2, 1)
        new = simulate(_cfg(planner={"name": planner}, belief={"model": model, "track": other}), 2, 1)
        assert old == new and "mf_gap" in new[0] and "joint_stderr" in new[0]


def test_tracking_changes_no_decision_and_the_gap_is_between_the_two_beliefs():
    cfg = _cfg(planner={"name": "sig"}, belief={"track": "joint"})
    plain = simulate(_cfg(planner={"name": "sig"}), 0, 3)
    mf_seen: list = []
    rows = simulate(cfg, 0, 3, observer=lambda s: mf_seen.append(s.belief))
    assert [[r[k] for k in DECISION] for r in rows] == [[r[k] for k in DECISION] for r in plain]
    last = {r["round"]: r for r in rows}
    # the joint belief of the tracked pair, replayed from the rows on the joint stream
    from bapp.joint import JointBelief
    from bapp.model.mission import streams

    jb, rng = JointBelief(initial_belief(cfg)), streams(0, 3)["joint"]
    for rnd, mf in enumerate(mf_seen, start=1):
        for r in (r for r in rows if r["round"] == rnd):
            c = np.asarray(r["path_cells"], dtype=np.int64)
            if c.size:
                jb.observe(np.stack([c // 6, c % 6], axis=1), r["failed"], cfg.lethality, r["malfunction"])
        j = jb.marginals(rng)
        assert last[rnd]["mf_gap"] == float(np.mean(np.abs(mf - j)))
    assert max(r["mf_gap"] for r in rows) > 0


@pytest.mark.parametrize("over, match", [
    ({"belief": {"track": "mean_field"}}, "belief.track=mean_field: is the planners' model already "
                                          r"\(belief.model=mean_field\); allowed: joint, null"),
    ({"belief": {"track": "mean_field", "track_joint": True}}, "belief.track=mean_field: is the planners' model"),
    ({"belief": {"model": "joint", "track": "joint"}}, "allowed: mean_field, null"),
    ({"belief": {"track": 3}}, "belief.track=3: no such belief model"),
    ({"belief": {"track": "particle"}}, "belief.track='particle': no such belief model"),
])
def test_track_is_validated(over, match):
    with pytest.raises(ConfigError, match=match):
        _cfg(**over)


class _Frozen(BeliefModel):
    """Never updates: the prior is all it ever believes."""

    stochastic = False

    def __init__(self, prior, cfg, rng):
        assert rng is None
        self._b, self._seen = prior, 0

    def observe(self, paths, failed, lethality, malfunctions, failure_model):
        self._seen += sum(1 for p in paths if p.size)
        return np.empty(0, dtype=np.int64)

    def marginals(self):
        return self._b

    def diagnostics(self):
        return {"frozen_seen": float(self._seen)}


@pytest.fixture
def frozen():
    register_belief("frozen_test")(_Frozen)
    yield
    del beliefs._BUILTIN["frozen_test"]


def test_a_registered_model_is_selected_tracked_and_scored(frozen):
    rows = simulate(_cfg(planner={"name": "tid"}, belief={"model": "frozen_test"}), 1, 0)
    assert {r["entropy"] for r in rows} == {1.0}  # never learns, so the map keeps its entropy
    assert len({r["brier"] for r in rows}) == 1 and len({r["logloss"] for r in rows}) == 1
    per_round = {r["round"]: r["frozen_seen"] for r in rows}
    assert list(per_round.values()) == [float(k) for k in range(1, len(per_round) + 1)]
    tracked = simulate(_cfg(planner={"name": "tid"}, belief={"track": "frozen_test"}), 1, 0)
    plain = simulate(_cfg(planner={"name": "tid"}), 1, 0)
    assert [[r[k] for k in DECISION] for r in tracked] == [[r[k] for k in DECISION] for r in plain]
    assert {r["entropy_frozen_test"] for r in tracked} == {1.0}
    assert tracked[-1]["mf_gap"] > 0 and "gap" not in tracked[-1]
    both = simulate(_cfg(planner={"name": "tid"}, belief={"model": "frozen_test", "track": "joint"}), 1, 0)
    assert both[-1]["gap"] > 0 and "mf_gap" not in both[-1]
    assert {"entropy_frozen_test", "entropy_joint", "joint_stderr", "frozen_seen"} <= set(both[-1])


def test_mutual_info_needs_a_model_that_samples(frozen):
    with pytest.raises(ConfigError, match="planner.objective=mutual_info: needs belief.model=joint or another model"):
        _cfg(planner={"name": "std_itp", "objective": "mutual_info"}, belief={"model": "frozen_test"})


def test_a_diagnostics_column_may_not_shadow_a_row_column(frozen):
    class Loud(_Frozen):
        def diagnostics(self):
            return {"entropy": 0.0}

    register_belief("loud_test")(Loud)
    try:
        with pytest.raises(beliefs.BeliefModelError, match="belief model loud_test: diagnostics column 'entropy'"):
            simulate(_cfg(belief={"model": "loud_test"}), 0, 0)
    finally:
        del beliefs._BUILTIN["loud_test"]


def test_diagnostics_columns_keep_their_type(frozen):
    class Flagged(_Frozen):
        def diagnostics(self):
            return {"flag_converged": np.bool_(True), "flag_sweeps": np.int64(3), "flag_err": 0.5}

    register_belief("flagged_test")(Flagged)
    try:
        row = simulate(_cfg(belief={"model": "flagged_test"}), 0, 0)[0]
    finally:
        del beliefs._BUILTIN["flagged_test"]
    assert [type(row[k]) for k in ("flag_converged", "flag_sweeps", "flag_err")] == [bool, int, float]


def test_only_belief_models_register():
    with pytest.raises(TypeError, match="is not a subclass of bapp.model.beliefs.BeliefModel"):
        register_belief("bad")(dict)
    with pytest.raises(TypeError, match="already registered by bapp.model.beliefs.MeanField"):
        register_belief("mean_field")(_Frozen)
