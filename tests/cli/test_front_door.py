"""The first hour of a new user: every mistake is one line on stderr and exit 2, or it works.

Each case is a command a newcomer typed (from the README, from ``--help``, or by a slip of
the fingers). The entry points run in this process where they can (fast); the console
scripts whose wrapper matters run as subprocesses.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import bapp
import bapp.results
from bapp.cli import main as bapp_run
from bapp.cli._entry import decide_main
from bapp.figures import animate
from bapp.figures import cli as figures_cli
from bapp.run import runner

from conftest import fake_spec, fake_trial, subprocess_env

BIN = Path(sys.executable).parent


def one_error_line(capsys, prog: str) -> str:
    """The one line a refused command printed on stderr (nothing else there, no traceback)."""
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"{prog}: error: "), err
    return lines[0][len(f"{prog}: error: "):]


# ---------------------------------------------------------------- bapp-run
@pytest.mark.parametrize("args, line", [
    # a dry run validates like a run
    (["--cfg", "job", "lethality=1.5"], "lethality=1.5: must be a probability in [0, 1]"),
    (["--cfg", "job", "trials=-1"], "trials=-1: must be an integer in [1, 1000000]"),
    (["--cfg", "hydra", "grid.rows=0"], "grid.rows=0: "),
    # Hydra refuses -m with --cfg: it was a 20-line traceback
    (["-m", "--cfg", "job", "+experiment=fig3"], "--cfg job with -m (--multirun): --cfg job shows the config of "
                                                 "one job, not of a sweep; allowed: one of them"),
    # --help and --info with overrides: a traceback and a multi-line Hydra error
    (["--help", "planner=astar"], "planner=astar: no such planner option; allowed: learned, random, sig, std_itp, tid"),
    (["--info", "all", "lethality=2"], "lethality=2"),
    (["+lethality=0.7"], "+lethality=0.7: lethality already has a value; allowed: lethality=0.7 (without +) "
                         "to replace it"),
    (["+grid.rows=5"], "+grid.rows=5: grid.rows already has a value; allowed: grid.rows=5 (without +)"),
    # a space after the comma of a sweep: the parser's token list is not shown
    (["-m", "planner=random,", "sig"], "planner=random,: the value ends with a comma; allowed: "
                                       "planner=random,<next value> with no space after the comma"),
    (["-m", "planner=random", "sig"], "sig: not a key=value override; allowed: key=value"),
    (["lethality=0.5)"], "lethality=0.5): cannot parse this override (extraneous input ')'); allowed: key=value"),
    # more first-hour slips
    (["planner=astar"], "planner=astar: no such planner option; allowed: learned, random, sig, std_itp, tid"),
    (["+experiment=fig9"], "experiment=fig9: no such experiment option; allowed: ablation, "),
    (["seed=abc"], "seed=abc: "),
    (["workers=-3"], "workers=-3: must be an integer >= 1"),
    (["-m", "planner="], "planner=: not a planner option"),
    (["lethalty=0.7"], "lethalty: unknown config key; did you mean lethality"),
    (["rounds="], "rounds=: "),
    (["--cfg", "job", "tuned=tid_99"], "tuned=tid_99: no such tuned option; allowed: "),
    # Hydra's own flags: argparse printed Hydra's 16-line usage block
    (["--cfg", "jobs"], "argument --cfg/-c: invalid choice: 'jobs' (choose from 'job', 'hydra', 'all'); "
                        "see bapp-run --help"),
    (["--bogus"], "unrecognized arguments: --bogus; see bapp-run --help"),
])
def test_bapp_run_refuses_in_one_line(args, line, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bapp_run(args) == 2
    got = one_error_line(capsys, "bapp-run")
    assert got.startswith(line), got
    assert "expecting" not in got and "{" not in got  # no parser token lists
    assert not (tmp_path / "outputs" / "results").exists()  # nothing ran


def test_a_results_dir_that_is_a_file_is_one_line(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    assert bapp_run(["results_dir=afile", "trials=1", "rounds=1"]) == 2
    assert one_error_line(capsys, "bapp-run") == (f"results_dir='{tmp_path / 'afile'}': exists and is not a "
                                                  "directory; allowed: a writable directory")


def test_experiment_default_is_the_default_experiment_help_shows(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bapp_run(["--cfg", "job"]) == 0
    plain = capsys.readouterr()
    assert "experiment: default" in plain.out and plain.err == ""
    for spelling in ("experiment=default", "+experiment=default"):
        assert bapp_run(["--cfg", "job", spelling]) == 0
        got = capsys.readouterr()
        assert got.out == plain.out and got.err == ""  # the same config: the same hash


def test_a_valid_dry_run_prints_the_config_and_runs_nothing(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bapp_run(["--cfg", "job", "+experiment=fig3", "lethality=0.7"]) == 0
    got = capsys.readouterr()
    assert "experiment: fig3" in got.out and "lethality: 0.7" in got.out
    assert got.err == ""  # no "running one job; add -m" note: a dry run runs nothing
    assert not (tmp_path / "outputs" / "results").exists()


def test_the_load_hint_after_a_run_runs_as_printed_and_reads_the_runs_rows(tmp_path):
    opts = runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False)
    from bapp.model.config import MissionConfig

    reports = []
    for planner, lam in (("sig", 0.7), ("tid", 0.9)):
        cfg = MissionConfig.from_dict({"experiment": "mine", "lethality": lam, "path_length": 3, "rounds": 2,
                                       "grid": {"rows": 4, "cols": 4}, "planner": {"name": planner}})
        reports.append(runner.run(cfg, trials=2, seed=0, results_dir=tmp_path / "res", workers=1, options=opts))
    other = MissionConfig.from_dict({"experiment": "other", "lethality": 0.5, "path_length": 3, "rounds": 2,
                                     "grid": {"rows": 4, "cols": 4}, "planner": {"name": "random"}})
    runner.run(other, trials=1, seed=0, results_dir=tmp_path / "res", workers=1, options=opts)
    for some in (reports[:1], reports):
        text = bapp.results.format_reports(some)
        hints = [line for line in text.splitlines() if line.startswith("load with: ")]
        assert len(hints) == 1 and "..." not in hints[0]
        code = hints[0][len("load with: "):]
        scope: dict = {}
        exec(code, scope)  # pasted as printed, into an empty namespace
        assert set(scope["df"]["config_hash"]) == {r.config_hash for r in some}  # the runs' rows, not the other's
    assert code == ("from bapp.results import load; "
                    f"df = load({str(tmp_path / 'res')!r}, planner=['sig', 'tid'], lethality=[0.7, 0.9])")
    # and in a fresh interpreter, as a user pastes it after `python -c`
    proc = subprocess.run([sys.executable, "-c", code + "; print(len(df))"], capture_output=True, text=True)
    assert proc.returncode == 0 and int(proc.stdout) == len(scope["df"]) > 0, proc.stderr


def test_the_load_hint_of_bapp_run_help_runs_as_printed(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bapp_run(["--help"]) == 0
    out = capsys.readouterr().out
    assert "from bapp.results import load;" in out
    calls = re.findall(r"\bload\([^)]*\)", out)
    assert calls and all("..." not in c for c in calls), calls
    for c in calls:  # each is a valid call with literal arguments only
        node = ast.parse(c, mode="eval").body
        assert all(isinstance(a, ast.Constant) for a in node.args)
        assert all(isinstance(k.value, ast.Constant) for k in node.keywords)


# ---------------------------------------------------------------- python -m bapp
@pytest.mark.parametrize("args, line", [
    (["tid", "lethalty=0.7"], "lethalty: unknown key; allowed: belief, budget, experiment, grid, lethality, "
                              "path_length, planner, robots, rounds, team, world; did you mean lethality?"),
    (["sig", "grid.rowz=3"], "grid.rowz: unknown key; allowed: allow_revisit, allow_stay, base, cols, rows; "
                             "did you mean grid.rows?"),
    (["tid", "planner.beam_widht=3"], "planner.beam_widht=3: unknown key for planner tid; allowed: name, "),
])
def test_python_m_bapp_suggests_the_near_key(args, line, capsys):
    from bapp.__main__ import main

    assert main(args) == 2
    got = one_error_line(capsys, "python -m bapp")
    assert got.startswith(line), got
    if "beam_widht" in args[1]:
        assert got.endswith("; did you mean planner.beam_width?")


# ---------------------------------------------------------------- bapp-figures
def test_bapp_figures_refuses_a_misspelt_override_even_with_no_run(capsys, tmp_path):
    (tmp_path / "r").mkdir()
    rc = figures_cli.main(["--no-run", "--only", "fig4", "--out", str(tmp_path / "f"), "--results",
                           str(tmp_path / "r"), "lethalty=0.7"])
    assert rc == 2
    assert one_error_line(capsys, "bapp-figures").startswith("lethalty: unknown config key; did you mean lethality")
    assert not (tmp_path / "f").exists()  # refused before anything was drawn


@pytest.mark.parametrize("args, line", [
    (["--bogus"], "unrecognized arguments: --bogus; see bapp-figures --help"),
    (["--only", "fig9"], "--only: unknown figure(s) fig9; allowed: "),
    # checked first, as the first preset of the chosen figures composes them (fig3 here; the default list
    # starts with it too, but tests that register more figures in this process may put another first)
    (["--no-run", "--only", "fig3", "trials=-1"], "experiment=fig3: trials=-1: must be an integer in [1, 1000000]"),
])
def test_bapp_figures_bad_flags_are_one_line(args, line, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert exit_code(figures_cli.main, args) == 2
    assert one_error_line(capsys, "bapp-figures").startswith(line)


def exit_code(entry, args) -> int:
    """What the console script exits with: the return value, or argparse's SystemExit code."""
    try:
        return entry(args)
    except SystemExit as exc:
        return exc.code


