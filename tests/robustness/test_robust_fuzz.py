"""Fuzzing the command line: random overrides from a grammar, each refused in one line or run.

Every case is ``+experiment=smoke trials=1 rounds=1 workers=1 results_dir=<tmp>`` plus one to
three overrides drawn from a grammar: known and unknown keys, values of the wrong type,
out-of-range, empty, huge, NaN/inf, odd strings, lists for scalars, unknown config-group
options, ``+``/``++``/``~`` prefixes, interpolations. The fact tested: bapp either refuses the
command line with exactly one line (``bapp-run: error: ...``, exit code 2), or runs it to the
end (exit 0, or 1 with one line per failed trial) -- never a traceback, a hang or a results
file the loader would not accept.

Fast part: 200 cases through the pre-flight validation in-process (what ``main`` calls first)
and the first few accepted ones run in-process. Slow part: 400 more cases, every accepted one
run in-process under an alarm, and 20 random cases through real ``bapp-run`` subprocesses.
The grammar is seeded: a failure names its case number and argv, and reproduces.
"""

from __future__ import annotations

import contextlib
import io
import math
import random
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from bapp import cli, results
from bapp.run import errors, sweep

from conftest import subprocess_env

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")

GROUPS = {"planner": ["random", "std_itp", "sig", "tid"], "world": ["bernoulli", "clusters", "file"],
          "team": ["single", "radial", "relocating"], "runner": ["default"]}
# keys whose valid values change the amount of work: the grammar keeps their valid values small
# (a valid request for 10**12 rounds is a long run, not a hang)
SIZE_KEYS = {"trials", "rounds", "path_length", "grid.rows", "grid.cols", "planner.beam_width",
             "team.explorers", "budget.energy", "workers", "runner.chunk_trials", "world.count",
             "team.search_radius", "team.pool"}
HUGE = ["1e308", "-1e308", "1e400", "100000000000000000000000000000", "9223372036854775808",
        "-9223372036854775809", "179769313486231570000000000000000000000000000000000000000"]
NANS = ["nan", "NaN", "inf", "-inf", "+inf", "Infinity", "-nan"]
ODD = ["abc", "''", '""', "'a b'", "λ", "'x,y'", "null", "None", "true", "yes", "???", "${oc.env:HOME}",
       "${oc.env:BAPP_NO_SUCH_VAR}", "${nope}", "${lethality}", "'${'", "a=b", "'='", "\\\\", "%", "'$'",
       "'#'", "0x10", "1_000", "1e-400", "-0", "+1", ".5", "5.", "'" + "x" * 300 + "'", "'a\\nb'", "{}",
       "{a:1}", "[[1]]", "'[1'", "[1,", "(1)", "' '", "~", "@", "&"]
LISTS = ["[]", "[0.5]", "[1,2]", "[0.5,0.6,0.7]", "[a,b]", "[null]", "[nan]", "[1e308]", "[[0.5]]", "[true]"]
UNKNOWN = ["lethalty", "foo", "grid.foo", "planner.beam", "robot.explorer_malfunction", "a.b.c.d", "Grid.rows",
           "trials.x", "grid.rows.x", "hydra.foo", "hydra.job.name", "_self_", "1", "λ", "planner.alphas.0",
           "experiment.x", "team.explorers.y", "runner.nope", "budget", "robots"]
SAFE_DIRS = ["rd2", "./rd3", "rd/sub/deep", "/dev/null", "/proc/no/such", "''", "' '", "rd$x"]
SAFE_FNS = ["nope:x", "bapp.model.mission", "bapp.model.mission:nope", "math:pi", "''", "bapp.model.mission:simulate", ":", "a:b:c"]



def _preflight(argv):
    """What bapp-run does before any job: compose and validate every job; the refusal line or None."""
    try:
        plan = sweep.compose_jobs(argv)
    except sweep.Refused as exc:
        return str(exc)
    if plan.note:
        print(plan.note, file=sys.stderr)
    return None

def _numbers(rng: random.Random, key: str) -> str:
    small = ["-1", "0", "1", "2", "3", "0.0", "0.5", "1.0", "1.5", "-0.5", "2.5", "0.05", "0.99", "5", "10",
             "1e-3", "1e3" if key not in SIZE_KEYS else "4"]
    return rng.choice(small)


