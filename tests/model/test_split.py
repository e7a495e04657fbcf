"""bapp._split.run_parts: every part runs once, on its own thread, and the call returns or
raises only after the last part has ended."""

from __future__ import annotations

import threading
import time

import pytest

from bapp._split import run_parts


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_each_part_runs_once_on_its_own_thread_the_first_on_the_caller(n):
    seen = []
    lock = threading.Lock()

    def part(j):
        time.sleep(0.01)  # the parts overlap: each on a thread of its own
        with lock:
            seen.append((j, threading.get_ident()))

    run_parts(part, n)
    assert sorted(j for j, _ in seen) == list(range(n))
    assert len({t for _, t in seen}) == n
    if n:
        assert dict(seen)[0] == threading.get_ident()


def test_an_error_in_a_part_is_raised_after_every_part_ended():
    ended = []

    def part(j):
        if j == 0:
            raise KeyboardInterrupt  # e.g. Ctrl-C landing on the calling thread's part
        time.sleep(0.05)
        ended.append(j)

    with pytest.raises(KeyboardInterrupt):
        run_parts(part, 3)
    assert sorted(ended) == [1, 2]  # no helper still runs (and writes) once the call is over


def test_the_first_failing_part_in_order_is_the_one_raised():
    def part(j):
        if j == 2:
            raise ValueError("two")
        if j == 1:
            time.sleep(0.02)
            raise RuntimeError("one")

    with pytest.raises(RuntimeError, match="one"):
        run_parts(part, 3)


def test_a_part_whose_thread_cannot_start_runs_on_the_calling_thread(monkeypatch):
    """Under a limit on threads (RLIMIT_NPROC, a container's pids limit) Thread.start raises
    RuntimeError: the part then runs here, and every part still runs once."""
    seen = []
    real = threading.Thread.start

    def start(self):
        if self.name.endswith("-2"):
            raise RuntimeError("can't start new thread")
        real(self)

    monkeypatch.setattr(threading.Thread, "start", start)
    run_parts(lambda j: seen.append((j, threading.get_ident())), 3)
    assert sorted(j for j, _ in seen) == [0, 1, 2]
    assert dict(seen)[2] == dict(seen)[0] == threading.get_ident() != dict(seen)[1]


def test_a_mission_on_two_threads_that_cannot_start_plans_what_one_thread_plans(monkeypatch):
    from bapp.model.config import MissionConfig
    from bapp.model.mission import simulate

    cfg = MissionConfig.from_dict({"grid": {"rows": 30, "cols": 30}, "team": {"explorers": 6}, "rounds": 4,
                                   "planner": {"name": "tid"}})
    one = simulate(cfg, 2, 0, threads=1)

    def start(self):
        raise RuntimeError("can't start new thread")

    monkeypatch.setattr(threading.Thread, "start", start)
    assert simulate(cfg, 2, 0, threads=2) == one
