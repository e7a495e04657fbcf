"""Interrupts and crashes: Ctrl-C, SIGTERM and SIGKILL at random moments, then resume.

Facts tested: Ctrl-C (SIGINT to the process group, as a terminal sends it, or to the runner
alone) stops the workers within seconds, keeps every finished trial, prints one line with
the exact command that resumes, and exits 130 without a traceback (SIGTERM: the same, 143);
the rows on disk are whole trials of an uninterrupted run. SIGKILL at any moment leaves no
file the loader accepts half-written; resuming after many kills gives exactly the rows of an
uninterrupted run, each trial stored once.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from bapp import cli, results
from bapp.run import store
from bapp.run import runner
from bapp.model.config import MissionConfig

from conftest import fake_spec, fake_trial, fake_trial_slow, subprocess_env

BIN = Path(sys.executable).parent
BAPP_RUN = str(BIN / "bapp-run")
KEY = ["config_hash", "trial", "round", "robot"]


def _env(**extra) -> dict:
    env = subprocess_env(**extra)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"  # the printed resume command says bapp-run
    return env


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _as_from_a_terminal() -> None:
    """In the child before exec: Ctrl-C at its default, as a shell started from a terminal
    gives it. (In a full slow run the pytest process itself once had SIGINT ignored -- source
    not found -- and an ignored SIGINT is inherited, so bapp-run rightly ignored Ctrl-C.)"""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _signal_status(pid: int) -> str:
    """SigBlk / SigIgn / SigCgt of a process (hex masks; SIGINT is bit 1, value 0x2)."""
    with contextlib.suppress(OSError):
        return " ".join(x.strip() for x in Path(f"/proc/{pid}/status").read_text().splitlines()
                        if x.startswith(("SigBlk", "SigIgn", "SigCgt")))
    return "?"


def _wait_for(cond, timeout: float, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


def _whole_trials_of(partial: pd.DataFrame, ref: pd.DataFrame) -> None:
    """Every trial in ``partial`` is complete and equal to that trial of ``ref`` (both sorted by key)."""
    cols = [c for c in ref.columns if c != "path_cells"]
    held = set(zip(partial["config_hash"], partial["trial"]))
    same = ref[[k in held for k in zip(ref["config_hash"], ref["trial"])]]
    pd.testing.assert_frame_equal(same[cols].reset_index(drop=True), partial[cols].reset_index(drop=True))


# ---------------------------------------------------------------------- Ctrl-C / SIGTERM
ARGS = ["+experiment=smoke", "trials=12", "workers=2", "runner.chunk_trials=1",
        f"runner.trial_fn={fake_spec(fake_trial_slow)}"]


def test_ctrl_c_keeps_finished_trials_and_prints_the_command_that_resumes(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("BAPP_FAKE_SLEEP", "0")
    assert cli.main([*ARGS, "workers=1", "results_dir=ref"]) == 0  # the uninterrupted reference
    capsys.readouterr()
    ref = results.load(tmp_path / "ref")

    proc = subprocess.Popen([BAPP_RUN, *ARGS, "results_dir=r"], cwd=tmp_path, env=_env(BAPP_FAKE_SLEEP="0.3"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_as_from_a_terminal)
    try:
        assert _wait_for(lambda: len(store.part_files(tmp_path / "r")) >= 2, 60)
        workers = _children(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        t0 = time.monotonic()
        out, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and elapsed < 5, (proc.returncode, elapsed, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = [x for x in err.splitlines() if "interrupted" in x]
    assert len(lines) == 1, err
    assert workers and _wait_for(lambda: not any(_alive(w) for w in workers), 5)
    partial = results.load(tmp_path / "r", strict=True)
    assert 2 <= partial["trial"].nunique() < 12
    _whole_trials_of(partial, ref)

    # the printed command, run as printed, resumes to exactly the uninterrupted rows
    command = lines[0].split("resume with: ", 1)[1]
    assert command == f"cd {tmp_path} && bapp-run {' '.join(ARGS)} results_dir=r"
    again = subprocess.run(command, shell=True, env=_env(BAPP_FAKE_SLEEP="0"), capture_output=True,
                           text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    done = partial["trial"].nunique()
    assert f"12 trials, {12 - done} computed now, {done} already there" in again.stdout
    final = results.load(tmp_path / "r", strict=True)
    assert not final.duplicated(subset=KEY).any()
    pd.testing.assert_frame_equal(ref.drop(columns="path_cells"), final.drop(columns="path_cells"))


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow)],
                         ids=["SIGINT", "SIGTERM"])
def test_a_signal_to_the_runner_alone_stops_long_trials_at_once(tmp_path, sig, code):
    """The trials sleep 60 s: without stopping the workers the program would hang that long."""
    proc = subprocess.Popen([BAPP_RUN, *ARGS, "trials=4", "results_dir=r"], cwd=tmp_path,
                            env=_env(BAPP_FAKE_SLEEP="60"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=_as_from_a_terminal)
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) >= 2, 60)
        time.sleep(1.0)  # the workers are importing or inside their first trial
        workers = _children(proc.pid)
        os.kill(proc.pid, sig)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == code and elapsed < 5, (proc.returncode, elapsed, err)
    assert "Traceback" not in err and len([x for x in err.splitlines() if "resume with:" in x]) == 1, err
    assert _wait_for(lambda: not any(_alive(w) for w in workers), 5), "workers outlived the runner"
    assert results.load(tmp_path / "r", strict=True).empty


def test_ctrl_c_hammered_still_saves_the_finished_trials_without_a_traceback(tmp_path):
    """Four SIGINTs 1 ms apart; the finished trials sit in the chunk buffer (chunks of 100).

    Before the fix a second Ctrl-C cut the clean-up short (no trial saved, a traceback) and
    workers printed KeyboardInterrupt tracebacks."""
    # 200 trials of 0.1 s on 2 workers: about 10 s of work, so the signals land mid-run on any
    # machine (with 40 trials a fast machine had finished, and the signals hit the exit)
    marks = tmp_path / "done"
    marks.mkdir()
    proc = subprocess.Popen([BAPP_RUN, *ARGS, "trials=200", "runner.chunk_trials=1000", "results_dir=r"],
                            cwd=tmp_path, env=_env(BAPP_FAKE_SLEEP="0.1", BAPP_FAKE_MARK=str(marks)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_as_from_a_terminal)
    try:
        # a few trials done, none written yet (on a loaded machine a fixed sleep was not enough)
        assert _wait_for(lambda: len(list(marks.iterdir())) >= 10, 120)
        # their results reach the parent: 0.3 s was too short once, under make test's xdist with
        # other work on the 2 cores (0 trials saved); the run has 200, so 1 s cannot reach its end
        time.sleep(1.0)
        for _ in range(4):
            os.killpg(proc.pid, signal.SIGINT)
            time.sleep(0.001)
        _, err = proc.communicate(timeout=30)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "SpawnProcess" not in err, err
    assert len([x for x in err.splitlines() if "resume with:" in x]) == 1, err
    df = results.load(tmp_path / "r", strict=True)
    assert df["trial"].nunique() >= 3 and len(df) == 4 * df["trial"].nunique()  # whole trials (4 rounds)


ENTRY_THEN_CTRL_C = textwrap.dedent("""
    import os, signal, sys, time
    import bapp.cli
    bapp.cli.main = lambda argv=None: 0  # a run that finished: everything is on disk
    from bapp.cli import _entry
    code = _entry.main()
    os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the program exits
    time.sleep(0.2)
    sys.exit(code)