def _value(rng: random.Random, key: str) -> str:
    if key == "results_dir":
        return rng.choice(SAFE_DIRS)
    if key == "runner.trial_fn":
        return rng.choice(SAFE_FNS)
    if key == "world.file":
        return rng.choice(["map.csv", "missing.csv", "/etc/hostname", "/dev/zero", "''", "bad.csv", "map.npy"])
    if key == "workers":  # never more than one worker process: the machine is shared
        return rng.choice(["1", "0", "-1", "null", "abc", "1.5", "[1]", "", "nan", *HUGE[3:5]])
    kind = rng.choices(["num", "huge", "nan", "odd", "list", "empty", "bool", "choice"],
                       [5, 2, 2, 3, 2, 1, 1, 2])[0]
    if kind == "num":
        return _numbers(rng, key)
    if kind == "huge":
        return rng.choice(HUGE)
    if kind == "nan":
        return rng.choice(NANS)
    if kind == "odd":
        return rng.choice(ODD)
    if kind == "list":
        return rng.choice(LISTS)
    if kind == "empty":
        return ""
    if kind == "bool":
        return rng.choice(["true", "false", "True", "FALSE"])
    return rng.choice(["sig", "tid", "random", "std_itp", "shannon", "be_prior", "be_literal", "own", "none",
                       "radial", "entropy_balanced", "loss", "fixed", "spawn", "fork", "forkserver",
                       "bernoulli", "clusters", "file"])


def _override(rng: random.Random, known: list[str]) -> str:
    r = rng.random()
    if r < 0.55:
        key = rng.choice(known)
    elif r < 0.7:
        key = rng.choice(UNKNOWN)
    elif r < 0.85:  # a config group
        group = rng.choice([*GROUPS, "experiment"])
        prefix = "+" if group == "experiment" else rng.choice(["", "", "+", "~"])
        options = GROUPS.get(group, ["fig3", "fig5a", "fig5b", "smoke"])
        value = rng.choice([*options, "nope", "", "null", "[sig]", "sig,tid", "fig9", "../config"])
        return f"{prefix}{group}={value}" if prefix != "~" or rng.random() < 0.5 else f"~{group}"
    else:  # a sweep without -m (refused) or a range/choice function
        key = rng.choice(known)
        return f"{key}=" + rng.choice(["0.5,0.7", "range(1,3)", "choice(1,2)", "glob(*)", "interval(0,1)",
                                       "shuffle(a,b)", "sort(3,1)", "1,", ",", "range(0,10000000)"])
    value = _value(rng, key)
    prefix = rng.choices(["", "+", "++", "~"], [10, 1, 2, 1])[0]
    if prefix == "~" and rng.random() < 0.5:
        return f"~{key}"
    return f"{prefix}{key}={value}"


def cases(n: int, seed: int) -> list[list[str]]:
    """Random command lines on top of _base; the known keys drawn are those of _base's planner
    (sig): a key of another planner is refused like an unknown one, and the planner= group
    choices already exercise those."""
    from bapp.model import registry

    rng = random.Random(seed)
    known = [k for k in errors.known_keys() if not k.startswith("planner.")]
    known += [f"planner.{k}" for k in registry.planner_spec("sig").keys]
    return [[_override(rng, known) for _ in range(rng.choice([1, 1, 2, 3]))] for _ in range(n)]


def _base(results_dir: Path) -> list[str]:
    return ["+experiment=smoke", "trials=1", "rounds=1", "workers=1", f"results_dir={results_dir}",
            "runner.progress=false"]


def _write_inputs(d: Path) -> None:
    """The map files a case may name (relative to the working directory)."""
    (d / "map.csv").write_text("\n".join(",".join("0" for _ in range(6)) for _ in range(6)) + "\n")
    np.save(d / "map.npy", np.zeros((6, 6), dtype=np.int8))
    (d / "bad.csv").write_text("0,1\n2,x\n")


# ---------------------------------------------------------------------- checks
ERROR_WORDS = ("must", "allowed", "unknown", "need", "cannot", "no such", "too large", "not ", "set both")


def check_refusal(line: str, argv: list[str]) -> str | None:
    """Problem with a refusal line, or None when it is one clear line."""
    if not line or "\n" in line:
        return f"not one line: {line!r}"
    if "Traceback" in line or len(line) > 600:
        return f"not a clear line: {line!r}"
    if not any(w in line for w in ERROR_WORDS):
        return f"does not say what is wrong or allowed: {line!r}"
    return None


