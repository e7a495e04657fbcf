"""The conventions of bapp's commands: --version, the run folder's bapp.log, python -m bapp,
and bapp.results.load warning when a selection mixes configurations."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from bapp import MODEL_VERSION, __version__, results
from bapp.run import runner
from bapp.model.config import ConfigError, MissionConfig
from conftest import fake_spec, fake_trial, subprocess_env

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")


def _run(argv, cwd, **kw):
    return subprocess.run(argv, cwd=cwd, env=subprocess_env(), capture_output=True, text=True, timeout=300, **kw)


def test_version_names_bapp_the_model_and_the_commit(tmp_path):
    from bapp.run.provenance import git_state

    p = _run([BAPP_RUN, "--version"], tmp_path)
    assert p.returncode == 0, p.stderr
    commit, dirty = git_state()
    assert commit is not None  # the tests run from a checkout
    assert p.stdout.strip().startswith(f"bapp {__version__}, model version {MODEL_VERSION}, git commit {commit[:12]}")
    assert ("uncommitted" in p.stdout) == bool(dirty)
    assert "Hydra" not in p.stdout


def test_version_of_an_installed_package_without_git_says_so(monkeypatch):
    from bapp.cli import run as cli
    from bapp.run import provenance

    monkeypatch.setattr(provenance, "git_state", lambda: (None, None))
    assert cli.version() == (f"bapp {__version__}, model version {MODEL_VERSION}, git commit unknown "
                             "(an installed package, not a git checkout)")


def test_the_run_folder_log_holds_the_summary_notes_and_warnings(tmp_path):
    argv = [BAPP_RUN, "+experiment=smoke", "trials=2", "workers=1", "runner.progress=false", "results_dir=res",
            f"runner.trial_fn={fake_spec(fake_trial)}", "hydra.run.dir=run1"]
    assert _run(argv, tmp_path).returncode == 0
    (h,) = results.load(tmp_path / "res")["config_hash"].unique()
    (tmp_path / "res" / h / "stray.txt").write_text("not a part file")
    p = _run([*argv[:-1], "hydra.run.dir=run2"], tmp_path)
    assert p.returncode == 0, p.stderr
    first, second = (tmp_path / "run1" / "bapp.log").read_text(), (tmp_path / "run2" / "bapp.log").read_text()
    for log in (first, second):
        assert f"config {h}: 2 trials" in log and "final entropy (95% CI)" in log  # the summary printed
        assert "declares a sweep over" in log  # the note printed before the job
    assert "stray.txt" in second and "ForeignFileWarning" in second and "stray.txt" not in first
    assert "stray.txt" in p.stderr  # the console keeps its own line


def test_python_m_bapp_prints_usage_and_honours_or_refuses_overrides(tmp_path):
    p = _run([sys.executable, "-m", "bapp", "--help"], tmp_path)
    assert p.returncode == 0 and p.stdout.startswith("usage: python -m bapp [PLANNER] [KEY=VALUE ...]")
    p = _run([sys.executable, "-m", "bapp", "tid", "lethality=0.7", "rounds=2", "grid.rows=6", "grid.cols=6",
              "path_length=4"], tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[0] == "one trial: planner=tid, 6x6, lethality=0.7, T=4, 2 deployments"
    assert len(p.stdout.splitlines()) == 2 + 2  # header lines and one line per deployment
    for args, line in ((["tid", "lethalty=0.7"], "lethalty: unknown key; allowed: "),
                       (["tid", "lethality=2"], "lethality=2: must be a probability"),
                       (["tid", "rounds"], "'rounds': not a KEY=VALUE override"),
                       (["astar"], "planner.name='astar': must be one of random, std_itp, sig, tid")):
        p = _run([sys.executable, "-m", "bapp", *args], tmp_path)
        assert p.returncode == 2 and p.stdout == ""
        assert p.stderr.startswith(f"python -m bapp: error: {line}") and p.stderr.count("\n") == 1, p.stderr


def test_the_quick_look_parses_dotted_keys_as_yaml():
    from bapp.__main__ import parse

    assert parse(["sig", "grid.rows=12", "belief.lethality=null", "team.relocate=true", "planner.beam_width=8"]) == {
        "planner": {"name": "sig", "beam_width": 8}, "grid": {"rows": 12}, "belief": {"lethality": None},
        "team": {"relocate": True}}
    with pytest.raises(ConfigError, match="lethality.x=1: lethality is not a section"):
        parse(["lethality=0.7", "lethality.x=1"])


def _store(root, **keys):
    cfg = MissionConfig.from_dict({"experiment": "mix", "path_length": 4, "grid": {"rows": 5, "cols": 5}, **keys})
    return runner.run(cfg, trials=2, seed=keys.pop("seed", 0), results_dir=root, workers=1,
                      options=runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False)).config_hash


def test_load_warns_naming_hashes_and_keys_when_a_selection_mixes_configurations(tmp_path):
    a = _store(tmp_path, rounds=3)
    b = _store(tmp_path, rounds=5)
    c = _store(tmp_path, rounds=3, planner={"name": "tid"})  # another cell: not a mix
    with pytest.warns(results.MixedConfigWarning) as info:
        df = results.load(tmp_path, planner="sig")
    assert set(df["config_hash"]) == {a, b}
    (w,) = info.list
    text = str(w.message)
    assert f"{min(a, b)} (rounds=" in text and f"{max(a, b)} (rounds=" in text
    assert "they differ in rounds;" in text and "config_hash=" in text and c not in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert set(results.load(tmp_path, config_hash=a)["config_hash"]) == {a}
        assert set(results.load(tmp_path, config_hash=[a, c])["config_hash"]) == {a, c}
        assert set(results.load(tmp_path, planner="tid")["config_hash"]) == {c}


def test_a_bad_value_is_one_line_and_the_debug_switch_adds_its_traceback(tmp_path):
    argv = [BAPP_RUN, "lethality=2", "results_dir=res"]
    plain = _run(argv, tmp_path)
    assert plain.returncode == 2 and plain.stderr == "bapp-run: error: lethality=2.0: must be a probability in [0, 1]\n"
    env = subprocess_env(BAPP_DEBUG="1")
    p = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "Traceback (most recent call last)" in p.stderr and "bapp/model/config.py" in p.stderr
    assert p.stderr.splitlines()[-1] == plain.stderr.strip()
