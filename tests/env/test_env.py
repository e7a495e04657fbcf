"""bapp.env: the Gymnasium and PettingZoo environments are the mission of simulate, stepped.

The API checkers of both libraries, the replay identity (a bapp planner acting through the
environment gives simulate's records, row for row), seeding, masks, rewards and bad input.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import bapp.env  # noqa: E402  (registers bapp/HazardMapping-v0)
from bapp.model import world as _world  # noqa: E402
from bapp.env import ENV_ID, EpisodeOverError, InvalidActionError, MaskedActionError, PlannerReplay  # noqa: E402
from bapp.entropy import behavioral  # noqa: E402
from bapp.model.mission import simulate, streams  # noqa: E402

from conftest import REPO, subprocess_env  # noqa: E402

# five robots in sectors, TID's high-fidelity robot, and a base that moves (every 2 rounds, a lower
# bar of safety than the preset's, so that it does move in the few rounds a fast test runs)
TEAM = ["team=relocating", "planner=tid", "grid.rows=20", "grid.cols=20", "team.explorers=5", "lethality=0.7",
        "team.relocate_every=2", "team.tau_safe=0.55", "rounds=10"]


def make(overrides=(), **kw):
    return gym.make(ENV_ID, overrides=list(overrides), **kw)


def same_rows(a: list, b: list) -> None:
    assert len(a) == len(b) and len(a) > 0
    for i, (x, y) in enumerate(zip(a, b)):
        assert x.keys() == y.keys(), i
        for k in x:
            u, v = x[k], y[k]
            if isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v):
                continue
            assert u == v, (i, k, u, v)


def random_episode(env, seed, trial=None, rng=None):
    rng = rng or np.random.default_rng(seed)
    obs, info = env.reset(seed=seed, options=None if trial is None else {"trial": trial})
    total, steps, term = 0.0, 0, False
    while not term:
        mask = info["action_mask"]
        a = int(rng.choice(np.flatnonzero(mask)))
        obs, r, term, trunc, info = env.step(a)
        assert not trunc
        total += r
        steps += 1
    return total, steps


# ------------------------------------------------------------------ API checkers
@pytest.mark.parametrize("overrides,masked", [([], "raise"), (["experiment=fig5a", "team.explorers=3"], "ignore"),
                                              (["grid.allow_stay=true", "grid.allow_revisit=true"], "raise"),
                                              (TEAM, "ignore")])
def test_check_env_passes_without_warnings(overrides, masked):
    from gymnasium.utils.env_checker import check_env

    env = make(overrides, masked=masked).unwrapped
    # check_env steps one action of the space before it seeds the space; unseeded, that draw came
    # from the OS, and with allow_stay it was "stay" at the start (masked: raises, by design) in
    # about 1 run in 9. Seeded, every run checks the same actions.
    env.action_space.seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning of the checker fails the test
        check_env(env)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_steps_both_copies_like_single_envs(mode):
    n = 2
    vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode=mode, overrides=["rounds=3"])
    try:
        obs, info = vec.reset(seed=[5, 6])
        singles = [make(["rounds=3"]) for _ in range(n)]
        s_obs = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
        for i in range(n):
            np.testing.assert_array_equal(obs["belief"][i], s_obs[i]["belief"])
        for _ in range(30):  # through the first round's outcome (T = 15 moves a round)
            actions = np.array([int(np.flatnonzero(m)[0]) for m in info["action_mask"]])
            obs, r, term, trunc, info = vec.step(actions)
            for i, e in enumerate(singles):
                o, rr, t, _, _ = e.step(int(actions[i]))
                np.testing.assert_array_equal(obs["belief"][i], o["belief"])
                assert r[i] == rr and term[i] == t
    finally:
        vec.close()


def test_parallel_api_and_seed_tests_pass():
    from pettingzoo.test import parallel_api_test
    from pettingzoo.test.seed_test import parallel_seed_test

    for ov in (["experiment=fig5a", "team.explorers=3", "rounds=4"], TEAM[:-1] + ["rounds=4", "team.pool=12"]):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            parallel_api_test(bapp.env.parallel_env(ov), num_cycles=1000)
            parallel_seed_test(lambda: bapp.env.parallel_env(ov, masked="ignore"), num_cycles=100)


def test_gymnasium_make_with_module_prefix_imports_bapp_env():
    code = ("import gymnasium as g; e = g.make('bapp.env:bapp/HazardMapping-v0', overrides=['rounds=2']); "
            "o, i = e.reset(seed=1); print(int(i['action_mask'].sum()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=subprocess_env(),
                         cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "8"  # the base in the middle: all 8 neighbours are open


# ------------------------------------------------------------------ the same dynamics as simulate
@pytest.mark.parametrize("planner", ["random", "std_itp", "sig", "tid"])
def test_each_builtin_planner_through_the_env_gives_simulates_records(planner):
    env = PlannerReplay(make([f"planner={planner}", "rounds=25", "lethality=0.7"]))
    for seed, trial in ((3, 2), (0, 0)):
        records = env.run(seed, trial)
        same_rows(records, simulate(env.unwrapped.composed.mission, seed, trial))


def test_a_relocating_team_with_hifi_robots_through_the_env_gives_simulates_records():
    env = PlannerReplay(make(TEAM))
    records = env.run(3, 1)
    same_rows(records, simulate(env.unwrapped.composed.mission, 3, 1))
    bases = {(r["base_row"], r["base_col"]) for r in records}
    assert len(bases) > 1, "the base never moved: relocation not exercised"
    assert any(r["kind"] == "hifi" for r in records), "no high-fidelity robot sent: TID's trigger not exercised"


def test_the_team_env_with_the_planners_paths_gives_simulates_records():
    env = bapp.env.parallel_env(TEAM)
    env.round_hook = lambda ep: setattr(ep, "adopted", ep.mission.plan_round(ep.round))
    obs, infos = env.reset(seed=4, options={"trial": 2})
    while env.agents:
        ep = env.episode
        actions = {}
        for a in env.agents:
            j = int(a.split("_")[1])
            w, plan = ep.walks[j], ep.adopted[j].cells
            if w.done:
                actions[a] = 0
                continue
            nxt = int(plan[len(w.path)])
            actions[a] = int(np.flatnonzero(w.table[w.pos] == nxt)[0])
        obs, rew, term, trunc, infos = env.step(actions)
    same_rows(env.records, simulate(env.composed.mission, 4, 2))


# ------------------------------------------------------------------ seeding
def test_reset_with_seed_and_trial_is_bapp_runs_trial():
    env = make(["lethality=0.7"])
    env.reset(seed=11, options={"trial": 7})
    cfg = env.unwrapped.composed.mission
    truth = _world.generate(cfg, streams(11, 7)["world"]).truth
    np.testing.assert_array_equal(env.unwrapped.episode.mission.world.truth, truth)
    # reset() without a seed goes on with the next trial of the same seed, as bapp-run numbers them
    env.reset()
    np.testing.assert_array_equal(env.unwrapped.episode.mission.world.truth,
                                  _world.generate(cfg, streams(11, 8)["world"]).truth)
    assert env.unwrapped.trial == 8


def test_same_seed_same_episode_other_trial_other_map():
    a, b = make(["rounds=4"]), make(["rounds=4"])
    assert random_episode(a, 2, 0) == random_episode(b, 2, 0)
    a.reset(seed=2, options={"trial": 1})
    b.reset(seed=2, options={"trial": 0})
    assert not np.array_equal(a.unwrapped.episode.mission.world.truth, b.unwrapped.episode.mission.world.truth)


# ------------------------------------------------------------------ masks and observations
@pytest.mark.parametrize("overrides", [[], ["grid.allow_stay=true", "grid.allow_revisit=true"], TEAM])
def test_masks_allow_exactly_the_moves_a_planner_may_make(overrides):
    env = make(overrides).unwrapped
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=1)
    moves = env.moves
    rows, cols = env.config.grid.rows, env.config.grid.cols
    revisit = env.config.grid.allow_revisit
    for _ in range(400):
        mask = info["action_mask"]
        r, c = obs["position"]
        for a, (dr, dc) in enumerate(moves):
            rr, cc = r + dr, c + dc
            inside = 0 <= rr < rows and 0 <= cc < cols
            ok = inside and obs["allowed"][rr, cc] == 1 and (revisit or obs["visited"][rr, cc] == 0)
            assert mask[a] == int(ok), (a, (r, c), overrides)
        assert obs["allowed"][tuple(obs["base"])] == 0  # a path never enters the base
        obs, _, term, _, info = env.step(int(rng.choice(np.flatnonzero(mask))))
        if term:
            obs, info = env.reset()


def test_observation_fields_follow_the_episode():
    env = make(["rounds=3"]).unwrapped
    obs, info = env.reset(seed=0)
    T = env.config.path_length
    assert obs["steps_left"][0] == T and obs["visited"].sum() == 0
    assert tuple(obs["position"]) == tuple(obs["base"]) == env.config.base_cell
    assert obs["rounds_left"][0] == 2 and obs["robots_left"][0] == env.config.robot_pool
    for k in range(1, T):
        obs, r, term, _, info = env.step(int(np.flatnonzero(info["action_mask"])[0]))
        assert obs["steps_left"][0] == T - k and obs["visited"].sum() == k and r == 0.0
    np.testing.assert_allclose(obs["lethality"], env.episode.mission.trip.lam)


# ------------------------------------------------------------------ reward
def test_shannon_rewards_sum_to_the_records_entropy_drop_less_the_loss_cost():
    env = make(["rounds=30", "lethality=0.7", "env.loss_cost=0.25"])
    total, _ = random_episode(env, 9)
    rec = env.unwrapped.records
    assert rec[-1]["robots_lost"] > 0
    assert total == pytest.approx(1.0 - rec[-1]["entropy"] - 0.25 * rec[-1]["robots_lost"], abs=1e-12)


def test_behavioral_reward_is_the_drop_of_the_behavioral_map_entropy():
    env = make(["rounds=10", "env.reward=behavioral", "env.alpha=0.5"])
    total, _ = random_episode(env, 4)
    b0 = float(np.sum(behavioral(np.asarray(bapp.model.mission.initial_belief(env.unwrapped.config)), 0.5)))
    b1 = float(np.sum(behavioral(env.unwrapped.episode.mission.beliefs.belief, 0.5)))
    assert total == pytest.approx((b0 - b1) / b0, abs=1e-12)
    shannon = make(["rounds=10"])
    assert random_episode(shannon, 4)[0] != pytest.approx(total, abs=1e-9)  # alpha 0.5 weighs cells otherwise


# ------------------------------------------------------------------ bad input
def test_a_bad_override_is_bapp_runs_one_line(capsys):
    from bapp.cli import main

    for bad in (["lethality=7"], ["grid.rowz=3"], ["env.reward=nope"]):
        code = main(bad)
        assert code == 2
        line = capsys.readouterr().err.strip().splitlines()[-1]
        with pytest.raises(ValueError) as exc:
            make(bad)
        assert str(exc.value) == line, (bad, line)
    with pytest.raises(ValueError, match="several values"):
        make(["lethality=0.7,0.9"])  # a sweep: an environment runs one config


def test_actions_outside_the_space_masked_or_after_the_end_are_named_errors():
    env = make(["rounds=1", "team=radial", "team.explorers=3", "grid.rows=6", "grid.cols=6"])
    obs, info = env.reset(seed=0)
    for bad in (-1, 8, 2.0, "up", None, True):
        with pytest.raises(InvalidActionError, match="outside the action space"):
            env.step(bad)
    masked = int(np.flatnonzero(info["action_mask"] == 0)[0])
    with pytest.raises(MaskedActionError, match=f"action {masked} .*masked"):
        env.step(masked)
    term = False
    while not term:
        _, _, term, _, info = env.step(int(np.flatnonzero(info["action_mask"])[0]))
    assert info["action_mask"].sum() == 0
    with pytest.raises(EpisodeOverError, match="after the episode ended"):
        env.step(0)
    with pytest.raises(ValueError, match="trial"):
        env.reset(options={"trial": -1})


def test_a_masked_action_under_ignore_changes_nothing():
    env = make(["team=radial", "team.explorers=3", "grid.rows=6", "grid.cols=6"], masked="ignore").unwrapped
    obs, info = env.reset(seed=0)
    masked = int(np.flatnonzero(info["action_mask"] == 0)[0])
    obs2, r, term, trunc, info2 = env.step(masked)
    assert info2["masked"] and r == 0.0 and not term
    for k in obs:
        np.testing.assert_array_equal(obs[k], obs2[k])


# ------------------------------------------------------------------ docs/env.md
def doc_blocks(heading: str) -> list[str]:
    text = (REPO / "docs" / "env.md").read_text()
    start = text.index(heading)
    section = text[start:text.index("\n## ", start + 1) if "\n## " in text[start + 1:] else len(text)]
    return [b.partition("\n")[2] for b in section.split("```")[1::2] if b.startswith("python")]


def test_the_docs_loop_of_your_own_rl_library_runs(capsys):
    (code,) = doc_blocks("## Bringing your own RL library")
    exec(compile(code, "docs/env.md", "exec"), {})
    ret, entropy = (float(x) for x in capsys.readouterr().out.split())
    assert ret == pytest.approx(1.0 - entropy, abs=1e-12)


def test_the_docs_team_loop_runs():
    (code,) = doc_blocks("## The team: PettingZoo")
    code = code.replace('"team.explorers=5"]', '"team.explorers=5", "rounds=3"]')
    scope: dict = {}
    exec(compile(code, "docs/env.md", "exec"), scope)
    assert not scope["env"].agents and len(scope["env"].records) == 15