def check_results_dir(d: Path) -> str | None:
    """Problem with what a case left under its results_dir, or None."""
    if not d.is_dir():
        return None
    for f in results.part_files(d):
        _, problem = results.check_part(f)
        if problem:
            return f"{f}: {problem}"
    tmp = [p for p in d.rglob("*.tmp")]
    if tmp:
        return f"temporary files left: {tmp}"
    return None


def check_run(code: int, err: str, d: Path) -> str | None:
    lines = [x for x in err.strip().splitlines() if x.strip()]
    if "Traceback" in err:
        return f"traceback (exit {code}): {err[-800:]}"
    if code == 2:
        errors = [x for x in lines if x.startswith("bapp-run: error:")]
        if len(errors) != 1:
            return f"exit 2 without exactly one error line: {lines}"
    elif code in (0, 1):
        odd = [x for x in lines if not x.startswith("bapp-run:")]
        if odd:
            return f"stray stderr lines (exit {code}): {odd[:3]}"
    else:
        return f"exit code {code}: {lines[-3:]}"
    problem = check_results_dir(d)
    if problem:
        return problem
    if code == 0:
        df = results.load(d, strict=True)
        if df.empty:
            return "exit 0 but no rows"
        for col in ("entropy", "brier"):
            if not np.isfinite(df[col].to_numpy(dtype=float)).all():
                return f"non-finite {col}: {df[col].tolist()}"
        # >= 0, not <= 1: with a prior other than 0.5 a failure can raise the map entropy
        if (df["entropy"] < 0).any() or not df["brier"].between(0, 1).all():
            return f"entropy < 0 or brier outside [0, 1]: {df[['entropy', 'brier']].values.tolist()}"
    return None


class _Alarm(Exception):
    pass


@contextlib.contextmanager
def _alarm(seconds: int):
    def fire(signum, frame):
        raise _Alarm(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def run_in_process(argv: list[str], timeout: int = 60) -> tuple[int, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out), _alarm(timeout), \
            warnings.catch_warnings():
        warnings.simplefilter("error", results.ForeignFileWarning)
        code = cli.main(argv)
    return code, err.getvalue()


# ---------------------------------------------------------------------- the tests
def fuzz(tmp_path: Path, monkeypatch, n: int, seed: int, run_accepted: int) -> dict:
    monkeypatch.chdir(tmp_path)
    _write_inputs(tmp_path)
    failures, stats = [], {"cases": 0, "refused": 0, "accepted": 0, "ran": 0}
    for i, extra in enumerate(cases(n, seed)):
        d = tmp_path / f"r{i}"
        argv = [*_base(d), *extra]
        stats["cases"] += 1
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err), _alarm(30):
                problem_line = _preflight(argv)
        except BaseException as exc:  # noqa: BLE001 - any escape is a finding
            failures.append((i, argv, f"preflight raised {type(exc).__name__}: {exc}"))
            continue
        notes = [x for x in err.getvalue().splitlines() if x.strip()]
        if any(not x.startswith("bapp-run: note:") for x in notes):
            failures.append((i, argv, f"preflight printed {notes}"))
        if problem_line is not None:
            stats["refused"] += 1
            problem = check_refusal(problem_line, argv)
            if problem:
                failures.append((i, argv, problem))
            elif any(results.part_files(p) for p in {d, Path(_last_value(argv, "results_dir", str(d)))}
                     if p.is_dir()):
                failures.append((i, argv, "a refused case wrote results"))
            continue
        stats["accepted"] += 1
        if stats["ran"] >= run_accepted:
            continue
        stats["ran"] += 1
        try:
            code, text = run_in_process(argv)
        except BaseException as exc:  # noqa: BLE001
            failures.append((i, argv, f"main raised {type(exc).__name__}: {exc}"))
            continue
        problem = check_run(code, text, Path(_last_value(argv, "results_dir", str(d))))
        if problem:
            failures.append((i, argv, problem))
    assert not failures, f"{len(failures)} of {n} cases failed:\n" + "\n".join(
        f"case {i}: {' '.join(a)}\n    {p}" for i, a, p in failures[:15])
    return stats


