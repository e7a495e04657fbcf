"""What a run loads, and when; and the quick exit of the console script.

Start-up and shut-down are the serial part of a run: with two workers a 50-trial run spends
about 16 s in trials, so every tenth of a second before the first trial or after the last
shows in the speed-up (issue 6). These tests pin the facts behind the time saved.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from bapp import results
from bapp.run import store
from conftest import fake_spec, fake_trial_modules, subprocess_env

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")
SMALL = ["grid.rows=4", "grid.cols=4", "rounds=2", "path_length=3", "runner.progress=false"]


@pytest.mark.parametrize("module", [False, True], ids=["bapp-run", "python -m bapp.cli"])
def test_workers_do_not_import_hydra_pandas_or_pyarrow(tmp_path, module):
    """multiprocessing's spawn re-imports the main module in each worker; under
    ``python -m bapp.cli`` that used to be the CLI module, so every worker imported Hydra.
    Only the parent writes Parquet, so no worker needs pandas or pyarrow either."""
    cmd = [sys.executable, "-m", "bapp.cli"] if module else [BAPP_RUN]
    p = subprocess.run([*cmd, "trials=4", "workers=2", "results_dir=res", *SMALL,
                        f"runner.trial_fn={fake_spec(fake_trial_modules)}"],
                       cwd=tmp_path, env=subprocess_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    df = results.load(tmp_path / "res")
    assert df["trial"].nunique() == 4
    for m in ("hydra", "pandas", "pyarrow"):
        assert not df[f"worker_has_{m}"].any(), m


def test_results_module_does_not_import_pandas():
    code = "import sys, bapp.results; print('pandas' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], env=subprocess_env(), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


PARENT_OF_A_POOL = textwrap.dedent("""
    import sys
    from bapp import cli
    code = cli.main(["trials=2", "workers=2", "results_dir=res", {small}])
    print(code, "numba" in sys.modules, "bapp.model.mission" in sys.modules)
""")


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_parent_of_a_pool_run_never_loads_the_planner(tmp_path):
    """The parent only hands trials to workers: it needs neither bapp.model.mission nor numba."""
    small = ", ".join(repr(a) for a in SMALL)
    out = subprocess.run([sys.executable, "-c", PARENT_OF_A_POOL.format(small=small)], cwd=tmp_path,
                         env=subprocess_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "0 False False"
    assert results.load(tmp_path / "res")["trial"].nunique() == 2


def test_a_bad_trial_function_is_still_refused_before_any_work(tmp_path):
    p = subprocess.run([BAPP_RUN, "trials=2", "workers=2", "results_dir=res", *SMALL,
                        "runner.trial_fn=no_such_module_xyz:simulate"],
                       cwd=tmp_path, env=subprocess_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "runner.trial_fn='no_such_module_xyz:simulate': cannot import it" in p.stderr
    assert not (tmp_path / "res").exists() or not store.part_files(tmp_path / "res")


def test_quick_exit_delivers_redirected_output_and_the_exit_code(tmp_path):
    """stdout to a file is block-buffered (unless PYTHONUNBUFFERED): the quick exit must flush it."""
    env = {k: v for k, v in subprocess_env().items() if k != "PYTHONUNBUFFERED"}
    with open(tmp_path / "out.txt", "w") as out, open(tmp_path / "err.txt", "w") as err:
        ok = subprocess.run([BAPP_RUN, "trials=2", "workers=1", "results_dir=res", *SMALL],
                            cwd=tmp_path, env=env, stdout=out, stderr=err, timeout=120)
    text = (tmp_path / "out.txt").read_text()
    assert ok.returncode == 0, (tmp_path / "err.txt").read_text()
    assert text.startswith("results: ") and "final entropy (95% CI)" in text and text.endswith(")\n")
    with open(tmp_path / "cfg.txt", "w") as out:  # Hydra prints it; no log handler flushes it
        shown = subprocess.run([BAPP_RUN, "--cfg", "job"], cwd=tmp_path, env=env, stdout=out, timeout=60)
    assert shown.returncode == 0 and "lethality: 0.9" in (tmp_path / "cfg.txt").read_text()
    bad = subprocess.run([BAPP_RUN, "lethality=7"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "lethality=7.0: must be a probability in [0, 1]" in bad.stderr


PROFILED = textwrap.dedent("""
    import cProfile, sys
    sys.argv = ["bapp-run", "trials=1", "workers=1", "results_dir=res", {small}]
    from bapp.cli._entry import console
    cProfile.run("console()", "prof.out")
""")


def test_a_profiled_run_still_writes_its_profile(tmp_path):
    """Profilers and coverage write their output at the normal interpreter exit; under one,
    the console script exits the normal way."""
    small = ", ".join(repr(a) for a in SMALL)
    out = subprocess.run([sys.executable, "-c", PROFILED.format(small=small)], cwd=tmp_path,
                         env=subprocess_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "prof.out").stat().st_size > 0


LEFT_RUNNING = textwrap.dedent("""
    import sys, threading, time
    import bapp.cli

    def finish_later():
        time.sleep(0.5)
        open("finished.txt", "w").write("done")

    def main(argv=None):  # a launcher that leaves a non-daemon thread behind (as loky does)
        threading.Thread(target=finish_later).start()
        return 0

    bapp.cli.main = main
    from bapp.cli._entry import console
    console()
""")


def test_quick_exit_waits_for_what_is_still_running(tmp_path):
    """A non-daemon thread (the joblib launcher's loky executor) is joined by the normal exit,
    before the atexit handlers; the quick exit must not cut it off (it hung the joblib runs)."""
    out = subprocess.run([sys.executable, "-c", LEFT_RUNNING], cwd=tmp_path, env=subprocess_env(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "finished.txt").read_text() == "done"


@pytest.mark.slow  # make test's 5-minute budget; CI runs it in make test-slow
def test_python_m_bapp_cli_runs_under_cprofile(tmp_path):
    """`python -m cProfile -m bapp.cli` used to fail (NameError) resolving the schema of the
    copy of the CLI module that cProfile executes; that copy now only hands over."""
    p = subprocess.run([sys.executable, "-m", "cProfile", "-o", "prof.out", "-m", "bapp.cli", "trials=1",
                        "workers=1", "results_dir=res", *SMALL],
                       cwd=tmp_path, env=subprocess_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "results: " in p.stdout and (tmp_path / "prof.out").stat().st_size > 0
    assert results.load(tmp_path / "res")["trial"].nunique() == 1
