import dataclasses

import numpy as np
import pytest

from bapp.model.config import ConfigError
from bapp.model.mission import simulate
from configs import mission_config

SPEC_COLUMNS = {"experiment", "planner", "lethality", "rows", "cols", "path_length", "n_robots", "trial",
                "round", "robot", "kind", "alpha", "hifi_triggered", "path_cells", "failed", "entropy",
                "robots_lost", "brier", "seed"}


def cfg_of(**kw):
    return mission_config({"rounds": 12, "grid": {"rows": 7, "cols": 7}, "path_length": 6}, **kw)


def _strip(records):
    return [{k: (v if not (isinstance(v, float) and np.isnan(v)) else "nan") for k, v in r.items()} for r in records]


@pytest.mark.parametrize("planner", ["random", "std_itp", "sig", "tid"])
def test_same_seed_same_records_different_seed_differs(planner):
    cfg = cfg_of(planner={"name": planner})
    a, b = simulate(cfg, 3, 1), simulate(cfg, 3, 1)
    assert _strip(a) == _strip(b)
    c = simulate(cfg, 4, 1)
    d = simulate(cfg, 3, 2)
    assert _strip(a) != _strip(c) and _strip(a) != _strip(d)


def test_records_have_spec_columns_and_consistent_counts():
    cfg = cfg_of(planner={"name": "tid"}, team={"explorers": 3})
    recs = simulate(cfg, 0, 5)
    assert SPEC_COLUMNS <= set(recs[0])
    assert len(recs) == cfg.rounds * 3
    assert [r["round"] for r in recs] == [k for k in range(1, 13) for _ in range(3)]
    assert [r["robot"] for r in recs] == [0, 1, 2] * 12
    lost = 0
    for rnd in range(1, 13):
        rows = [r for r in recs if r["round"] == rnd]
        lost += sum(r["failed"] for r in rows)
        assert all(r["robots_lost"] == lost for r in rows)
        assert len({r["entropy"] for r in rows}) == 1
    assert all(r["trial"] == 5 and r["seed"] == 0 for r in recs)
    assert all(0 <= r["entropy"] <= 1.0 + 1e-12 and 0 <= r["brier"] <= 1 for r in recs)


def test_every_planner_faces_the_same_hazard_map_in_a_trial():
    truths = {}
    for planner in ["random", "std_itp", "sig", "tid"]:
        seen = []
        simulate(cfg_of(planner={"name": planner}, rounds=1), 11, 2, observer=lambda s: seen.append(s.truth))
        truths[planner] = seen[0]
    ref = truths["random"]
    assert all(np.array_equal(ref, t) for t in truths.values())
    other = []
    simulate(cfg_of(rounds=1), 11, 3, observer=lambda s: other.append(s.truth))
    assert not np.array_equal(ref, other[0])


def test_paths_stay_in_their_sector_and_start_at_base():
    states = []
    cfg = cfg_of(planner={"name": "sig"}, grid={"rows": 12, "cols": 12}, team={"explorers": 5, "relocate": True,
                 "relocate_every": 2})
    simulate(cfg, 1, 0, observer=states.append)
    assert len(states) == cfg.rounds
    for s in states:
        for j, path in enumerate(s.paths):
            # a robot only stays home when its sector is empty (the base moved to the border)
            assert len(path) >= 1 or not (s.sectors == j).any()
            assert all(s.sectors[r, c] == j for r, c in path)
            assert (s.base[0], s.base[1]) not in {tuple(x) for x in path}


def test_hifi_deployments_use_hifi_malfunction_and_respect_the_pool():
    cfg = cfg_of(planner={"name": "tid"}, rounds=40, team={"hifi_pool": 4})
    recs = simulate(cfg, 2, 0)
    hifi = [r for r in recs if r["kind"] == "hifi"]
    assert 1 <= len(hifi) <= 4
    assert all(r["malfunction"] == 0.01 and r["hifi_triggered"] for r in hifi)
    assert all(r["malfunction"] == 0.1 for r in recs if r["kind"] == "explorer")
    none = simulate(dataclasses.replace(cfg, team=dataclasses.replace(cfg.team, hifi_pool=0)), 2, 0)
    assert not any(r["kind"] == "hifi" for r in none)


