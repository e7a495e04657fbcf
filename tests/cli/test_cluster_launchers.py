"""bapp-run -m under Hydra's submitit and joblib launchers (``pip install 'bapp[slurm,joblib]'``;
``make test-cluster``). submitit_local runs the same launcher code path, each job a separate
local process, as SLURM would run it on a node; tests/cluster/ runs it on a real SLURM."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from bapp.run import launchers, sweep
from bapp import results

from conftest import fake_spec, fake_trial, fake_trial_raising, subprocess_env

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")


def run(args, cwd, timeout=300, **env):
    return subprocess.run([BAPP_RUN, *args], cwd=cwd, env=subprocess_env(**env), capture_output=True,
                          text=True, timeout=timeout)


def same_rows(a: Path, b: Path) -> None:
    da, db = results.load(a), results.load(b)
    assert len(da) > 0
    pd.testing.assert_frame_equal(da.drop(columns="path_cells"), db.drop(columns="path_cells"))
    assert all((x == y).all() for x, y in zip(da["path_cells"], db["path_cells"]))


@pytest.fixture(scope="module")
def basic_smoke(tmp_path_factory):
    """The reference: a 2-cell real smoke sweep under Hydra's basic launcher."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")  # its only user needs submitit
    d = tmp_path_factory.mktemp("basic")
    p = run(["-m", "+experiment=smoke", "planner=random,sig", "workers=1", "results_dir=res"], cwd=d)
    assert p.returncode == 0, p.stderr
    return d / "res"


def test_submitit_local_sweep_stores_the_basic_launchers_rows(tmp_path, basic_smoke):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    p = run(["-m", "+experiment=smoke", "planner=random,sig", "workers=1", "results_dir=res",
             "hydra/launcher=submitit_local"], cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    same_rows(basic_smoke, tmp_path / "res")
    # one Hydra job per cell, each its own process with its own submitit log
    logs = list((tmp_path / "outputs" / "hydra" / "multirun").rglob(".submitit/*/*_log.out"))
    assert len(logs) == 2
    assert "summary of the sweep (read from results_dir; 2 jobs ran through hydra/launcher=submitit_local)" in p.stdout
    assert "\nrandom " in p.stdout and "\nsig " in p.stdout


def test_submitit_local_failed_trial_exits_1_and_names_the_config(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    args = ["-m", "+experiment=smoke", "planner=random,sig", "workers=1", "results_dir=res",
            "hydra/launcher=submitit_local", f"runner.trial_fn={fake_spec(fake_trial_raising)}"]
    p = run(args, cwd=tmp_path)
    assert p.returncode == 1, p.stderr
    lines = [line for line in p.stderr.splitlines() if "trials missing" in line]
    assert len(lines) == 2 and all("1 of 2 trials missing" in line for line in lines)
    assert "2 of 2 jobs of the sweep are incomplete" in p.stderr and "Traceback" not in p.stderr
    df = results.load(tmp_path / "res")
    assert sorted(df["trial"].unique()) == [0]  # trial 1 raised in both jobs; trial 0 is kept


def test_submitit_slurm_composes_and_notes_cpus_per_task(capsys, monkeypatch):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    monkeypatch.setattr(launchers.shutil, "which", lambda cmd: "/usr/bin/srun")  # as on a login node
    argv = ["-m", "+experiment=smoke", "hydra/launcher=submitit_slurm", "results_dir=/tmp/unused"]
    plan = sweep.compose_jobs(argv, every=True, check_dirs=False)
    assert len(plan.jobs) == 4 and plan.launcher["_target_"].endswith("SlurmLauncher")
    launchers.check(plan.launcher, {j.workers for j in plan.jobs})
    assert "hydra.launcher.cpus_per_task is not set" in capsys.readouterr().err


@pytest.mark.slow  # 15-50 s: make test's 5-minute budget; CI runs it (make test-cluster / test-slow)
@pytest.mark.parametrize("start_method", ["spawn", "forkserver"])
def test_joblib_launcher_nested_pool_runs_every_trial(tmp_path, start_method):
    """Each joblib job runs a 2-process pool inside a loky worker. Without the start-method
    fix every spawned child died ("cannot find context for 'loky'") and no trial was stored."""
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    common = ["-m", "+experiment=smoke", "planner=random,sig", "trials=4", "workers=2",
              f"runner.start_method={start_method}", f"runner.trial_fn={fake_spec(fake_trial)}"]
    ref = run([*common, "results_dir=ref"], cwd=tmp_path)
    assert ref.returncode == 0, ref.stderr
    p = run([*common, "results_dir=res", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"], cwd=tmp_path,
            timeout=120)  # a hang fails here
    assert p.returncode == 0, p.stderr
    assert "worker process died" not in p.stderr and "failed" not in p.stderr
    same_rows(tmp_path / "ref", tmp_path / "res")
    assert results.load(tmp_path / "res").groupby("planner")["trial"].nunique().tolist() == [4, 4]


@pytest.mark.slow  # 15-50 s: make test's 5-minute budget; CI runs it (make test-cluster / test-slow)
def test_the_atlas_slurm_launcher_sets_the_per_job_limits_for_every_atlas_preset(monkeypatch):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    here = launchers.shutil.which("srun")  # is this machine a SLURM node? (CI's is not)
    monkeypatch.setattr(launchers.shutil, "which", lambda cmd: "/usr/bin/srun")
    for preset, configs in (("atlas", 288), ("atlas_fig5a", 16), ("atlas_fig5b", 16)):
        plan = sweep.compose_jobs(["-m", f"experiment={preset}", "hydra/launcher=atlas_slurm",
                                   "results_dir=/tmp/unused", "trials=100"], every=True, check_dirs=False)
        l = plan.launcher
        assert l["_target_"].endswith("SlurmLauncher") and len(plan.jobs) == configs  # one SLURM job per configuration
        assert (l["timeout_min"], l["cpus_per_task"], l["tasks_per_node"]) == (30, 4, 1)
        assert {j.trials for j in plan.jobs} == {100}
    if here:
        return
    # without SLURM the same command is refused in one line, before anything is submitted
    p = run(["-m", "experiment=atlas_fig5a", "hydra/launcher=atlas_slurm", "results_dir=res"], cwd="/tmp")
    assert p.returncode == 2 and p.stderr.startswith("bapp-run: error: hydra/launcher=submitit_slurm: no SLURM here")
