"""Strict booleans, keys a config does not read, assumed models that cannot explain the world
(issue 21, item 5).

Facts tested: a boolean key takes only true or false on the command line; a key the mission
does not read leaves the rows unchanged (run both values, compare) and is therefore left out
of the config hash, with a note; an assumed model that gives probability zero to outcomes
the world produces is refused up front -- and, bypassing that check, such a mission does
stop with ImpossibleOutcome, while a neighbouring assumption that keeps every outcome
possible runs to the end.
"""

from __future__ import annotations

import pandas as pd
import pytest

from bapp.model import config as config_mod
from bapp.model import mission
from bapp.run import runner, sweep
from bapp.belief import ImpossibleOutcome
from bapp.cli import main
from bapp.model.config import ConfigError, MissionConfig, unread_keys

BASE = {"rounds": 6, "path_length": 5, "grid": {"rows": 7, "cols": 7}, "planner": {"name": "tid"}}


def _with(data: dict, key: str, value) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    *path, last = key.split(".")
    here = out
    for p in path:
        here = here.setdefault(p, {})
    here[last] = value
    return out


# ---------------------------------------------------------------------- booleans
@pytest.mark.parametrize("arg", ["belief.track_joint=2", "belief.track_joint=1", "belief.track_joint=yes",
                                 "team.relocate=0", "grid.allow_stay='true'", "planner.trigger=on"])
def test_a_boolean_is_true_or_false(tmp_path, capsys, monkeypatch, arg):
    monkeypatch.chdir(tmp_path)
    args = ["planner=tid", arg] if arg.startswith("planner.") else [arg]
    assert main([*args, "results_dir=r"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    key = arg.split("=")[0]
    assert len(err) == 1 and err[0].startswith(f"bapp-run: error: {key}=") and "true or false" in err[0], err
    assert list(tmp_path.iterdir()) == []
    assert main(["-m", f"{key}=true,{arg.split('=', 1)[1]}", *args[:-1], "results_dir=r"]) == 2  # in a sweep too
    assert "true or false" in capsys.readouterr().err


def test_true_and_false_still_compose():
    jobs = sweep.compose_jobs(["-m", "belief.track_joint=true,false", "team.relocate=True"], check_dirs=False).jobs
    assert [j.mission.belief.track_joint for j in jobs] == [True, False] and jobs[0].mission.team.relocate is True


# ---------------------------------------------------------------------- unread keys
UNREAD = [  # (base config, key, another value): the key is not read by that config
    ({}, "team.relocation_score", "nonempty"),
    ({}, "team.tau_safe", 0.05),
    ({}, "team.search_radius", 1),
    ({}, "world.count", 9),
    ({}, "world.radius", 4.0),
    ({"world": {"hazard": "clusters"}}, "world.density", 0.7),
    ({}, "world.lethality_known", False),
    ({}, "belief.samples", 40),
    ({}, "belief.exact_max", 3),
    ({}, "belief.mi_samples", 7),
    ({"budget": {"energy": 6}}, "path_length", 11),
]


@pytest.mark.parametrize("base, key, value", UNREAD, ids=[k for _, k, _ in UNREAD])
def test_an_unread_key_changes_no_row_and_no_hash(base, key, value):
    a = MissionConfig.from_dict({**BASE, **base})
    b = MissionConfig.from_dict(_with({**BASE, **base}, key, value))
    assert key in unread_keys(a) and key in unread_keys(b)
    ra, rb = pd.DataFrame(mission.simulate(a, 3, 0)), pd.DataFrame(mission.simulate(b, 3, 0))
    pd.testing.assert_frame_equal(ra, rb)  # the fact the hash relies on
    assert runner.config_hash(a, 3) == runner.config_hash(b, 3)


@pytest.mark.parametrize("base, key, value", [
    ({"team": {"relocate": True, "explorers": 2}}, "team.tau_safe", 0.05),
    ({"world": {"hazard": "clusters"}}, "world.count", 9),
    ({"belief": {"track_joint": True}}, "belief.exact_max", 3),
    ({}, "path_length", 11),
], ids=["tau_safe-relocating", "count-clusters", "exact_max-joint", "path_length"])
def test_a_key_that_is_read_keeps_its_own_hash(base, key, value):
    a = MissionConfig.from_dict({**BASE, **base})
    b = MissionConfig.from_dict(_with({**BASE, **base}, key, value))
    assert key not in unread_keys(a)
    assert runner.config_hash(a, 3) != runner.config_hash(b, 3)


def test_an_unread_key_on_the_command_line_is_noted(tmp_path):
    plan = sweep.compose_jobs(["team.relocation_score=nonempty", "lethality=0.7"], check_dirs=False)
    assert plan.note is not None and plan.note.count("\n") == 0
    assert "team.relocation_score is not read (team.relocate=false)" in plan.note and "lethality" not in plan.note
    plain = sweep.compose_jobs(["lethality=0.7"], check_dirs=False)
    assert plain.note is None and plain.jobs[0].config_hash == plan.jobs[0].config_hash


# ---------------------------------------------------------------------- impossible assumptions
IMPOSSIBLE = [
    {"belief": {"lethality": 1.0, "malfunction": 0.0}, "robots": {"explorer_malfunction": 0.3}},
    {"belief": {"malfunction": 0.0}, "lethality": 1.0, "robots": {"explorer_malfunction": 0.3}},
    {"belief": {"lethality": 1.0, "malfunction": 0.0}, "lethality": 0.6, "robots": {"explorer_malfunction": 0.0}},
    {"belief": {"lethality": 0.0, "malfunction": 0.0}},
]


@pytest.mark.parametrize("data", IMPOSSIBLE, ids=["lam1-gamma0", "world-lam1-gamma0", "lam1-vs-0.6", "lam0-gamma0"])
def test_an_assumption_that_cannot_explain_the_world_is_refused_and_would_stop_the_mission(data, monkeypatch):
    with pytest.raises(ConfigError, match="^belief.*(probability zero|never fails)"):
        MissionConfig.from_dict({**BASE, **data})
    # what the check prevents: without it, a mission meets an outcome of probability zero
    monkeypatch.setattr(config_mod, "_check_assumptions", lambda cfg: None)
    cfg = MissionConfig.from_dict({**BASE, **data, "rounds": 40, "planner": {"name": "random"}})
    with pytest.raises(ImpossibleOutcome):
        for trial in range(10):
            mission.simulate(cfg, 0, trial)


@pytest.mark.parametrize("data", [
    {"belief": {"lethality": 0.99, "malfunction": 0.0}, "robots": {"explorer_malfunction": 0.3}},
    {"belief": {"lethality": 1.0, "malfunction": 0.01}, "robots": {"explorer_malfunction": 0.3}},
    {"belief": {"lethality": 1.0, "malfunction": 0.0}, "lethality": 1.0, "robots": {"explorer_malfunction": 0.0}},
], ids=["lam0.99-gamma0", "lam1-gamma0.01", "matches-the-world"])
def test_an_assumption_that_keeps_every_outcome_possible_runs(data):
    cfg = MissionConfig.from_dict({**BASE, **data, "rounds": 40, "planner": {"name": "random"}})
    for trial in range(10):
        assert len(mission.simulate(cfg, 0, trial)) == 40
