"""bapp-run end to end: real smoke runs in subprocesses, bad inputs, failures, kill-and-resume."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from bapp import results
from bapp.run import store
from bapp.cli import main
from bapp.run.sweep import expected_hashes

from conftest import fake_spec, fake_trial_raising, fake_trial_slow, subprocess_env

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")
SPEC_COLUMNS = ["config_hash", "experiment", "planner", "lethality", "rows", "cols", "path_length",
                "n_robots", "trial", "round", "robot", "kind", "alpha", "hifi_triggered", "path_cells",
                "failed", "entropy", "robots_lost", "brier", "seed"]


def cli(args, cwd, module=False, env=None, timeout=240):
    cmd = [sys.executable, "-m", "bapp.cli", *args] if module else [BAPP_RUN, *args]
    return subprocess.run(cmd, cwd=cwd, env=env or subprocess_env(), capture_output=True, text=True,
                          timeout=timeout)


def test_smoke_run_writes_spec_rows_and_prints_a_summary(tmp_path):
    p = cli(["+experiment=smoke", "workers=1", "results_dir=res"], cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert f"results: {tmp_path / 'res'}" in p.stdout
    assert "final entropy (95% CI)" in p.stdout and "\nsig " in p.stdout
    assert "add -m to run the whole sweep" in p.stderr  # the preset sweeps; without -m one job ran
    df = results.load(tmp_path / "res")
    assert set(SPEC_COLUMNS) <= set(df.columns)
    assert len(df) == 2 * 4 and sorted(df["trial"].unique()) == [0, 1]  # 2 trials x 4 rounds x 1 robot
    assert list(df[df["trial"] == 0]["round"]) == [1, 2, 3, 4]
    assert df["entropy"].between(0, 1).all() and (df["planner"] == "sig").all()
    assert (df["experiment"] == "smoke").all() and (df["rows"] == 6).all()
    # Hydra's own files stay under outputs/hydra of the directory we ran from
    assert (tmp_path / "outputs" / "hydra").is_dir() and not (tmp_path / "outputs" / "results").exists()
    # the resolved config travels with the data
    meta = store.file_metadata(store.part_files(tmp_path / "res")[0])
    assert meta["config"]["experiment"] == "smoke" and meta["config"]["runner"]["start_method"] == "spawn"


@pytest.mark.slow  # make test's 5-minute budget; CI runs it in make test-slow
def test_multirun_module_and_script_agree(tmp_path):
    a = cli(["-m", "+experiment=smoke", "workers=1", "results_dir=a"], cwd=tmp_path, module=True)
    assert a.returncode == 0, a.stderr
    da = results.load(tmp_path / "a")
    assert sorted(da["planner"].unique()) == ["random", "sig", "std_itp", "tid"]  # the preset's sweep
    assert da["config_hash"].nunique() == 4 and len(da) == 4 * 2 * 4
    assert "summary of the sweep" in a.stdout
    # the figure stage can know the hashes of a preset's sweep without running it
    expected = expected_hashes(["-m", "+experiment=smoke", "workers=1", f"results_dir={tmp_path / 'a'}"])
    assert set(expected) == set(da["config_hash"])
    assert {v["planner"] for v in expected.values()} == {"random", "std_itp", "sig", "tid"}
    # a command-line sweep replaces the preset's; range(0.7,1.0,0.2) gives 0.7 and exactly 0.9,
    # so its 0.9 jobs are the very configs of the first run: same hashes, same rows
    args = ["-m", "+experiment=smoke", "planner=sig,tid", "lethality=range(0.7,1.0,0.2)", "workers=1"]
    b = cli([*args, "results_dir=b"], cwd=tmp_path)
    assert b.returncode == 0, b.stderr
    db = results.load(tmp_path / "b")
    assert sorted(db["planner"].unique()) == ["sig", "tid"] and db["config_hash"].nunique() == 4
    assert sorted(db["lethality"].unique()) == [0.7, 0.9]
    common = db[db["lethality"] == 0.9].reset_index(drop=True)
    same = da[da["planner"].isin(["sig", "tid"])].reset_index(drop=True)
    pd.testing.assert_frame_equal(same.drop(columns="path_cells"), common.drop(columns="path_cells"))


BAD = [
    (["lethality=1.5"], "lethality=1.5"),
    (["lethality=abc"], "lethality=abc"),
    (["trials=0"], "trials=0"),
    (["rounds=0"], "rounds=0"),
    (["path_length=0"], "path_length=0"),
    (["grid.rows=1", "grid.cols=1"], "grid.rows"),
    (["planner=foo"], "planner=foo"),
    (["workers=-2"], "workers=-2"),
    (["planner.alpha_min=2", "planner.alpha_max=1"], "planner.alpha_min=2"),
    (["planner.beam_width=0"], "planner.beam_width=0"),
    (["world.density=2"], "world.density=2"),
    (["lethalty=0.5"], "lethalty"),
    (["team.explorers=0"], "team.explorers=0"),
    (["-m", "lethality=0.5,1.5"], "lethality=1.5"),  # the second job of a sweep: still before any trial
    (["planner=sig,tid"], "--multirun"),
    (["+experiment=fig9"], "experiment=fig9"),
    (["world=file"], "world.file"),
    (["seed=-1"], "seed=-1"),
    (["+experiment=smoke", "lethality=2"], "lethality=2"),  # no sweep note before the error line
]


@pytest.mark.parametrize("args, key", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_naming_the_key(tmp_path, monkeypatch, capsys, args, key):
    monkeypatch.chdir(tmp_path)
    code = main([*args, f"results_dir={tmp_path / 'r'}"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in err, err
    assert "must" in lines[0] or "allowed" in lines[0] or "need" in lines[0] or "unknown" in lines[0]
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_bad_inputs_in_a_real_process(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    for args, key in [(["lethality=abc"], "lethality=abc"), ([f"results_dir={blocker}"], "results_dir="),
                      ([f"results_dir={blocker}/sub"], "results_dir="), (["planner=foo"], "planner=foo")]:
        t0 = time.monotonic()
        p = cli(args, cwd=tmp_path)
        lines = p.stderr.strip().splitlines()
        assert p.returncode != 0 and len(lines) == 1 and key in lines[0], p.stderr
        assert "Traceback" not in p.stderr and time.monotonic() - t0 < 20


def test_a_raising_trial_exits_nonzero_and_keeps_the_others(tmp_path):
    p = cli(["+experiment=smoke", "trials=3", "workers=1", "runner.chunk_trials=1", "results_dir=r",
             f"runner.trial_fn={fake_spec(fake_trial_raising)}"], cwd=tmp_path)
    assert p.returncode == 1
    h = results.load(tmp_path / "r")["config_hash"].iloc[0]
    assert f"trial 1 of config {h}" in p.stderr and "boom in trial 1" in p.stderr
    assert "Traceback" not in p.stderr
    assert sorted(results.load(tmp_path / "r")["trial"].unique()) == [0, 2]
    assert list(tmp_path.glob("outputs/hydra/runs/*/*/failed-trials.log"))


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_sigkill_midway_then_resume_gives_exactly_the_uninterrupted_rows(tmp_path):
    args = ["+experiment=smoke", "trials=8", "workers=2", "runner.chunk_trials=1",
            f"runner.trial_fn={fake_spec(fake_trial_slow)}"]
    # the reference runs in-process (workers=1), the killed run with 2 spawned workers
    ref = cli([*args, "workers=1", "results_dir=ref"], cwd=tmp_path, env=subprocess_env(BAPP_FAKE_SLEEP="0"))
    assert ref.returncode == 0, ref.stderr

    env = subprocess_env(BAPP_FAKE_SLEEP="0.4")
    proc = subprocess.Popen([BAPP_RUN, *args, "results_dir=killed"], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(store.part_files(tmp_path / "killed")) < 2:
            time.sleep(0.05)
        workers = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the runner itself, mid-way
        proc.wait()
        # its workers notice and exit instead of lingering as orphans
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert workers and not any(_alive(w) for w in workers)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # clean up our own process group whatever happened
    partial = results.load(tmp_path / "killed")
    assert 1 <= partial["trial"].nunique() < 8, "the kill did not land mid-way"

    again = cli([*args, "results_dir=killed"], cwd=tmp_path, env=subprocess_env(BAPP_FAKE_SLEEP="0"))
    assert again.returncode == 0, again.stderr
    skipped = partial["trial"].nunique()
    assert f"{8 - skipped} computed now, {skipped} already there" in again.stdout
    a, b = results.load(tmp_path / "ref"), results.load(tmp_path / "killed")
    assert not b.duplicated(subset=["config_hash", "trial", "round", "robot"]).any()
    pd.testing.assert_frame_equal(a.drop(columns="path_cells"), b.drop(columns="path_cells"))


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == pid:
                out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
def test_default_run_finishes_within_a_minute(tmp_path):
    t0 = time.monotonic()
    p = cli([], cwd=tmp_path, env=subprocess_env(), timeout=120)
    elapsed = time.monotonic() - t0
    assert p.returncode == 0, p.stderr
    df = results.load(tmp_path / "outputs" / "results")
    assert set(df["planner"]) == {"sig"} and set(df["lethality"]) == {0.9} and set(df["rows"]) == {10}
    assert df["trial"].nunique() >= 3
    assert elapsed < 60, f"default run took {elapsed:.1f} s"


def test_a_resume_across_model_versions_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    import bapp
    from bapp.run import provenance, runner

    argv = ["+experiment=smoke", "planner=random", "trials=1", "workers=1", f"results_dir={tmp_path}",
            f"runner.trial_fn={fake_spec(fake_trial_slow)}"]
    monkeypatch.setenv("BAPP_FAKE_SLEEP", "0")
    assert main(argv) == 0
    capsys.readouterr()
    monkeypatch.setattr(runner, "MODEL_VERSION", bapp.MODEL_VERSION + 1)
    monkeypatch.setattr(provenance, "MODEL_VERSION", bapp.MODEL_VERSION + 1)
    assert main([*argv, "trials=2"]) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if x and not x.startswith("bapp-run: note:")]
    assert len(err) == 1 and err[0].startswith("bapp-run: error: results_dir=")
    assert "results.reuse=any" in err[0]
    assert main([*argv, "trials=2", "results.reuse=any"]) == 0


def test_experiment_with_and_without_plus_compose_the_same_job(tmp_path):
    a = expected_hashes(["-m", "+experiment=smoke", f"results_dir={tmp_path}"])
    b = expected_hashes(["-m", "experiment=smoke", f"results_dir={tmp_path}"])
    assert a == b and len(a) == 4
