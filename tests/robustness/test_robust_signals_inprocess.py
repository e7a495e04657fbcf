"""Ctrl-C and SIGTERM in a single-process run (workers=1): the trials run in the runner's own
process, inside compiled (numba) kernels.

Facts tested: a signal that lands while a kernel runs comes back from it as ``SystemError:
... returned a result with an exception set`` (its cause the KeyboardInterrupt); the runner
treats it, and any interrupt the trial function caught, as an interrupt and never as a
failed trial. From the command line: exit 130 (SIGINT) or 143 (SIGTERM) within about a
second, one resume line, no failed trial, no traceback, and the resumed run holds exactly
the rows of an uninterrupted one -- for both belief models and for runner.threads=2, with
the signal sent to the process or to its process group.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time

import pandas as pd
import pytest

from bapp.run import interrupts, runner
from bapp import results
from bapp.run import store
from bapp.model.config import MissionConfig

from conftest import fake_trial
from test_robust_signals import BAPP_RUN, _as_from_a_terminal, _env, _wait_for

SMALL = {"experiment": "sig1", "rounds": 12, "path_length": 8, "grid": {"rows": 8, "cols": 8},
         "planner": {"name": "tid"}}


@contextlib.contextmanager
def _cli_handlers():
    handlers = interrupts.terminate_raises()
    try:
        yield
    finally:
        interrupts.restore(handlers)


def _payload(cfg: MissionConfig, threads: int = 1) -> tuple:
    return (cfg.to_dict(), None, runner.DEFAULT_TRIAL_FN, {}, threads)


# ---------------------------------------------------------------------- in process, real kernels
@pytest.mark.filterwarnings("ignore::bapp.joint.ConvergenceWarning")  # the joint trial's chains, cut short
@pytest.mark.parametrize("model, threads", [("mean_field", 1), ("joint", 1), ("mean_field", 2)],
                         ids=["mean_field", "joint", "threads2"])
def test_a_signal_inside_a_kernel_is_an_interrupt_not_a_failed_trial(model, threads):
    """The signal is sent at a random moment of a real trial, 6 times; each time _run_one
    raises the interrupt (before the fix most came back as a failed trial's SystemError)."""
    data = {**SMALL, "belief": {"model": model}}
    if threads > 1:
        data["team"] = {"explorers": 3}
    cfg = MissionConfig.from_dict(data)
    payload = _payload(cfg, threads)
    runner._run_one("warm", payload, 0, 0)  # compiled kernels loaded
    t0 = time.monotonic()
    runner._run_one("warm", payload, 0, 1)
    took = time.monotonic() - t0
    with _cli_handlers():
        for i, sig in enumerate([signal.SIGINT, signal.SIGTERM] * 3):
            timer = threading.Timer(took * (0.15 + 0.13 * i), os.kill, (os.getpid(), sig))
            timer.start()
            try:
                with pytest.raises(KeyboardInterrupt) as caught:
                    runner._run_one("warm", payload, 0, 2)
                    time.sleep(5)  # the trial ended before the signal: it lands here
            finally:
                timer.cancel()
            assert isinstance(caught.value, interrupts.Terminated) == (sig == signal.SIGTERM)
            assert interrupts.exit_code(caught.value) == 128 + sig
    runner._JOBS.clear()


_SEND = [True]  # the fakes below send their signal only while this holds


def _garbling_trial(cfg, seed, trial, hazard_map=None):
    """Models a compiled kernel: the interrupt comes back as a SystemError caused by it."""
    if not _SEND[0]:
        return fake_trial(cfg, seed, trial, hazard_map)
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    except KeyboardInterrupt as exc:
        raise SystemError("CPUDispatcher(<function k>) returned a result with an exception set") from exc
    return fake_trial(cfg, seed, trial, hazard_map)


def _swallowing_trial(cfg, seed, trial, hazard_map=None):
    """A trial function that catches the interrupt (a broad except in library code) and goes on."""
    if trial == 1 and _SEND[0]:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        except BaseException:  # noqa: BLE001 - what is being modelled
            pass
    return fake_trial(cfg, seed, trial, hazard_map)


def test_a_garbled_or_swallowed_interrupt_stops_the_run_and_is_recomputed_on_resume(tmp_path):
    m = MissionConfig.from_dict({"experiment": "t", "rounds": 3, "path_length": 4, "grid": {"rows": 6, "cols": 6}})
    for fn, code in ((_garbling_trial, 130), (_swallowing_trial, 143)):
        root = tmp_path / fn.__name__
        opts = runner.RunnerOptions(trial_fn=f"{__name__}:{fn.__name__}", progress=False, chunk_trials=1)
        with _cli_handlers(), pytest.raises(KeyboardInterrupt) as caught:
            runner.run(m, trials=3, seed=0, results_dir=root, workers=1, options=opts)
        assert interrupts.exit_code(caught.value) == code
        held = sorted(results.load(root)["trial"].unique()) if store.part_files(root) else []
        assert held == ([] if fn is _garbling_trial else [0])  # the interrupted trial is not stored
        # resuming (no signal this time) computes the interrupted trial like any other
        _SEND[0] = False
        try:
            report = runner.run(m, trials=3, seed=0, results_dir=root, workers=1, options=opts)
        finally:
            _SEND[0] = True
        assert not report.failed and report.skipped == len(held) and report.completed == 3 - len(held)
        assert sorted(results.load(root)["trial"].unique()) == [0, 1, 2]


def test_a_plain_system_error_is_still_a_failed_trial():
    """Only an interrupt is an interrupt: a SystemError of its own is reported as a failure."""
    def boom(*a, **k):
        raise SystemError("a real bug")

    runner._JOBS["k"] = (None, None, boom, {}, 1)
    try:
        trial, records, line, _ = runner._run_one("k", None, 0, 0)
    finally:
        runner._JOBS.clear()
    assert records is None and line == "SystemError: a real bug"


# ---------------------------------------------------------------------- from the command line
ARGS = ["planner=tid", "workers=1", "trials=40", "rounds=12", "path_length=8", "grid.rows=8", "grid.cols=8",
        "runner.chunk_trials=1", "runner.progress=false"]
CASES = {
    "mean_field-SIGINT-group": ([], signal.SIGINT, True),
    "joint-SIGTERM-pid": (["belief.model=joint"], signal.SIGTERM, False),
    "threads2-SIGINT-pid": (["runner.threads=2", "team.explorers=3", "team.partition=radial"], signal.SIGINT, False),
    "mean_field-SIGTERM-group": ([], signal.SIGTERM, True),
    "joint-SIGINT-group": (["belief.model=joint"], signal.SIGINT, True),
    "threads2-SIGTERM-group": (["runner.threads=2", "team.explorers=3", "team.partition=radial"], signal.SIGTERM, True),
}
FAST = ("mean_field-SIGINT-group", "joint-SIGTERM-pid", "threads2-SIGINT-pid")


def _interrupt_cli(tmp_path, extra, sig, group, root="r", after=1):
    """Start bapp-run, wait until ``after`` trials are stored, signal it mid-trial; return
    (exit code, seconds to exit, stderr)."""
    proc = subprocess.Popen([BAPP_RUN, *ARGS, *extra, f"results_dir={root}", "hydra.run.dir=h"], cwd=tmp_path,
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_as_from_a_terminal)
    try:
        before = len(store.part_files(tmp_path / root))
        assert _wait_for(lambda: len(store.part_files(tmp_path / root)) >= before + after
                         or proc.poll() is not None, 120, step=0.01)
        time.sleep(0.05)  # inside the next trial's planning
        assert proc.poll() is None, proc.communicate()
        (os.killpg if group else os.kill)(proc.pid, sig)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=30)
        return proc.returncode, time.monotonic() - t0, err
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def _check_interrupted(code, elapsed, err, sig):
    assert code == 128 + sig and elapsed < 1.5, (code, elapsed, err)
    assert "failed" not in err and "Traceback" not in err and "SystemError" not in err, err
    assert len([x for x in err.splitlines() if "resume with:" in x]) == 1, err


