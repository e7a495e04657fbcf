"""bapp.run.slurm's wait for a SLURM sweep's jobs, with squeue and sacct replaced: it ends for
a job that left the queue without a result, whatever accounting can say (the real SLURM runs are
in tests/cluster/, ``make test-cluster``)."""

from __future__ import annotations

import pickle
from pathlib import Path
from types import SimpleNamespace

import pytest
from hydra.core.utils import JobReturn, JobStatus

from bapp.run import slurm


class FakeJob:
    def __init__(self, folder: Path, job_id: str, result=None):
        self.job_id = job_id
        self.paths = SimpleNamespace(result_pickle=folder / f"{job_id}_result.pkl", stdout=folder / f"{job_id}.out")
        self._result = result

    def results(self):
        return [self._result]


@pytest.fixture(autouse=True)
def _quick(monkeypatch):
    monkeypatch.setattr(slurm, "GRACE_S", 0.2)
    monkeypatch.setattr(slurm, "POLL_S", (0.05, 0.05))
    slurm.ENDED.clear()
    yield
    slurm.ENDED.clear()


@pytest.mark.parametrize("sacct", [None, "CANCELLED"])
def test_a_job_gone_from_the_queue_without_a_result_ends_the_wait(tmp_path, monkeypatch, sacct):
    done = JobReturn(overrides=["planner=sig"])
    done.status, done.return_value = JobStatus.COMPLETED, 1.5
    jobs = [FakeJob(tmp_path, "7_0"), FakeJob(tmp_path, "7_1", done)]
    jobs[1].paths.result_pickle.write_bytes(pickle.dumps(1))
    polls = []

    def squeue(ids):
        polls.append(ids)
        return {"7_0": "RUNNING"} if len(polls) < 3 else {}  # then it left the queue (no accounting)

    monkeypatch.setattr(slurm, "_squeue", squeue)
    monkeypatch.setattr(slurm, "_sacct_state", lambda job_id: sacct)
    out = slurm.wait(jobs, [["planner=random"], ["planner=sig"]], first_num=4)
    assert out[1] is done and out[0].status == JobStatus.COMPLETED and out[0].return_value is None
    assert polls[0] == {"7"}  # one squeue call for the array's tasks
    [e] = slurm.ENDED
    assert (e.job_id, e.num, e.overrides) == ("7_0", 4, ["planner=random"])
    assert e.state == (sacct or "unknown") and "left the queue without a result" in e.reason
    if sacct is None:
        assert "no accounting" in e.reason


def test_a_queued_or_requeued_job_is_waited_for_and_squeue_failures_are_not_an_end(tmp_path, monkeypatch):
    job = FakeJob(tmp_path, "9")
    job._result = JobReturn(overrides=[])
    job._result.status, job._result.return_value = JobStatus.COMPLETED, None
    states = iter([None, {"9": "PENDING"}, {"9": "REQUEUED"}, None, {"9": "RUNNING"}] * 5)

    def squeue(ids):
        s = next(states)
        if s == {"9": "RUNNING"}:
            job.paths.result_pickle.write_bytes(b"x")  # the job writes its result
        return s

    monkeypatch.setattr(slurm, "_squeue", squeue)
    out = slurm.wait([job], [[]])
    assert out == [job._result] and not slurm.ENDED


def test_a_job_whose_task_raised_is_recorded_as_at_its_time_limit(tmp_path):
    failed = JobReturn(overrides=[])
    failed.status = JobStatus.FAILED
    failed.return_value = RuntimeError("Job not requeued because: timed-out too many times.")
    job = FakeJob(tmp_path, "3", failed)
    job.paths.result_pickle.write_bytes(b"x")
    out = slurm.wait([job], [["planner=tid"]])
    assert out[0].status == JobStatus.COMPLETED
    [e] = slurm.ENDED
    assert e.state == "TIMEOUT" and "time limit" in e.reason


def test_submitits_sacct_warnings_are_counted_not_shown():
    import logging

    slurm.BYPASSED.count = 0
    rec = logging.LogRecord("submitit", logging.WARNING, "", 0, "Call #3 - Bypassing sacct error x", None, None)
    other = logging.LogRecord("submitit", logging.WARNING, "", 0, "something else", None, None)
    assert slurm.BYPASSED.filter(rec) is False and slurm.BYPASSED.filter(other) is True
    assert slurm.BYPASSED.count == 1
