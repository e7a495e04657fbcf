"""Runner mechanics: resume, chunking, hashing, failures (fake trials); worker invariance (real)."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

from bapp.run import provenance, runner
from bapp import results
from bapp.model.config import ConfigError, MissionConfig

from conftest import fake_spec, fake_trial, fake_trial_raising


def _mission(**kw) -> MissionConfig:
    base = {"experiment": "t", "rounds": 3, "path_length": 4, "grid": {"rows": 6, "cols": 6}}
    base.update(kw)
    return MissionConfig.from_dict(base)


FAKE = runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False)


def test_run_writes_every_trial_then_resume_computes_nothing(tmp_path):
    m = _mission()
    rep = runner.run(m, trials=4, seed=3, results_dir=tmp_path, workers=1, options=FAKE)
    assert (rep.completed, rep.skipped, rep.failed) == (4, 0, [])
    df = results.load(tmp_path)
    assert sorted(df["trial"].unique()) == [0, 1, 2, 3] and len(df) == 4 * 3
    assert set(df["config_hash"]) == {rep.config_hash}
    # identical to the fake called directly: the runner adds columns, changes nothing
    direct = pd.DataFrame(fake_trial(m, 3, 2))
    got = df[df["trial"] == 2].reset_index(drop=True)
    assert np.allclose(got["entropy"], direct["entropy"]) and list(got["failed"]) == list(direct["failed"])

    again = runner.run(m, trials=4, seed=3, results_dir=tmp_path, workers=1, options=FAKE)
    assert (again.completed, again.skipped) == (0, 4)
    more = runner.run(m, trials=6, seed=3, results_dir=tmp_path, workers=1, options=FAKE)
    assert (more.completed, more.skipped) == (2, 4)
    assert len(results.load(tmp_path)) == 6 * 3
    manifest = results.read_manifest(tmp_path, rep.config_hash)
    assert manifest["config_hash"] == rep.config_hash and manifest["seed"] == 3
    assert manifest["mission"]["rounds"] == 3 and manifest["bapp_version"]
    assert results.read_manifest(tmp_path)[rep.config_hash]["trials_done"] == 6


def test_chunks_hold_complete_trials(tmp_path):
    opts = runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False, chunk_trials=2)
    rep = runner.run(_mission(), trials=5, seed=0, results_dir=tmp_path, workers=1, options=opts)
    files = results.part_files(tmp_path, rep.config_hash)
    assert len(files) == 3  # trials {0,1} {2,3} {4}
    held = [results.file_metadata(f)["trials"] for f in files]
    assert sorted(t for h in held for t in h) == [0, 1, 2, 3, 4]
    for f, trials in zip(files, held):
        assert sorted(set(pd.read_parquet(f)["trial"])) == trials
        assert len(pd.read_parquet(f)) == 3 * len(trials)  # every round of each trial


def test_hash_keys_results_but_not_execution_options():
    m = _mission()
    h = runner.config_hash(m, 0)
    assert h == runner.config_hash(_mission(), 0)
    assert h != runner.config_hash(m, 1)
    assert h != runner.config_hash(_mission(lethality=0.7), 0)
    assert h != runner.config_hash(_mission(planner={"name": "tid"}), 0)
    assert h != runner.config_hash(m, 0, hazard_map=np.zeros((6, 6)))
    assert runner.config_hash(m, 0, hazard_map=np.zeros((6, 6))) != runner.config_hash(
        m, 0, hazard_map=np.eye(6))


def test_a_raising_trial_is_reported_and_the_others_kept(tmp_path):
    err = io.StringIO()
    opts = runner.RunnerOptions(trial_fn=fake_spec(fake_trial_raising), progress=False, chunk_trials=1)
    log = tmp_path / "failed.log"
    rep = runner.run(_mission(), trials=3, seed=0, results_dir=tmp_path / "r", workers=1, options=opts,
                     err=err, error_log=log)
    assert [t for t, _ in rep.failed] == [1] and not rep.ok
    assert "RuntimeError: boom in trial 1" in rep.failed[0][1]
    line = err.getvalue().strip()
    assert "trial 1" in line and rep.config_hash in line and "\n" not in line
    assert "Traceback" in log.read_text()
    assert sorted(results.load(tmp_path / "r")["trial"].unique()) == [0, 2]
    # the failed trial is not marked done: a re-run tries it again
    assert results.done_trials(tmp_path / "r", rep.config_hash) == {0, 2}
    again = runner.run(_mission(), trials=3, seed=0, results_dir=tmp_path / "r", workers=1, options=opts,
                       err=io.StringIO())
    assert (again.skipped, [t for t, _ in again.failed]) == (2, [1])


@pytest.mark.parametrize("kw, key", [
    ({"trials": 0}, "trials=0"),
    ({"seed": -1}, "seed=-1"),
    ({"workers": -2}, "workers=-2"),
    ({"workers": 0}, "workers=0"),
])
def test_bad_run_keys_fail_before_anything_is_written(tmp_path, kw, key):
    args = {"trials": 2, "seed": 0, "workers": 1, **kw}
    with pytest.raises(ConfigError, match=key):
        runner.run(_mission(), results_dir=tmp_path / "r", options=FAKE, **args)
    assert not (tmp_path / "r").exists()


def test_unwritable_results_dir_and_bad_trial_fn(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match="results_dir=.*not a directory"):
        runner.run(_mission(), trials=1, seed=0, results_dir=blocker, workers=1, options=FAKE)
    with pytest.raises(ConfigError, match="results_dir=.*cannot write"):
        runner.run(_mission(), trials=1, seed=0, results_dir=blocker / "sub", workers=1, options=FAKE)
    with pytest.raises(ConfigError, match="runner.trial_fn='nope:x'"):
        runner.run(_mission(), trials=1, seed=0, results_dir=tmp_path / "r", workers=1,
                   options=runner.RunnerOptions(trial_fn="nope:x"))


def test_default_workers_is_the_affinity_mask():
    import os

    assert runner.default_workers() == len(os.sched_getaffinity(0))


def test_worker_count_does_not_change_results(tmp_path):
    """The real simulation, 1 worker in-process vs 2 spawned workers: identical DataFrames."""
    m = _mission(rounds=3, path_length=3, planner={"name": "sig", "beam_width": 4})
    opts = runner.RunnerOptions(progress=False, chunk_trials=1)
    r1 = runner.run(m, trials=3, seed=11, results_dir=tmp_path / "w1", workers=1, options=opts)
    r2 = runner.run(m, trials=3, seed=11, results_dir=tmp_path / "w2", workers=2, options=opts)
    assert r1.ok and r2.ok and r1.config_hash == r2.config_hash
    assert runner._POOL["pool"] is None  # run() without keep_pool leaves no processes behind
    a, b = results.load(tmp_path / "w1"), results.load(tmp_path / "w2")
    assert len(a) == 3 * 3
    pd.testing.assert_frame_equal(a.drop(columns="path_cells"), b.drop(columns="path_cells"))
    assert all(np.array_equal(x, y) for x, y in zip(a["path_cells"], b["path_cells"]))
    # trials differ from each other (the seeding really is per trial)
    t0, t1 = (a[a["trial"] == t]["path_cells"].tolist() for t in (0, 1))
    assert any(not np.array_equal(x, y) for x, y in zip(t0, t1))


def test_a_dying_worker_fails_its_trials_and_keeps_the_finished_ones(tmp_path):
    from conftest import fake_trial_dying

    err = io.StringIO()
    opts = runner.RunnerOptions(trial_fn=fake_spec(fake_trial_dying), progress=False, chunk_trials=1)
    rep = runner.run(_mission(), trials=4, seed=0, results_dir=tmp_path, workers=2, options=opts, err=err)
    failed = {t for t, _ in rep.failed}
    kept = results.done_trials(tmp_path, rep.config_hash)
    assert 1 in failed and not rep.ok
    assert kept | failed == {0, 1, 2, 3} and not kept & failed
    assert "worker process died" in err.getvalue()


def test_git_commit_is_recorded_for_a_checkout():
    import re
    from pathlib import Path

    repo = Path(runner.__file__).resolve().parent.parent
    if not (repo / ".git").exists():
        pytest.skip("not a git checkout")
    commit, dirty = provenance.git_state()
    assert re.fullmatch(r"[0-9a-f]{40}", commit) and isinstance(dirty, bool)


def test_a_kept_pool_serves_the_next_run(tmp_path):
    opts = runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False)
    try:
        runner.run(_mission(), trials=3, seed=0, results_dir=tmp_path, workers=2, options=opts, keep_pool=True)
        pool = runner._POOL["pool"]
        assert pool is not None
        rep = runner.run(_mission(lethality=0.7), trials=3, seed=0, results_dir=tmp_path, workers=2,
                         options=opts, keep_pool=True)
        assert runner._POOL["pool"] is pool and rep.completed == 3
        # each job's rows carry its own config, although the workers are shared
        df = results.load(tmp_path)
        assert df.groupby("config_hash")["lethality"].first().sort_values().tolist() == [0.7, 0.9]
    finally:
        runner.shutdown_pool()
    assert runner._POOL["pool"] is None



def test_a_prestarted_pool_is_the_one_the_run_uses_and_changes_no_result(tmp_path):
    """The CLI starts the workers before Hydra has composed the job: the run must then use
    those processes (no second spawn) and give the rows of an in-process run."""
    import time

    m = _mission(rounds=3, path_length=3, planner={"name": "tid", "beam_width": 4})
    opts = runner.RunnerOptions(progress=False, chunk_trials=1)
    try:
        runner.prestart_pool(opts, 2)
        pool = runner._POOL["pool"]
        assert pool is not None
        deadline = time.monotonic() + 60
        while len(pool._processes) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        pids = set(pool._processes)
        assert len(pids) == 2
        rep = runner.run(m, trials=4, seed=5, results_dir=tmp_path / "w2", workers=2, options=opts, keep_pool=True)
        assert rep.ok and runner._POOL["pool"] is pool and set(pool._processes) == pids
    finally:
        runner.shutdown_pool(terminate=True)
    assert runner._POOL["pool"] is None
    runner.run(m, trials=4, seed=5, results_dir=tmp_path / "w1", workers=1, options=opts)
    a, b = results.load(tmp_path / "w1"), results.load(tmp_path / "w2")
    pd.testing.assert_frame_equal(a.drop(columns="path_cells"), b.drop(columns="path_cells"))
    assert all(np.array_equal(x, y) for x, y in zip(a["path_cells"], b["path_cells"]))


def test_prestart_is_a_no_op_for_one_worker():
    runner.prestart_pool(FAKE, 1)
    assert runner._POOL["pool"] is None


def test_a_failing_warm_up_is_left_to_the_trials(monkeypatch):
    """_warm runs in a worker before any trial; an import error or a raising warm_up() must
    not surface there (the trials report their own errors, one line each)."""
    import sys
    import types

    mod = types.ModuleType("bapp_test_warm")
    calls = []

    def warm_up():
        calls.append(1)
        raise RuntimeError("boom")

    mod.warm_up, mod.trial = warm_up, fake_trial
    monkeypatch.setitem(sys.modules, "bapp_test_warm", mod)
    assert runner._warm("bapp_test_warm:trial") is None and calls == [1]
    assert runner._warm("no_such_module_anywhere:trial") is None


def test_a_worker_does_not_import_pandas_or_pyarrow():
    """What a worker imports: bapp.run.runner (to unpickle a task) and the trial function's
    module. Neither needs pandas or pyarrow; only the parent writes Parquet."""
    import subprocess
    import sys

    code = ("import sys, bapp.run.runner, bapp.model.mission; bapp.model.mission.warm_up(); "
            "print(sorted(m for m in ('pandas', 'pyarrow') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr


def test_warm_up_leaves_the_next_trial_unchanged():
    from bapp.model import mission

    cfg = MissionConfig.from_dict({"rounds": 3, "path_length": 4, "grid": {"rows": 6, "cols": 6},
                                   "planner": {"name": "sig", "beam_width": 4}})
    before = mission.simulate(cfg, 7, 2)
    mission.warm_up()
    after = mission.simulate(cfg, 7, 2)
    assert pd.DataFrame(before).drop(columns="path_cells").equals(pd.DataFrame(after).drop(columns="path_cells"))


def test_part_files_and_manifests_record_the_provenance(tmp_path):
    import bapp

    rep = runner.run(_mission(), trials=2, seed=0, results_dir=tmp_path, workers=1, options=FAKE)
    meta = results.file_metadata(results.part_files(tmp_path, rep.config_hash)[0])
    manifest = results.read_manifest(tmp_path, rep.config_hash)
    index = results.read_manifest(tmp_path)[rep.config_hash]
    for where in (meta, manifest, index):
        assert where["model_version"] == bapp.MODEL_VERSION and where["bapp_version"] == bapp.__version__
        assert set(results.PROVENANCE_KEYS) <= set(where)
    df = results.load(tmp_path)
    assert set(df["model_version"]) == {bapp.MODEL_VERSION}


def test_a_resume_refuses_rows_of_another_model_version(tmp_path, monkeypatch):
    import bapp

    m = _mission()
    first = runner.run(m, trials=2, seed=0, results_dir=tmp_path, workers=1, options=FAKE)
    newer = bapp.MODEL_VERSION + 1
    monkeypatch.setattr(runner, "MODEL_VERSION", newer)
    monkeypatch.setattr(provenance, "MODEL_VERSION", newer)
    with pytest.raises(ConfigError) as info:
        runner.run(m, trials=4, seed=0, results_dir=tmp_path, workers=1, options=FAKE)
    line = str(info.value)
    assert "\n" not in line and first.config_hash in line
    assert f"model version {bapp.MODEL_VERSION} (bapp {bapp.__version__}" in line
    assert f"this is model version {newer}" in line
    assert "a new results_dir" in line and "results.reuse=any" in line
    # nothing was written by the refused run: the old rows stand alone, the manifest unchanged
    assert results.done_trials(tmp_path, first.config_hash) == {0, 1}
    assert results.read_manifest(tmp_path, first.config_hash)["model_version"] == bapp.MODEL_VERSION
    # reuse=any accepts them explicitly and computes only the missing trials
    rep = runner.run(m, trials=4, seed=0, results_dir=tmp_path, workers=1, options=FAKE,
                     results_options=runner.ResultsOptions(reuse="any"))
    assert (rep.completed, rep.skipped) == (2, 2)
    versions = results.load(tmp_path).groupby("trial")["model_version"].first().to_dict()
    assert versions == {0: bapp.MODEL_VERSION, 1: bapp.MODEL_VERSION, 2: newer, 3: newer}


def test_rows_without_a_model_version_are_refused_too(tmp_path):
    import json

    import pyarrow.parquet as pq

    rep = runner.run(_mission(), trials=1, seed=0, results_dir=tmp_path, workers=1, options=FAKE)
    path = results.part_files(tmp_path, rep.config_hash)[0]
    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[results.METADATA_KEY])
    del meta["model_version"]  # a file written before bapp recorded model versions
    pq.write_table(table.replace_schema_metadata({results.METADATA_KEY: json.dumps(meta)}), path)
    with pytest.raises(ConfigError, match="an unversioned model"):
        runner.run(_mission(), trials=2, seed=0, results_dir=tmp_path, workers=1, options=FAKE)


def test_results_reuse_is_validated():
    with pytest.raises(ConfigError, match=r"results.reuse='maybe': must be one of same, any"):
        runner.ResultsOptions(reuse="maybe").validate()
