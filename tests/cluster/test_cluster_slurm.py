"""bapp-run -m through hydra/launcher=atlas_slurm on a real single-node SLURM without accounting
(slurm_cluster.py starts it; ``make test-cluster``), and what happens when SLURM does what SLURM
does: a job cancelled, stopped at its time limit, preempted and requeued, lost with its node;
two sweeps into one results_dir. Each fault is checked row by row against an uninterrupted
local run: nothing lost, nothing stored twice, and a resume computes only the missing trials.

The fault runs use conftest's fake_trial_counted (deterministic rows, BAPP_FAKE_SLEEP seconds a
trial, each computed trial logged), so that a fault lands between trials at a known point.
"""

from __future__ import annotations

import time

import pytest

from bapp import results

from slurm_helpers import (BAPP_RUN, FAKE, SLURM, cluster_fixture, counted, keys_once, run, running_jobs,
                           same_rows, slurm_lines, start, wait_for)

pytestmark = pytest.mark.slurm


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = cluster_fixture(tmp_path_factory, accounting=False)
    yield c
    c.stop()


@pytest.fixture(autouse=True)
def _idle_node(cluster):
    """Each test starts on an idle node with no job left by the one before."""
    cluster.cancel_all()
    cluster.wait_idle()


def local(args, tmp_path, name="ref"):
    """The uninterrupted reference: the same command under Hydra's basic launcher, here."""
    p = run(BAPP_RUN, ["-m", *args, "workers=2", f"results_dir={name}"], cwd=tmp_path, BAPP_FAKE_SLEEP="0")
    assert p.returncode == 0, p.stderr
    return tmp_path / name


def trials_of(root, planner) -> set:
    df = results.load(root)
    return set(df[df["planner"] == planner]["trial"].unique()) if len(df) else set()


def test_a_real_sweep_stores_the_rows_of_a_local_run_without_sacct_noise(cluster, tmp_path):
    args = ["-m", "+experiment=smoke", "planner=random,tid", "trials=2", "rounds=3"]
    ref = run(BAPP_RUN, [*args, "workers=1", "results_dir=ref"], cwd=tmp_path)
    assert ref.returncode == 0, ref.stderr
    p = run(BAPP_RUN, [*args, *SLURM, "results_dir=res"], cwd=tmp_path, cluster=cluster)
    assert p.returncode == 0, p.stderr
    same_rows(tmp_path / "ref", tmp_path / "res")
    assert "2 jobs ran through hydra/launcher=submitit_slurm" in p.stdout
    assert "Bypassing sacct error" not in p.stdout + p.stderr  # no accounting here: no per-poll warning
    assert len(list((tmp_path / "outputs").rglob(".submitit/*/*_log.out"))) == 2  # two real SLURM jobs


def test_cancelled_jobs_end_the_sweep_in_one_line_each_and_the_rerun_computes_only_the_rest(cluster, tmp_path):
    """Job 0 (planner=random) is cancelled half-way through its 4th trial, job 1 (tid) 2 s after
    it started. The sweep used to wait forever for such jobs: they left squeue, and without
    accounting sacct could not say what became of them."""
    args = [*FAKE, "planner=random,tid", "trials=8"]
    count = tmp_path / "count"
    t0 = time.monotonic()
    p = start(BAPP_RUN, ["-m", *args, *SLURM, "results_dir=res"], tmp_path, cluster, BAPP_FAKE_SLEEP="1.5",
              BAPP_FAKE_COUNT=str(count))
    first, second = wait_for("both jobs running", lambda: (lambda j: sorted(j) if len(j) == 2 else None)(
        running_jobs(cluster)))  # Hydra's job 0 is the array's task 0
    time.sleep(2)
    cluster.run("scancel", second)
    wait_for("3 trials of random done", lambda: sum(1 for k in counted(count) if k[0] == "random") >= 3)
    time.sleep(0.7)  # mid-trial: the 4th is half-way
    cluster.run("scancel", first)
    out, err = p.communicate(timeout=120)  # a wait that never ends fails here
    assert p.returncode == 1, err
    lines = slurm_lines(err)
    assert len(lines) == 2, err
    assert f"SLURM job {first} " in lines[0] + lines[1] and f"SLURM job {second} " in lines[0] + lines[1]
    for line in lines:
        assert "left the queue without a result" in line and "trials missing" in line
        assert "resume with: cd " in line and " && bapp-run -m +experiment=smoke" in line
    assert "Traceback" not in err and time.monotonic() - t0 < 120
    before = {pl: trials_of(tmp_path / "res", pl) for pl in ("random", "tid")}
    assert 3 <= len(before["random"]) < 8 and len(before["tid"]) < 8
    # the trials that finished are stored (all but, at most, one SIGKILLed between its end and its write)
    for pl in before:
        finished = {int(t) for q, t in counted(count) if q == pl}
        assert before[pl] <= finished and len(finished - before[pl]) <= 1
    # the same command resumes and computes only the missing trials
    again = tmp_path / "count-again"
    q = run(BAPP_RUN, ["-m", *args, *SLURM, "results_dir=res"], cwd=tmp_path, cluster=cluster,
            BAPP_FAKE_SLEEP="0.2", BAPP_FAKE_COUNT=str(again))
    assert q.returncode == 0, q.stderr
    assert sorted(counted(again)) == sorted((pl, str(t)) for pl in before for t in range(8) if t not in before[pl])
    assert set(counted(again).values()) == {1}
    same_rows(local(args, tmp_path), tmp_path / "res")


