"""planner=learned: a policy file read by a numpy forward pass, refused in one line when it
cannot be used, and planning the moves the same policy makes in the environment."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bapp.env.learned import SHIPPED, LearnedPlanner
from bapp.env.policy import FEATURES, PolicyError, load_policy, n_features, save_policy
from bapp.model.mission import simulate


def random_policy(path, n_actions=8, hidden=16, seed=0, **meta):
    rng = np.random.default_rng(seed)
    d = [n_features(), hidden, n_actions]
    layers = [(rng.normal(0, 1 / np.sqrt(a), (a, b)), rng.normal(0, 0.1, b)) for a, b in zip(d[:-1], d[1:])]
    return save_policy(path, layers, {"n_actions": n_actions, "allow_stay": n_actions == 9, **meta})


def _rewrite_meta(path, **changes):
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data["meta"]))
    meta.update(changes)
    data["meta"] = np.array(json.dumps(meta))
    np.savez(path, **data)


def bapp_run(argv, capsys) -> tuple[int, str]:
    from bapp.cli import main

    code = main(argv)
    return code, capsys.readouterr().err.strip()


def test_the_shipped_policy_loads_and_plans_a_trial():
    assert SHIPPED.is_file()
    pol = load_policy(SHIPPED, 8)
    assert pol.meta["features"] == FEATURES and pol.meta["training"]["steps"] > 0
    from bapp.env._compose import compose

    rows = simulate(compose(["planner=learned", "rounds=5"]).mission, 0, 0)
    assert len(rows) == 5 and all(r["planner"] == "learned" and 1 <= r["path_len"] <= 15 for r in rows)
    for r in rows:  # a path of moves to neighbours, self-avoiding, never on the base
        rc = np.divmod(np.asarray(r["path_cells"]), 10)
        assert np.all(np.abs(np.diff(rc, axis=1)).max(axis=0) == 1) and len(set(r["path_cells"])) == r["path_len"]
        assert 55 not in r["path_cells"]


@pytest.mark.parametrize("spoil", ["missing", "garbage", "truncated", "layout", "model_version", "moves", "shape"])
def test_an_unusable_policy_file_is_one_line_naming_it(tmp_path, capsys, spoil):
    path = tmp_path / "p.npz"
    random_policy(path)
    if spoil == "missing":
        path = tmp_path / "nope.npz"
    elif spoil == "garbage":
        path.write_bytes(b"\x00not a policy" * 10)
    elif spoil == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    elif spoil == "layout":
        _rewrite_meta(path, features="window3-v0")
    elif spoil == "model_version":
        _rewrite_meta(path, model_version=-1)
    elif spoil == "moves":
        random_policy(path, n_actions=9)  # trained with grid.allow_stay=true, run on a grid without
    elif spoil == "shape":
        _rewrite_meta(path, n_features=n_features())
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
        data["w0"] = data["w0"][:-3]
        np.savez(path, **data)
    code, err = bapp_run(["planner=learned", f"planner.policy={path}", "trials=1", "rounds=2",
                          f"results_dir={tmp_path / 'res'}"], capsys)
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("bapp-run: error: planner.policy=") and str(path) in lines[0], err
    assert "Traceback" not in err
    with pytest.raises(PolicyError):
        load_policy(path, 8)


@pytest.mark.parametrize("overrides", [["rounds=20"], ["experiment=fig5a", "team.explorers=5", "rounds=6"],
                                       ["grid.rows=30", "grid.cols=30", "team=radial", "team.explorers=3",
                                        "rounds=5"]])
def test_the_planner_makes_the_moves_the_policy_makes_in_the_env(tmp_path, overrides):
    gym = pytest.importorskip("gymnasium")
    import bapp.env  # noqa: F401
    from bapp.env.learned import policy_for
    from bapp.env.wrappers import PolicyFeatures

    path = str(random_policy(tmp_path / "p.npz", hidden=32, seed=3))
    ov = overrides + ["planner=learned", f"planner.policy={path}"]
    env = PolicyFeatures(gym.make("bapp/HazardMapping-v0", overrides=ov))
    pol = policy_for(path, 8)
    obs, info = env.reset(seed=5, options={"trial": 1})
    term = False
    while not term:
        obs, r, term, _, info = env.step(pol.act(obs, info["action_mask"]))
    sim = simulate(env.unwrapped.composed.mission, 5, 1)
    assert [r["path_cells"] for r in env.unwrapped.records] == [r["path_cells"] for r in sim]
    assert len({len(r["path_cells"]) for r in sim}) >= 1 and any(r["path_len"] > 1 for r in sim)


def test_the_learned_planner_draws_nothing_and_plans_within_its_region():
    from bapp.env._compose import compose
    from bapp.model.mission import Mission

    m = Mission(compose(["team=radial", "team.explorers=4", "grid.rows=12", "grid.cols=12",
                         "planner=learned"]).mission, 1, 0)
    rnd = m.begin_round()
    state = m.planner.rng.bit_generator.state
    plans = m.plan_round(rnd)
    assert isinstance(m.planner, LearnedPlanner) and m.planner.rng.bit_generator.state == state
    for j, p in enumerate(plans):
        assert p.cells.size and all(rnd.allowed(j)[c] for c in p.cells)
        assert len(set(p.cells.tolist())) == p.cells.size  # no revisits