@pytest.mark.parametrize("case", [c if c in FAST else pytest.param(c, marks=pytest.mark.slow) for c in CASES])
def test_a_signal_stops_a_single_process_run_at_once(tmp_path, case):
    extra, sig, group = CASES[case]
    code, elapsed, err = _interrupt_cli(tmp_path, extra, sig, group)
    _check_interrupted(code, elapsed, err, sig)
    assert not (tmp_path / "h" / "failed-trials.log").exists()
    done = results.load(tmp_path / "r", strict=True)["trial"].nunique()
    assert 1 <= done < 40


@pytest.mark.slow
@pytest.mark.parametrize("model", ["mean_field", "joint"])
def test_interrupts_again_and_again_then_resume_give_the_uninterrupted_rows(tmp_path, model):
    """Five interrupts (SIGINT and SIGTERM, process and group), each one a resume of the
    last; then the resumed dataset equals an uninterrupted run's, trial for trial. Each
    interrupt lets one trial or more through, so the run needs trials to spare: with 8, a CI
    run had stored 7 before the fifth, and the last one finished before the signal was sent."""
    extra = ["trials=24", f"belief.model={model}"]
    ref = subprocess.run([BAPP_RUN, *ARGS, *extra, "results_dir=ref", "hydra.run.dir=h0"], cwd=tmp_path,
                         env=_env(), capture_output=True, text=True, timeout=600)
    assert ref.returncode == 0, ref.stderr
    for k, (sig, group) in enumerate([(signal.SIGINT, True), (signal.SIGTERM, False), (signal.SIGINT, False),
                                      (signal.SIGTERM, True), (signal.SIGINT, True)]):
        code, elapsed, err = _interrupt_cli(tmp_path, extra, sig, group)
        _check_interrupted(code, elapsed, err, sig)
    again = subprocess.run([BAPP_RUN, *ARGS, *extra, "results_dir=r", "hydra.run.dir=h"], cwd=tmp_path,
                           env=_env(), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    a, b = results.load(tmp_path / "ref", strict=True), results.load(tmp_path / "r", strict=True)
    cols = [c for c in a.columns if c not in ("path_cells",)]
    pd.testing.assert_frame_equal(a[cols].reset_index(drop=True), b[cols].reset_index(drop=True))


# ---------------------------------------------------------------------- inside a finalizer
def test_a_signal_inside_an_llvm_callback_is_sent_again_not_raised(monkeypatch):
    """numba's object-cache callbacks are Python that LLVM calls from native code (llvmlite's
    binding): an exception raised there is dropped and LLVM reads an unfilled buffer (a make
    test run died with SIGSEGV so). The handler sends the signal again instead, as for a finalizer."""
    import llvmlite.binding.executionengine as ee

    resent = []
    monkeypatch.setattr(interrupts, "_redeliver_later", resent.append)
    ns: dict = {}
    exec(compile("import sys\ndef callback():\n    return sys._getframe()\n", ee.__file__, "exec"), ns)
    frame = ns["callback"]()  # a frame whose code is llvmlite's binding
    interrupts._raise_interrupt(signal.SIGINT, frame)  # returns: nothing raised
    assert resent == [signal.SIGINT]
    with pytest.raises(KeyboardInterrupt):  # anywhere else it is raised at once
        interrupts._raise_interrupt(signal.SIGINT, sys._getframe())
    assert resent == [signal.SIGINT]


@pytest.mark.parametrize("sig, exc", [(signal.SIGTERM, interrupts.Terminated), (signal.SIGINT, KeyboardInterrupt)])
def test_a_signal_inside_a_finalizer_is_raised_after_it(monkeypatch, sig, exc):
    """Python drops an exception raised in ``__del__`` and prints "Exception ignored in ...": a
    signal landing while a finalizer runs (numba disposes its LLVM objects in one; a make
    test-slow run caught SIGTERM there) must neither print that nor be lost, but be raised
    once the finalizer has returned."""
    dropped = []
    monkeypatch.setattr("sys.unraisablehook", dropped.append)
    ran = []

    class Finalized:
        def __del__(self):
            os.kill(os.getpid(), sig)
            total = 0
            for k in range(20000):  # bytecodes: the handler runs at one of them, inside __del__
                total += k
            ran.append(total)

    with _cli_handlers():
        before = interrupts.arrivals()
        with pytest.raises(exc):
            obj = Finalized()
            del obj
            time.sleep(2.0)  # the signal is sent again 10 ms after the finalizer saw it
    assert ran == [sum(range(20000))]  # the finalizer ran to its end
    assert dropped == []
    assert interrupts.arrivals() - before == 2  # seen in the finalizer, then raised



@pytest.mark.parametrize("container", ["WeakKeyDictionary", "WeakSet"])
def test_a_signal_inside_a_weak_containers_callback_is_sent_again_not_raised(monkeypatch, container):
    """A thread pool's worker threads leave concurrent.futures' WeakKeyDictionary in a weakref
    callback, often on the main thread: a SIGINT landing there printed "Exception ignored in
    <function WeakKeyDictionary...remove>" and a traceback (a threads=2 interrupt test caught
    it). The handler sends the signal again instead, as in a finalizer."""
    import weakref

    frames = []

    class Spy(dict):  # the container's storage: its deletion runs inside the clean-up callback
        def __delitem__(self, k):
            frames.append(sys._getframe().f_back)
            super().__delitem__(k)

    class Spyset(set):
        def discard(self, k):
            frames.append(sys._getframe().f_back)
            super().discard(k)

    class Key:
        pass

    weak = getattr(weakref, container)()
    key = Key()
    if container == "WeakSet":
        weak.data = Spyset()
        weak.add(key)
    else:
        weak.data = Spy()
        weak[key] = 1
    del key  # the callback runs now, on this thread
    assert len(frames) == 1
    resent = []
    monkeypatch.setattr(interrupts, "_redeliver_later", resent.append)
    interrupts._raise_interrupt(signal.SIGINT, frames[0])  # returns: nothing raised
    assert resent == [signal.SIGINT]
    with pytest.raises(KeyboardInterrupt):
        interrupts._raise_interrupt(signal.SIGINT, sys._getframe())