""")


def test_ctrl_c_after_the_run_is_over_changes_nothing(tmp_path):
    """A Ctrl-C after the work is done used to kill the exiting interpreter by SIGINT (exit
    status -2, no message) or print a traceback; now the exit status is the run's own."""
    proc = subprocess.run([sys.executable, "-c", ENTRY_THEN_CTRL_C], cwd=tmp_path, env=_env(), capture_output=True,
                          text=True, timeout=60, preexec_fn=_as_from_a_terminal)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, (proc.returncode, proc.stderr)


def _mission() -> MissionConfig:
    return MissionConfig.from_dict({"experiment": "t", "rounds": 3, "path_length": 4, "grid": {"rows": 6, "cols": 6}})


def fake_trial_interrupted_at_2(cfg, seed, trial, hazard_map=None):
    if trial == 2:
        raise KeyboardInterrupt
    return fake_trial(cfg, seed, trial, hazard_map)


def test_an_interrupt_in_process_keeps_the_finished_trials(tmp_path):
    opts = runner.RunnerOptions(trial_fn=f"{__name__}:fake_trial_interrupted_at_2", progress=False, chunk_trials=5)
    with pytest.raises(KeyboardInterrupt):
        runner.run(_mission(), trials=5, seed=0, results_dir=tmp_path, workers=1, options=opts)
    # trials 0 and 1 were only in the buffer (chunks of 5): written on the way out
    assert sorted(results.load(tmp_path, strict=True)["trial"].unique()) == [0, 1]