def test_relocation_records_base_and_moves_only_to_safe_cells():
    states = []
    cfg = cfg_of(planner={"name": "tid"}, rounds=20, grid={"rows": 12, "cols": 12},
                 team={"explorers": 3, "relocate": True, "relocate_every": 2, "tau_safe": 0.45})
    recs = simulate(cfg, 0, 0, observer=states.append)
    for prev, cur in zip(states, states[1:]):
        if cur.base != prev.base:
            assert prev.belief[cur.base] < 0.45
    bases = {(r["base_row"], r["base_col"]) for r in recs}
    assert (6, 6) in bases


def test_one_robot_team_reproduces_single_robot_mission():
    single = cfg_of(planner={"name": "tid"})
    team = cfg_of(planner={"name": "tid"}, team={"explorers": 1, "partition": "none", "relocate": False})
    assert _strip(simulate(single, 5, 0)) == _strip(simulate(team, 5, 0))


def test_energy_budget_sets_path_length():
    cfg = cfg_of(team={"explorers": 5}, budget={"energy": 21}, grid={"rows": 12, "cols": 12})
    assert cfg.effective_path_length == 4
    recs = simulate(cfg, 0, 0)
    assert all(r["path_length"] == 4 and r["path_len"] <= 4 for r in recs)
    with pytest.raises(ConfigError, match="budget.energy"):
        cfg_of(team={"explorers": 5}, budget={"energy": 4})


def test_exhausted_robot_pool_ends_the_mission():
    cfg = cfg_of(planner={"name": "random"}, rounds=50, team={"pool": 3})
    recs = simulate(cfg, 0, 0)
    assert recs[-1]["robots_lost"] == 3
    assert len(recs) < 50


def test_bad_seed_and_trial():
    with pytest.raises(ValueError, match="seed"):
        simulate(cfg_of(), -1, 0)
    with pytest.raises(ValueError, match="trial"):
        simulate(cfg_of(), 0, 1.5)


def test_reusable_hifi_robots_return_to_the_pool():
    always = {"name": "tid", "theta_early": 2.0, "eps_max": 2.0, "eps_min": 2.0}  # trigger every round from d = 4
    cfg = cfg_of(planner=always, rounds=40, team={"hifi_pool": 2, "hifi_reusable": True},
                 robots={"hifi_malfunction": 0.0}, world={"density": 0.0})
    recs = simulate(cfg, 2, 0)
    # no hazard and no malfunction: a high-fidelity robot always returns and can be sent again
    assert sum(r["kind"] == "hifi" for r in recs) == 40 - 3
    used = simulate(dataclasses.replace(cfg, team=dataclasses.replace(cfg.team, hifi_reusable=False)), 2, 0)
    assert sum(r["kind"] == "hifi" for r in used) == 2


def test_unknown_lethality_plans_with_the_mean():
    from bapp.model.mission import model_lethality
    from bapp.model.world import generate
    cfg = cfg_of(world={"lethality_low": 0.6, "lethality_high": 1.0, "lethality_known": False})
    world = generate(cfg, np.random.default_rng(0))
    assert np.all(model_lethality(cfg, world) == 0.8) and world.lethality.std() > 0
    known = cfg_of(world={"lethality_low": 0.6, "lethality_high": 1.0})
    assert model_lethality(known, world) is world.lethality


def test_per_path_maps_are_the_map_of_each_path():
    from bapp.model.mission import _per_path
    from bapp.model.search import Grid

    grid = Grid(7, 9)
    rng = np.random.default_rng(0)
    for lengths in ([], [0], [5], [3, 0, 4], [0, 0], [1, 6, 2, 0, 9]):
        paths = [rng.integers(0, 63, size=n) for n in lengths]
        got = _per_path(grid.rc, paths)
        want = [grid.rc(c) for c in paths]
        assert len(got) == len(want)
        for g, w in zip(got, want):
            assert g.shape == w.shape and g.dtype == w.dtype and np.array_equal(g, w)