def test_a_job_stopped_at_its_time_limit_is_named_with_the_resume_command(cluster, tmp_path):
    """200 trials of 1 s cannot finish in a 3-minute limit. slurmctld sends the warning signal at
    its first periodic check (every 30 s) once the time left is at most signal_delay_s plus that
    30 s period (sbatch's manual: the signal may come up to 60 s early), so with 60 s asked for it
    comes 90 to 120 s into the job: many trials are done, and many are not. (A 1-minute limit
    with 30 s asked for let the signal come at the job's first check, before any trial ended.)"""
    args = [*FAKE, "planner=random", "trials=200"]
    limit = ["hydra.launcher.timeout_min=3", "hydra.launcher.signal_delay_s=60"]
    p = run(BAPP_RUN, ["-m", *args, *SLURM, *limit, "results_dir=res"], cwd=tmp_path,
            cluster=cluster, timeout=360, BAPP_FAKE_SLEEP="1", BAPP_FAKE_COUNT=str(tmp_path / "count"))
    assert p.returncode == 1, p.stderr
    lines = slurm_lines(p.stderr)
    assert len(lines) == 1, p.stderr
    assert "stopped at its time limit" in lines[0] and "resume with: cd " in lines[0]
    assert "or raise hydra.launcher.timeout_min" in lines[0]
    done = trials_of(tmp_path / "res", "random")
    assert 30 < len(done) < 170
    # SLURM's warning signal stopped the trials cleanly: no trial was counted as failed
    logs = "".join(f.read_text() for f in (tmp_path / "outputs").rglob(".submitit/*/*_log.err"))
    assert "SLURM signalled this job" in logs and "failed:" not in logs
    again = tmp_path / "count-again"
    q = run(BAPP_RUN, ["-m", *args, *SLURM, "hydra.launcher.timeout_min=5", "results_dir=res"], cwd=tmp_path,
            cluster=cluster, BAPP_FAKE_SLEEP="0.2", BAPP_FAKE_COUNT=str(again))
    assert q.returncode == 0, q.stderr
    assert sorted(int(t) for _, t in counted(again)) == [t for t in range(200) if t not in done]
    same_rows(local(args, tmp_path), tmp_path / "res")