# ---------------------------------------------------------------- bapp-animate
def test_bapp_animate_takes_bapp_runs_overrides(capsys, tmp_path):
    out = tmp_path / "a.gif"
    assert animate.main(["planner=tid", "--rounds", "1", "grid.rows=6", "grid.cols=6", "team.explorers=2",
                         "--out", str(out)]) == 0
    # (an earlier in-process bapp-run leaves Hydra's logging handlers on pytest's closed streams:
    # their complaints are the test's, not bapp-animate's)
    assert out.is_file() and "bapp-animate" not in capsys.readouterr().err


@pytest.mark.parametrize("args, line", [
    (["lethality=1.5"], "lethality=1.5: must be a probability in [0, 1]"),
    (["planner=astar"], "planner=astar: no such planner option; allowed: learned, random, sig, std_itp, tid"),
    (["lethalty=0.7"], "lethalty: unknown config key; did you mean lethality"),
    (["+lethality=0.7"], "+lethality=0.7: lethality already has a value; allowed: lethality=0.7 (without +)"),
])
def test_bapp_animate_refuses_in_bapp_runs_words(args, line, capsys, tmp_path):
    assert animate.main([*args, "--out", str(tmp_path / "a.gif")]) == 2
    assert one_error_line(capsys, "bapp-animate").startswith(line)
    assert not (tmp_path / "a.gif").exists()