def _last_value(argv: list[str], key: str, default: str) -> str:
    value = default
    for a in argv:
        k, _, v = a.partition("=")
        if k.lstrip("+") == key and v.strip("'\" "):
            value = v.strip("'\"")
    return value


@pytest.mark.slow  # 15-50 s: make test's 5-minute budget; CI runs it (make test-cluster / test-slow)
def test_fuzz_300_command_lines_in_process(tmp_path, monkeypatch):
    stats = fuzz(tmp_path, monkeypatch, n=300, seed=20261213, run_accepted=3)
    # the grammar really exercises both outcomes
    assert stats["refused"] >= 100 and stats["accepted"] >= 15, stats


@pytest.mark.slow
def test_fuzz_500_more_command_lines_running_every_accepted_one(tmp_path, monkeypatch):
    stats = fuzz(tmp_path, monkeypatch, n=500, seed=7, run_accepted=10**6)
    assert stats["ran"] == stats["accepted"] >= 25, stats


@pytest.mark.slow
def test_fuzz_20_command_lines_in_real_processes(tmp_path):
    _write_inputs(tmp_path)
    rng = random.Random(99)
    chosen = rng.sample(cases(300, seed=11), 20)
    failures = []
    for i, extra in enumerate(chosen):
        d = tmp_path / f"r{i}"
        argv = [*_base(d), *extra]
        try:
            p = subprocess.run([BAPP_RUN, *argv], cwd=tmp_path, env=subprocess_env(), capture_output=True,
                               text=True, timeout=120)
        except subprocess.TimeoutExpired:
            failures.append((i, argv, "hang (no exit within 120 s)"))
            continue
        lines = [x for x in p.stderr.splitlines() if x.strip() and not x.startswith("bapp-run: note:")]
        problem = check_run(p.returncode, "\n".join(lines), Path(_last_value(argv, "results_dir", str(d))))
        if problem is None and p.returncode == 2:
            problem = check_refusal(lines[0].removeprefix("bapp-run: error: "), argv)
        if problem:
            failures.append((i, argv, problem))
    assert not failures, "\n".join(f"case {i}: {' '.join(a)}\n    {p}" for i, a, p in failures)


EDGE = [
    ["lethality=1", "robots.explorer_malfunction=0"],
    ["planner=tid", "planner.alphas=[0.05,5,1e308]", "belief.prior=1e-9", "planner.objective=be_literal"],
    pytest.param(["lethality=0", "robots.explorer_malfunction=0.99"], marks=pytest.mark.slow),
    pytest.param(["planner.alpha_min=1e-6", "planner.alpha_max=1e6", "planner.alpha_floor=1e-6"],
                 marks=pytest.mark.slow),
    pytest.param(["grid.rows=1", "grid.cols=2", "path_length=5", "planner=std_itp"], marks=pytest.mark.slow),
]


@pytest.mark.parametrize("extra", EDGE)
def test_edge_values_through_the_command_line_write_finite_numbers(tmp_path, monkeypatch, extra):
    """lethality 0 and 1, no malfunction, prior near 0, extreme alphas, a 1x2 grid: finite rows."""
    monkeypatch.chdir(tmp_path)
    code, err = run_in_process([*_base(tmp_path / "e"), "rounds=4", *extra])
    assert code == 0, err
    assert check_run(code, err, tmp_path / "e") is None, (extra, check_run(code, err, tmp_path / "e"))
    df = results.load(tmp_path / "e")
    assert math.isfinite(df["entropy"].iloc[-1]) and np.isfinite(df["gain"]).all()


@pytest.mark.parametrize("sweep, refused", [
    ("seed=range(0,10000000)", "this sweep has 40,000,000 jobs"),  # x 4 planners of the smoke preset
    ("lethality=range(0,1,0.000001)", "this sweep has 4,000,000 jobs"),
    pytest.param("seed=range(0,60)", None, marks=pytest.mark.slow),  # 240 jobs, every one composed and checked
])
def test_a_huge_sweep_is_refused_or_checked_within_seconds(tmp_path, sweep, refused):
    import time

    t0 = time.monotonic()
    err = io.StringIO()
    with contextlib.redirect_stderr(err), _alarm(60):
        line = _preflight(["-m", *_base(tmp_path / "r"), sweep])
    assert time.monotonic() - t0 < 15
    if refused:
        assert line is not None and refused in line and "allowed: at most 100,000" in line
    else:
        assert line is None, line