def test_a_preempted_job_is_requeued_and_finishes_with_each_trial_computed_once(cluster, tmp_path):
    """Preemption as SLURM announces it (USR2 to the job, submitit's signal): the trials stop,
    the finished ones are kept, submitit requeues the job, and its second run resumes."""
    args = [*FAKE, "planner=random", "trials=10"]
    count = tmp_path / "count"
    p = start(BAPP_RUN, ["-m", *args, *SLURM, "results_dir=res"], tmp_path, cluster, BAPP_FAKE_SLEEP="1",
              BAPP_FAKE_COUNT=str(count))
    wait_for("3 trials done", lambda: len(counted(count)) >= 3)
    jid = running_jobs(cluster)[0]
    cluster.run("scancel", "--signal=USR2", jid)
    # the job goes back to the queue (SLURM holds a requeued job for cred_expire, here 10 s)
    wait_for("the job requeued", lambda: "PENDING" in cluster.run("squeue", "-h", "-j", jid, "-o", "%T",
                                                                   check=False).stdout, timeout=60)
    out, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    assert not slurm_lines(err)
    c = counted(count)
    assert sorted(int(t) for _, t in c) == list(range(10)) and set(c.values()) == {1}  # each trial computed once
    logs = "".join(f.read_text() for f in (tmp_path / "outputs").rglob(".submitit/*/*_log.err"))
    assert "SLURM signalled this job" in logs and "DUE TO JOB REQUEUE" in logs
    same_rows(local(args, tmp_path), tmp_path / "res")


def test_a_job_whose_node_fails_is_reported_in_one_line_and_resumes(cluster, tmp_path):
    """The node dies under a running job (slurmd and the job's processes killed): SLURM marks the
    job NODE_FAIL (not requeued: --no-requeue), bapp-run names it, the rerun computes the rest."""
    args = [*FAKE, "planner=random", "trials=10"]
    norequeue = "+hydra.launcher.additional_parameters.no_requeue=true"
    count = tmp_path / "count"
    p = start(BAPP_RUN, ["-m", *args, *SLURM, norequeue, "results_dir=res"], tmp_path, cluster,
              BAPP_FAKE_SLEEP="1", BAPP_FAKE_COUNT=str(count))
    wait_for("2 trials done", lambda: len(counted(count)) >= 2)
    cluster.stop_slurmd()
    try:
        out, err = p.communicate(timeout=180)
    finally:
        cluster.start_slurmd()
    assert p.returncode == 1, err
    lines = slurm_lines(err)
    assert len(lines) == 1 and "NODE_FAIL" in lines[0] and "resume with: cd " in lines[0], err
    done = trials_of(tmp_path / "res", "random")
    assert 2 <= len(done) < 10
    again = tmp_path / "count-again"
    q = run(BAPP_RUN, ["-m", *args, *SLURM, norequeue, "results_dir=res"], cwd=tmp_path, cluster=cluster,
            BAPP_FAKE_SLEEP="0.2", BAPP_FAKE_COUNT=str(again))
    assert q.returncode == 0, q.stderr
    assert sorted(int(t) for _, t in counted(again)) == [t for t in range(10) if t not in done]
    same_rows(local(args, tmp_path), tmp_path / "res")


def test_two_sweeps_into_one_results_dir_at_once_store_each_trial_once(cluster, tmp_path):
    """Each job writes for about 12 s, longer than the jitter between the two sweeps' start-ups
    (Hydra, submission, the job's imports: a few seconds on a busy 2-core machine)."""
    common = [*FAKE, "trials=12"]
    a = start(BAPP_RUN, ["-m", *common, "planner=random", *SLURM, "results_dir=shared"], tmp_path, cluster,
              BAPP_FAKE_SLEEP="1")
    b = start(BAPP_RUN, ["-m", *common, "planner=tid", *SLURM, "results_dir=shared"], tmp_path, cluster,
              BAPP_FAKE_SLEEP="1")
    for p in (a, b):
        out, err = p.communicate(timeout=240)
        assert p.returncode == 0, err
    keys = keys_once(tmp_path / "shared")
    assert len({h for h, *_ in keys}) == 2 and set(keys.values()) == {1}
    index = results.read_manifest(tmp_path / "shared")  # written by both SLURM jobs under one lock
    assert len(index) == 2 and all(e["trials_done"] == 12 for e in index.values())
    # and the two really wrote at the same time: their write windows overlap
    spans = {}
    for f in results.part_files(tmp_path / "shared"):
        lo, hi = spans.get(f.parent.name, (f.stat().st_mtime, f.stat().st_mtime))
        spans[f.parent.name] = (min(lo, f.stat().st_mtime), max(hi, f.stat().st_mtime))
    assert max(lo for lo, _ in spans.values()) < min(hi for _, hi in spans.values())
    same_rows(local([*common, "planner=random,tid"], tmp_path), tmp_path / "shared")