def test_bapp_animate_bad_flags_are_one_line(capsys):
    for args, line in ((["--bogus"], "unrecognized arguments: --bogus"), (["--rounds", "0"], "--rounds=0: must be")):
        assert exit_code(animate.main, args) == 2
        assert one_error_line(capsys, "bapp-animate").startswith(line)


# ---------------------------------------------------------------- bapp-decide
def test_bapp_decide_refuses_an_unknown_flag_in_one_line(capsys):
    assert decide_main(["--bogus", "experiment=fig3"]) == 2
    assert one_error_line(capsys, "bapp-decide").startswith("--bogus: not an option of bapp-decide; allowed: ")


# ---------------------------------------------------------------- help texts
RST = re.compile(r"``|:(?:func|class|mod|meth|data|attr|exc|ref|doc):`|`_\b")


@pytest.mark.parametrize("script", ["bapp-run", "bapp-figures", "bapp-decide", "bapp-animate"])
def test_help_is_plain_text(script, tmp_path):
    p = subprocess.run([str(BIN / script), "--help"], cwd=tmp_path, env=subprocess_env(), capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert p.stdout.strip() and not RST.search(p.stdout), RST.findall(p.stdout)
    assert "SPEC" not in p.stdout  # a file bapp does not ship


def test_bapp_run_multirun_cfg_in_a_console_is_one_line(tmp_path):
    """The console script itself (its wrapper included): no traceback reaches the terminal."""
    p = subprocess.run([str(BIN / "bapp-run"), "-m", "--cfg", "job", "+experiment=fig3"], cwd=tmp_path,
                       env=subprocess_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    assert len(p.stderr.splitlines()) == 1 and p.stderr.startswith("bapp-run: error: --cfg job with -m")