def test_an_interrupt_during_a_chunk_write_books_the_chunk_once(tmp_path, monkeypatch):
    """Ctrl-C landing just after the file is in place must not write the same trials again."""
    real = store.write_chunk

    def write_then_sigint(*a, **kw):
        path = real(*a, **kw)
        os.kill(os.getpid(), signal.SIGINT)  # arrives inside the write's critical section
        return path

    monkeypatch.setattr(store, "write_chunk", write_then_sigint)
    opts = runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False, chunk_trials=1)
    with pytest.raises(KeyboardInterrupt):
        runner.run(_mission(), trials=4, seed=0, results_dir=tmp_path, workers=1, options=opts)
    files = store.part_files(tmp_path)
    assert [store.file_metadata(f)["trials"] for f in files] == [[0]]


# ---------------------------------------------------------------------- SIGKILL at random moments
DRIVER = textwrap.dedent("""
    import sys
    from bapp.run import runner
    from bapp.model.config import MissionConfig

    if __name__ == "__main__":
        if len(sys.argv) > 5:  # slow writes: each part file spends 20 ms half-written, so kills land there
            import io, time
            import pyarrow.parquet as pq

            real = pq.write_table

            def slow(table, where, **kw):
                buf = io.BytesIO()
                real(table, buf, **kw)
                data = buf.getvalue()
                where.write(data[: len(data) // 2])
                where.flush()
                time.sleep(0.02)
                where.write(data[len(data) // 2:])

            pq.write_table = slow
        root, trials, workers, chunk = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
        m = MissionConfig.from_dict({"experiment": "kill", "rounds": 30, "path_length": 4,
                                     "grid": {"rows": 6, "cols": 6}})
        runner.run(m, trials=trials, seed=0, results_dir=root, workers=workers,
                   options=runner.RunnerOptions(trial_fn="conftest:fake_trial", progress=False,
                                                chunk_trials=chunk))
""")


