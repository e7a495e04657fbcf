"""runner=ray (``pip install 'bapp[ray]'``; ``make test-cluster``): the trials of a cell as Ray
tasks give exactly the rows of the local process pool for the same seed."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

ray = pytest.importorskip("ray")

from bapp import results
from bapp.run import runner  # noqa: E402
from bapp.model.config import MissionConfig  # noqa: E402
from bapp.run.executors import RayExecutor  # noqa: E402

from conftest import fake_spec, fake_trial, fake_trial_dying, subprocess_env  # noqa: E402

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")


def _mission(planner="sig") -> MissionConfig:
    search = {} if planner == "random" else {"beam_width": 8}  # random reads no search key
    return MissionConfig.from_dict({"experiment": "ray", "rounds": 4, "path_length": 4,
                                    "grid": {"rows": 6, "cols": 6}, "planner": {"name": planner, **search}})


PAYLOAD = ({"experiment": "ray", "rounds": 2, "path_length": 4, "grid": {"rows": 6, "cols": 6}},
           None, fake_spec(fake_trial), {"config_hash": "k", "bapp_version": "test"}, 1)


def test_an_unreachable_ray_address_is_one_line(tmp_path):
    # before the module's runtime (fixture local_ray) starts: "auto" would find and join it
    if ray.is_initialized():
        pytest.skip("a Ray runtime is already running in this process")
    env = {k: v for k, v in subprocess_env().items() if k != "RAY_ADDRESS"}
    p = subprocess.run([BAPP_RUN, "+experiment=smoke", "runner=ray", "runner.ray_address=auto", "results_dir=res"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    errors = [line for line in p.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and errors[0].startswith("bapp-run: error: runner.ray_address='auto': cannot connect")


def test_ray_executor_starts_a_local_runtime_with_workers_cpus_and_stops_it():
    # first in this file: the module's shared runtime (fixture local_ray) is not up yet
    if ray.is_initialized():
        pytest.skip("a Ray runtime is already running in this process")
    ex = RayExecutor(None, 2, {"OMP_NUM_THREADS": "1"})
    try:
        assert ray.cluster_resources().get("CPU") == 2
        assert ex.submit(runner._run_one, "k", PAYLOAD, 0, 0).result(timeout=120)[1] is not None
        # the environment reaches the workers; the driver's sys.path too (conftest imports)
        assert ex.submit(os.getenv, "OMP_NUM_THREADS").result(timeout=60) == "1"
    finally:
        ex.shutdown()
    assert not ray.is_initialized()


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray runtime for this module (its start-up is most of the cost)."""
    start = time.monotonic()
    paths = os.pathsep.join(p for p in sys.path if p)  # the workers import conftest's fakes
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning",
             runtime_env={"env_vars": {"PYTHONPATH": paths}})
    print(f"ray.init: {time.monotonic() - start:.1f} s")
    yield
    ray.shutdown()


def _rows(d: Path) -> pd.DataFrame:
    return results.load(d).drop(columns=["path_cells"])


def test_ray_trials_store_the_local_pools_rows(tmp_path, local_ray):
    m = _mission("sig")
    local = runner.run(m, trials=4, seed=7, results_dir=tmp_path / "local", workers=2,
                       options=runner.RunnerOptions(progress=False))
    err = io.StringIO()
    opts = runner.RunnerOptions(progress=False, executor="ray", chunk_trials=2)
    on_ray = runner.run(m, trials=4, seed=7, results_dir=tmp_path / "ray", workers=2, options=opts, err=err)
    assert (on_ray.completed, on_ray.failed) == (4, []) and err.getvalue() == ""
    assert on_ray.config_hash == local.config_hash  # the executor is not part of the config
    a, b = results.load(tmp_path / "local"), results.load(tmp_path / "ray")
    pd.testing.assert_frame_equal(a.drop(columns="path_cells"), b.drop(columns="path_cells"))
    assert all((x == y).all() for x, y in zip(a["path_cells"], b["path_cells"]))
    assert len(results.part_files(tmp_path / "ray")) == 2  # chunking is the runner's, as locally
    # resume: nothing is recomputed; more trials compute only the new ones
    again = runner.run(m, trials=6, seed=7, results_dir=tmp_path / "ray", workers=2, options=opts)
    assert (again.skipped, again.completed) == (4, 2)
    assert ray.is_initialized()  # a runtime the caller started is left running


class _Terminal(io.StringIO):
    def isatty(self) -> bool:  # tqdm draws its bar only on a terminal
        return True


def test_ray_run_draws_the_local_pools_progress_bar(tmp_path, local_ray, monkeypatch):
    bars = {}
    for executor in ("local", "ray"):
        term = _Terminal()
        monkeypatch.setattr(sys, "stderr", term)
        opts = runner.RunnerOptions(progress=True, executor=executor, trial_fn=fake_spec(fake_trial))
        rep = runner.run(_mission("random"), trials=3, seed=1, results_dir=tmp_path / executor, workers=2,
                         options=opts)
        monkeypatch.undo()
        bars[executor] = term.getvalue()
        assert f"ray/random {rep.config_hash[:8]}" in bars[executor] and "3/3" in bars[executor]
    final = {k: v.replace("\r", "\n").strip().splitlines()[-1].split("|")[0] for k, v in bars.items()}
    assert final["local"] == final["ray"]  # same description and count: "ray/random <hash>: 100%"


def test_a_trial_killing_its_ray_worker_fails_alone(tmp_path, local_ray):
    opts = runner.RunnerOptions(progress=False, executor="ray", trial_fn=fake_spec(fake_trial_dying))
    err = io.StringIO()
    rep = runner.run(_mission("random"), trials=3, seed=0, results_dir=tmp_path, workers=2, options=opts, err=err)
    assert [t for t, _ in rep.failed] == [1] and rep.completed == 2
    assert "trial 1 of config" in err.getvalue()
    assert sorted(results.load(tmp_path)["trial"].unique()) == [0, 2]


@pytest.mark.slow  # 15-50 s: make test's 5-minute budget; CI runs it (make test-cluster / test-slow)
def test_bapp_run_runner_ray_starts_and_stops_its_own_runtime(tmp_path):
    """The CLI path: a local runtime with `workers` CPUs, started and shut down by the job."""
    args = ["+experiment=smoke", "trials=3", "workers=2"]
    ref = subprocess.run([BAPP_RUN, *args, "results_dir=ref"], cwd=tmp_path, env=subprocess_env(),
                         capture_output=True, text=True, timeout=240)
    assert ref.returncode == 0, ref.stderr
    start = time.monotonic()
    p = subprocess.run([BAPP_RUN, *args, "runner=ray", "results_dir=res"], cwd=tmp_path, env=subprocess_env(),
                       capture_output=True, text=True, timeout=240)
    print(f"bapp-run runner=ray: {time.monotonic() - start:.1f} s")
    assert p.returncode == 0, p.stderr
    assert "3 computed now" in p.stdout and "Traceback" not in p.stderr
    pd.testing.assert_frame_equal(_rows(tmp_path / "ref"), _rows(tmp_path / "res"))
