"""Shared fixtures: fake trial functions for the runner-mechanics tests.

The fakes have the signature and record keys of ``bapp.model.mission.simulate`` and are
deterministic in (cfg, seed, trial) through the same ``SeedSequence(seed, spawn_key=(trial,))``
seeding, but cost nothing (or sleep, or raise), so resume, chunking, worker invariance and
failure reporting can be tested without the real planner. They are importable by spawned
workers and by CLI subprocesses as ``<module>:<name>`` (see ``fake_spec``).
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, settings

# Property tests (hypothesis) run under one explicit profile. "ci", the default of `make test`
# and CI: derandomised (the examples are a fixed function of each test) and without the
# example database, so every run of a commit tries the same inputs and a green run stays
# green. "explore" (`make test-explore`): fresh random examples each run, remembered in the
# database, to look for new failures; each one found becomes an explicit regression test
# (@example or a plain test) so that the "ci" profile keeps checking it.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", derandomize=False, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("BAPP_HYPOTHESIS_PROFILE", "ci"))

TESTS_DIR = Path(__file__).resolve().parent
REPO = TESTS_DIR.parent


def fake_trial(cfg, seed, trial, hazard_map=None):
    """Records shaped like bapp.model.mission.simulate's, values drawn from the trial's own stream."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(trial,)))
    rows, cols = cfg.grid.rows, cfg.grid.cols
    n = cfg.team.explorers
    base = cfg.base_cell
    entropy, lost, out = 1.0, 0, []
    for rnd in range(1, cfg.rounds + 1):
        for robot in range(n):
            failed = bool(rng.random() < 0.3)
            lost += failed
            entropy *= float(rng.uniform(0.9, 1.0))
            cells = rng.integers(0, rows * cols, size=cfg.effective_path_length).tolist()
            out.append({
                "experiment": cfg.experiment, "planner": cfg.planner.name, "lethality": cfg.lethality,
                "rows": rows, "cols": cols, "path_length": cfg.effective_path_length, "n_robots": n,
                "trial": trial, "round": rnd, "robot": robot, "kind": "explorer",
                "alpha": float("nan") if cfg.planner.name == "random" else float(rng.uniform(0.3, 1.5)),
                "hifi_triggered": False, "path_cells": cells, "path_len": len(cells), "failed": failed,
                "entropy": entropy, "robots_lost": lost, "brier": float(rng.uniform(0, 0.25)),
                "seed": seed, "base_row": base[0], "base_col": base[1],
                "malfunction": cfg.robots.explorer_malfunction, "gain": float(rng.uniform(0, 3)),
            })
    if hazard_map is not None:
        out[0]["gain"] = float(np.asarray(hazard_map).sum())
    return out


def fake_trial_slow(cfg, seed, trial, hazard_map=None):
    """fake_trial that takes BAPP_FAKE_SLEEP seconds (default 0.25); with BAPP_FAKE_MARK set to
    a folder, each finished trial leaves a file there (a test can wait for trials done but
    not yet written)."""
    time.sleep(float(os.environ.get("BAPP_FAKE_SLEEP", "0.25")))
    out = fake_trial(cfg, seed, trial, hazard_map)
    mark = os.environ.get("BAPP_FAKE_MARK")
    if mark:
        Path(mark, f"t{trial}").touch()
    return out


def fake_trial_counted(cfg, seed, trial, hazard_map=None):
    """fake_trial_slow that, when done, appends "<planner> <trial>" to the file BAPP_FAKE_COUNT
    (a test counts how often each trial was computed, across processes and SLURM jobs)."""
    out = fake_trial_slow(cfg, seed, trial, hazard_map)
    count = os.environ.get("BAPP_FAKE_COUNT")
    if count:
        with open(count, "a") as fh:
            fh.write(f"{cfg.planner.name} {trial}\n")
    return out


def fake_trial_raising(cfg, seed, trial, hazard_map=None):
    """fake_trial, except that trial 1 raises."""
    if trial == 1:
        raise RuntimeError("boom in trial 1")
    return fake_trial(cfg, seed, trial, hazard_map)


def fake_spec(fn) -> str:
    """The runner.trial_fn string of a fake."""
    return f"{fn.__module__}:{fn.__name__}"


def subprocess_env(**extra) -> dict:
    """Environment for CLI subprocesses: the fakes importable, no Hydra full errors, no TTY."""
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    paths = [str(TESTS_DIR), str(REPO), *[p for p in sys.path if p]]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    env.update(extra)
    return env


def fake_trial_dying(cfg, seed, trial, hazard_map=None):
    """fake_trial, except that the worker process running trial 1 dies (as on a segfault or OOM kill)."""
    if trial == 1:
        os._exit(3)
    return fake_trial(cfg, seed, trial, hazard_map)


def fake_trial_modules(cfg, seed, trial, hazard_map=None):
    """fake_trial, with columns saying whether the process running it has imported Hydra,
    pandas or pyarrow."""
    has = {f"worker_has_{m}": m in sys.modules for m in ("hydra", "pandas", "pyarrow")}
    return [dict(r, **has) for r in fake_trial(cfg, seed, trial, hazard_map)]


import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _signals_as_at_start():
    """Each test starts with Ctrl-C and SIGTERM at Python's defaults: a test that ran bapp's
    exit path in this process (interrupts.stay_deaf) left them ignored, and the in-process
    interrupt tests after it saw no signal at all."""
    import signal

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    for s, h in saved.items():
        signal.signal(s, h if h is not None else signal.SIG_DFL)


def tree_digest(root: Path) -> str:
    """One hash of every file under ``root`` (names and bytes; __pycache__ left out): a test that
    installs a plug-in checks with it that bapp's own tree is left as it was."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode() + p.read_bytes())
    return h.hexdigest()


def _hard_map(rng: np.random.Generator, case: int, n: int):
    """Beliefs and lethalities of n cells that stress the series and its error bounds, by case:
    uniform beliefs; mostly near-certain cells (1e-6, 1e-3, 0.999); beliefs rounded to 0.1
    (equal values); beliefs a few 1e-9 apart. Odd cases draw each cell's lethality, even ones
    give all cells one of 0.3, 0.9 and 0.999."""
    belief = rng.uniform(0, 1, n)
    if case % 4 == 1:
        belief = np.where(rng.random(n) < 0.8, rng.choice([1e-6, 1e-3, 0.999], n), belief)
    if case % 4 == 2:
        belief = np.round(belief, 1)
    if case % 4 == 3:
        belief = 0.5 * (1.0 + 1e-9 * rng.integers(0, 3, n))
    lam = rng.uniform(0.05, 1.0, n) if case % 2 else np.full(n, float(rng.choice([0.3, 0.9, 0.999])))
    return belief, lam


@pytest.fixture
def hard_map():
    """The hard-map generator of the series tests (tests/model/test_incremental.py, test_prune.py)."""
    return _hard_map


def fake_trial_decisive(cfg, seed, trial, hazard_map=None):
    """fake_trial_slow, except that the random planner maps nothing and loses every robot, and the
    others map 70 % of the map at once and lose none: under fig3's claims every comparison with
    the random planner is decided within 20 trials (constant differences, the largest the range
    allows for robots lost), while the other planners' (identical rows) stay open, so a test can
    watch bapp-decide stop two configurations and go on with the other six."""
    out = fake_trial_slow(cfg, seed, trial, hazard_map)
    for i, rec in enumerate(out):
        if cfg.planner.name == "random":
            rec.update(entropy=1.0, failed=True, robots_lost=i + 1)
        else:
            rec.update(entropy=rec["entropy"] * 0.3, failed=False, robots_lost=0)
    return out
