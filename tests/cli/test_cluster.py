"""Beyond one machine, the parts that need no optional package: concurrent writers to one
results_dir, the one-line refusal of runner=ray without Ray, and the launcher notes.

The launcher and Ray runs themselves are in test_cluster_launchers.py / test_cluster_ray.py
(skipped unless ``bapp[slurm,joblib,ray]`` is installed; ``make test-cluster`` installs them).
"""

from __future__ import annotations

import io
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from bapp import cli, results
from bapp.run import launchers

from conftest import fake_spec, fake_trial_slow, subprocess_env

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")


@pytest.mark.slow  # make test's 5-minute budget; CI runs it in make test-slow
def test_four_concurrent_jobs_store_every_row_exactly_once(tmp_path):
    """4 bapp-run processes with different configs write one part file per trial into the same
    results_dir at the same time: each (config, trial, round, robot) is in exactly one file,
    no temporary file is left and the shared index lists all four configs."""
    trials, rounds = 8, 3
    lethalities = ["0.6", "0.7", "0.8", "0.9"]
    env = subprocess_env(BAPP_FAKE_SLEEP="0.25")
    common = ["+experiment=smoke", f"trials={trials}", f"rounds={rounds}", "workers=1",
              "runner.chunk_trials=1", f"runner.trial_fn={fake_spec(fake_trial_slow)}", "results_dir=shared"]
    procs = [subprocess.Popen([BAPP_RUN, *common, f"lethality={lam}"], cwd=tmp_path, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for lam in lethalities]
    outs = [p.communicate(timeout=240) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err
    root = tmp_path / "shared"
    files = results.part_files(root)
    assert len(files) == 4 * trials  # chunk_trials=1: one file per trial
    # the raw files, not load() (which would hide duplicates)
    keys = Counter()
    for f in files:
        t = pq.read_table(f, columns=["config_hash", "trial", "round", "robot", "lethality"]).to_pylist()
        keys.update((r["config_hash"], r["trial"], r["round"], r["robot"]) for r in t)
    assert len({h for h, *_ in keys}) == 4
    assert set(keys.values()) == {1} and len(keys) == 4 * trials * rounds
    df = results.load(root)
    assert sorted(df["lethality"].unique()) == [0.6, 0.7, 0.8, 0.9]
    assert df.groupby("lethality")["trial"].nunique().tolist() == [trials] * 4
    assert not list(root.rglob(".*.tmp"))
    # and the four really wrote at the same time: their write windows share an instant
    spans = {}
    for f in files:
        h, m = f.parent.name, f.stat().st_mtime
        lo, hi = spans.get(h, (m, m))
        spans[h] = (min(lo, m), max(hi, m))
    assert max(lo for lo, _ in spans.values()) < min(hi for _, hi in spans.values())
    index = results.read_manifest(root)  # read-modify-written under a lock by all four
    assert len(index) == 4 and all(e["trials_done"] == trials for e in index.values())


def test_runner_ray_without_ray_is_one_line_naming_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    monkeypatch.chdir(tmp_path)
    start = time.monotonic()
    code = cli.main(["+experiment=smoke", "runner=ray", "results_dir=res"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and time.monotonic() - start < 30
    assert err.count("\n") == 0 and "Traceback" not in err
    assert err == "bapp-run: error: runner=ray: Ray is not installed here; pip install 'bapp[ray]'"
    assert not (tmp_path / "res").exists() or not results.part_files(tmp_path / "res")


def test_unknown_executor_names_the_allowed_ones(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["runner.executor=dask", "results_dir=res"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "bapp-run: error: runner.executor='dask': must be one of local, ray (runner=ray selects ray)"


def test_slurm_where_there_is_no_slurm_is_refused_in_one_line(monkeypatch):
    slurm = {"_target_": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher", "cpus_per_task": 4}
    monkeypatch.setattr(launchers.shutil, "which", lambda cmd: None)
    problem = launchers.check(slurm, {None}, err=io.StringIO())
    assert problem.startswith("hydra/launcher=submitit_slurm: no SLURM here (`srun` is not on PATH)")
    assert "hydra/launcher=submitit_local" in problem and "\n" not in problem
    local = {"_target_": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher"}
    assert launchers.check(local, {None}, err=io.StringIO()) is None  # no srun needed


def test_slurm_without_cpus_per_task_gets_a_note(monkeypatch):
    monkeypatch.setattr(launchers.shutil, "which", lambda cmd: "/usr/bin/srun")  # as on a login node
    slurm = {"_target_": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher",
             "cpus_per_task": None}
    err = io.StringIO()
    assert launchers.check(slurm, {None}, err=err) is None
    assert "hydra.launcher.cpus_per_task is not set" in err.getvalue()
    err = io.StringIO()
    launchers.check({**slurm, "cpus_per_task": 4}, {8}, err=err)
    assert "workers=8 exceeds hydra.launcher.cpus_per_task=4" in err.getvalue()
    err = io.StringIO()
    launchers.check({**slurm, "cpus_per_task": 8}, {8, None}, err=err)
    assert err.getvalue() == ""
    assert not launchers.in_process(slurm) and launchers.in_process(None)
    assert launchers.name(slurm) == "hydra/launcher=submitit_slurm"


def test_joblib_oversubscription_gets_a_note(monkeypatch):
    monkeypatch.setattr(launchers, "_cpus", lambda: 8)
    joblib = {"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs": -1}
    err = io.StringIO()
    launchers.check(joblib, {None}, err=err)  # the defaults: 8 jobs x 8 workers
    assert "runs up to 8 jobs at once" in err.getvalue() and "64 processes on 8 CPUs" in err.getvalue()
    err = io.StringIO()
    launchers.check({**joblib, "n_jobs": 4}, {2}, err=err)
    assert err.getvalue() == ""


@pytest.mark.parametrize("option, extra", [("submitit_slurm", "slurm"), ("atlas_slurm", "slurm"), ("joblib", "joblib"),
                                           ("optuna", "tune")])
def test_a_missing_launcher_plugin_names_the_extra(option, extra):
    assert launchers.missing_plugin_hint(option) == f"; for {option}: pip install 'bapp[{extra}]'"
    assert launchers.missing_plugin_hint("basic") == ""


def _installed(module: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # its parent package (hydra_plugins) is absent too
        return False


@pytest.mark.skipif(_installed("hydra_plugins.hydra_optuna_sweeper"), reason="the Optuna sweeper is installed here")
def test_a_tune_preset_without_the_optuna_sweeper_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["-m", "experiment=tune_tid", "results_dir=res"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("bapp-run: error: hydra/sweeper=optuna: no such hydra/sweeper option; allowed: basic; "
                   "for optuna: pip install 'bapp[tune]'")