def kill_and_resume(tmp_path: Path, kills: int, seed: int, trials: int = 60) -> dict:
    """Kill a run (runner pid, SIGKILL) at random moments ``kills`` times, resuming each time."""
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    ref, root = tmp_path / "ref", tmp_path / "r"
    runner.run(MissionConfig.from_dict({"experiment": "kill", "rounds": 30, "path_length": 4,
                                        "grid": {"rows": 6, "cols": 6}}),
               trials=trials, seed=0, results_dir=ref, workers=1,
               options=runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False, chunk_trials=50))
    reference = results.load(ref)
    rng = random.Random(seed)
    env = _env()
    stats = {"kills": 0, "mid_run": 0, "finished_before_kill": 0, "killed_mid_write": 0}
    seen_debris: set[Path] = set()
    for k in range(kills):
        workers = 2 if k % 4 == 3 else 1
        chunk = rng.choice([1, 1, 2, 3])
        slow = ["slow-writes"] if k % 2 else []
        proc = subprocess.Popen([sys.executable, str(driver), str(root), str(trials), str(workers), str(chunk), *slow],
                                cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                start_new_session=True, preexec_fn=_as_from_a_terminal)
        try:
            before = len(store.part_files(root))
            # a random moment: a few during start-up, most while trials run and chunks are written
            if rng.random() < 0.8:
                _wait_for(lambda: proc.poll() is not None or len(store.part_files(root)) > before, 30, step=0.005)
            time.sleep(rng.uniform(0.0, 0.25))
            children = _children(proc.pid)
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
                stats["kills"] += 1
            else:
                stats["finished_before_kill"] += 1
            proc.wait(timeout=30)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
        assert _wait_for(lambda: not any(_alive(c) for c in children), 10), "orphan workers"
        # whatever the moment, every file the loader sees is a complete part file of whole trials
        for f in store.part_files(root):
            assert store.check_part(f)[1] is None, f
        partial = results.load(root, strict=True)
        _whole_trials_of(partial, reference)
        stats["mid_run"] += 0 < partial["trial"].nunique() < trials
        debris = set(root.rglob(".part-*.tmp"))
        stats["killed_mid_write"] += len(debris - seen_debris)
        seen_debris |= debris
        if partial["trial"].nunique() == trials:
            break
    done = subprocess.run([sys.executable, str(driver), str(root), str(trials), "1", "10"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    held = [t for f in store.part_files(root) for t in store.file_metadata(f)["trials"]]
    assert sorted(held) == list(range(trials)), "a trial is stored twice or missing"
    final = results.load(root, strict=True)
    pd.testing.assert_frame_equal(reference.drop(columns="path_cells"), final.drop(columns="path_cells"))
    return stats


@pytest.mark.slow  # make test's 5-minute budget; CI runs it in make test-slow
def test_sigkill_at_random_moments_a_few_times(tmp_path):
    stats = kill_and_resume(tmp_path, kills=3, seed=1, trials=300)
    assert stats["kills"] >= 2, stats


@pytest.mark.slow
def test_sigkill_at_random_moments_25_times(tmp_path):
    stats = kill_and_resume(tmp_path, kills=25, seed=2, trials=800)
    assert stats["kills"] >= 20 and stats["mid_run"] >= 15 and stats["killed_mid_write"] >= 5, stats
    print(stats)


@pytest.mark.slow
def test_ctrl_c_in_a_multirun_resumes_the_whole_sweep(tmp_path, monkeypatch, capsys):
    args = ["-m", "+experiment=smoke", "trials=10", "workers=2", "runner.chunk_trials=1",
            f"runner.trial_fn={fake_spec(fake_trial_slow)}"]
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("BAPP_FAKE_SLEEP", "0")
    assert cli.main([*args, "workers=1", "results_dir=ref"]) == 0
    capsys.readouterr()
    ref = results.load(tmp_path / "ref")
    assert ref["config_hash"].nunique() == 4
    parent_sigint = signal.getsignal(signal.SIGINT)
    proc = subprocess.Popen([BAPP_RUN, *args, "results_dir=r"], cwd=tmp_path, env=_env(BAPP_FAKE_SLEEP="0.3"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_as_from_a_terminal)
    try:  # interrupt inside the second job of the sweep
        assert _wait_for(lambda: len({f.parent for f in store.part_files(tmp_path / "r")}) >= 2, 90)
        assert proc.poll() is None, "the sweep ended before the interrupt (a loaded machine?)"
        status = [str(signal.getsignal(signal.SIGINT))]
        for _ in range(5):
            status.append(_signal_status(proc.pid))
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    # (failed twice in full slow runs with exit 0 and no output, never alone: the status
    # line says whether the child had SIGINT ignored or blocked)
    assert proc.returncode == 130 and "Traceback" not in err, (proc.returncode, err, parent_sigint, status)
    line = [x for x in err.splitlines() if "resume with:" in x]
    assert len(line) == 1 and " -m " in line[0]
    _whole_trials_of(results.load(tmp_path / "r", strict=True), ref)
    again = subprocess.run(line[0].split("resume with: ", 1)[1], shell=True, env=_env(BAPP_FAKE_SLEEP="0"),
                           capture_output=True, text=True, timeout=240)
    assert again.returncode == 0, again.stderr
    final = results.load(tmp_path / "r", strict=True)
    pd.testing.assert_frame_equal(ref.drop(columns="path_cells"), final.drop(columns="path_cells"))


@pytest.mark.parametrize("multirun", [False, True], ids=["run", "multirun"])
def test_ctrl_c_while_hydra_composes_is_an_interrupt_not_an_error(tmp_path, monkeypatch, capsys, multirun):
    """A Ctrl-C inside Hydra's or OmegaConf's code could surface as another exception (seen
    when fuzzing: an UnboundLocalError reported as bad input with exit 2, an OmegaConf
    AttributeError with a traceback and exit 1). Composing now holds the signal back until
    the run starts. The fake compose models that library code: it turns a KeyboardInterrupt
    that reaches it into a RuntimeError."""
    import hydra

    real = hydra.compose
    sent = []

    def compose(*args, **kwargs):
        if not sent:
            sent.append(1)
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
            except KeyboardInterrupt:
                raise RuntimeError("cannot access local variable 'f'") from None
        return real(*args, **kwargs)

    monkeypatch.setattr(hydra, "compose", compose)
    monkeypatch.chdir(tmp_path)
    argv = ["-m", "planner=random,sig"] if multirun else []
    code = cli.main([*argv, "trials=2", "workers=1", "rounds=2", "grid.rows=4", "grid.cols=4",
                     "path_length=3", "results_dir=r", "runner.progress=false"])
    err = capsys.readouterr().err
    assert sent and code == 130, err
    assert "interrupted;" in err and "resume with:" in err
    assert "error" not in err and "Traceback" not in err
    assert not store.part_files(tmp_path / "r")  # stopped before any trial


def _signal_mid_run(tmp_path, command: str, args: list, sig, launcher: str) -> tuple[int, str]:
    """Start ``command`` on slow fake trials in a session of its own, as from a terminal; once two
    trials have finished, send ``sig`` to its process group; its exit code and stderr.

    launcher basic: the runner in the command's own process; subprocess: through bapp-run -m,
    as under any other launcher (BAPP_SUBPROCESS=1 forces that path with the basic launcher)."""
    marks = tmp_path / "done"
    marks.mkdir()
    extra = {"BAPP_SUBPROCESS": "1"} if launcher == "subprocess" else {}
    proc = subprocess.Popen([str(BIN / command), *args, f"runner.trial_fn={fake_spec(fake_trial_slow)}"],
                            cwd=tmp_path, env=_env(BAPP_FAKE_SLEEP="0.3", BAPP_FAKE_MARK=str(marks), **extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_as_from_a_terminal)
    try:
        assert _wait_for(lambda: len(list(marks.iterdir())) >= 2, 120)
        os.killpg(proc.pid, sig)
        _, err = proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, err


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow)])
@pytest.mark.parametrize("launcher", ["basic", "subprocess"])
def test_a_signal_to_bapp_decide_mid_look_stops_it_with_one_resume_line(tmp_path, sig, code, launcher):
    """bapp-decide runs its looks through bapp-run; a signal to the group (Ctrl-C at a terminal)
    stops both, keeps the finished trials, and says so once: no "the runner failed", no traceback."""
    rc, err = _signal_mid_run(tmp_path, "bapp-decide", ["experiment=fig3", "lethality=0.9", "trials=5",
                              "decide.max_trials=10", "workers=1", "results_dir=r", "decide.out=out"], sig, launcher)
    assert rc == code, err
    assert "Traceback" not in err and "the runner failed" not in err, err
    assert "interrupted" in err and "run the same command again to resume" in err, err
    assert not (tmp_path / "out" / "verdicts.json").exists()  # no look was complete
    done = results.load(tmp_path / "r")
    assert done["trial"].nunique() >= 1  # the finished trials are on disk
    if launcher == "subprocess":  # bapp-run was not killed before it had written them
        assert "bapp-run: interrupted; finished trials are kept" in err, err


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow)])
@pytest.mark.parametrize("launcher", ["basic", "subprocess"])
def test_a_signal_to_bapp_figures_mid_run_stops_it_with_one_resume_line(tmp_path, sig, code, launcher):
    """bapp-figures asks the runner for a preset's trials (in its own process under the basic
    launcher, else through bapp-run -m); a signal to the group keeps the finished trials, draws
    nothing, and says so once: no traceback, no report from a half-run sweep."""
    rc, err = _signal_mid_run(tmp_path, "bapp-figures", ["--only", "fig3", "--out", "figs", "--results", "r",
                              "trials=5", "workers=1", "lethality=0.9"], sig, launcher)
    assert rc == code, err
    assert "Traceback" not in err and "the runner failed" not in err, err
    assert "bapp-figures: interrupted; finished trials are kept" in err, err
    assert not (tmp_path / "figs" / "REPORT.md").exists()
    assert results.load(tmp_path / "r")["trial"].nunique() >= 1  # the finished trials are on disk
    if launcher == "subprocess":  # bapp-run was not killed before it had written them
        assert "bapp-run: interrupted; finished trials are kept" in err, err
