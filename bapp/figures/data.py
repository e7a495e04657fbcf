"""Reading result rows for the figures: loading, cell selection, per-trial curves, runner calls.

The figures draw only from the Parquet rows written by the runner (one row per robot
deployment, docs/model.md §9), never from the simulation's objects; when a cell is missing they ask the runner
for it (:func:`run_experiment`: the runner in this process under Hydra's basic launcher, else
``bapp-run -m experiment=...``), which only computes the trials that are not on disk yet.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

import numpy as np
import pandas as pd


class MissingDataError(LookupError):
    """A figure needs an experiment cell (or a column) that the results do not hold."""


def load(results_dir, cache: dict | None = None, **filters) -> pd.DataFrame:
    """All result rows under ``results_dir`` (``bapp.results.load``; filters column=value(s);
    ``cache``: the part files already read, see there)."""
    import warnings

    from bapp.results import MixedConfigWarning
    from bapp.results import load as _load  # the runner's reader: schema, dtypes, de-duplication

    path = Path(results_dir)
    if not path.exists():
        raise MissingDataError(f"results_dir={str(path)!r} does not exist; run the experiments first")
    with warnings.catch_warnings():
        # the figures tell cells apart by config columns too (attach_config), and select_cell
        # names a cell that several configurations share: the reader's warning is not for them
        warnings.simplefilter("ignore", MixedConfigWarning)
        return _load(path, cache=cache, **filters)


def require_columns(df: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise MissingDataError(
            f"{what}: the results lack column(s) {', '.join(missing)}; "
            f"present: {', '.join(map(str, df.columns))}"
        )


def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


def _describe(values: dict) -> str:
    return ", ".join(f"{k}={_plain(v)!r}" for k, v in values.items())


def _match(series: pd.Series, value) -> pd.Series:
    if isinstance(value, float) or (pd.api.types.is_float_dtype(series) and not isinstance(value, str)):
        return np.isclose(series.astype(float), float(value), rtol=0, atol=1e-9)
    return series == value


def select_cell(df: pd.DataFrame, what: str, **values) -> pd.DataFrame:
    """Rows of the one experiment cell with these column values; a clear error if absent.

    ``what`` names the figure asking. If the values match rows of several config hashes,
    the cell is ambiguous and that is an error too (name the differing hashes).
    """
    require_columns(df, list(values) + ["config_hash"], what)
    mask = pd.Series(True, index=df.index)
    for key, value in values.items():
        mask &= _match(df[key], value)
    cell = df[mask]
    if cell.empty:
        raise MissingDataError(f"{what}: no results for the cell {_describe(values)}; "
                               f"the rows read hold {holding(df, list(values))}")
    hashes = sorted(pd.unique(cell["config_hash"]).tolist())
    if len(hashes) > 1:
        raise MissingDataError(
            f"{what}: the cell {_describe(values)} matches {len(hashes)} configurations "
            f"({', '.join(map(str, hashes))}); add a column value to tell them apart"
        )
    return cell


def holding(df: pd.DataFrame, keys: Sequence[str]) -> str:
    """What rows ``df`` holds, in the terms of ``keys``: ``2 configurations, experiment fig3
    (planner greedy, tid; lethality 0.7)``, or ``no rows``."""
    if df.empty:
        return "no rows"
    n = df["config_hash"].nunique() if "config_hash" in df.columns else None
    keys = [k for k in keys if k in df.columns]
    head = [k for k in keys if k == "experiment"]
    rest = [k for k in keys if k != "experiment"]
    groups = df.groupby(head[0], sort=True) if head else [(None, df)]
    parts = []
    for name, rows in groups:
        vals = "; ".join(f"{k} {', '.join(sorted(map(str, pd.unique(rows[k]))))}" for k in rest)
        parts.append((f"experiment {name}" if head else "") + (f" ({vals})" if head and vals else vals))
    return (f"{n} configuration{'s' if n != 1 else ''}: " if n is not None else "") + "; ".join(parts)


def folder_summary(results_dir) -> str:
    """What a results folder holds, from its manifest index (nothing is read but that):
    ``12 configurations: experiment fig3 (planner greedy, tid; lethality 0.7, 0.9)``."""
    from bapp.run.store import read_manifest

    try:
        index = read_manifest(results_dir)
    except (OSError, ValueError):
        return "no readable manifest index"
    rows = [{k: v.get(k) for k in ("experiment", "planner", "lethality")} | {"config_hash": h}
            for h, v in index.items() if isinstance(v, dict)]
    return holding(pd.DataFrame(rows), ["experiment", "planner", "lethality"]) if rows else "no configurations"


#: config keys that do not tell experiment cells apart: where results go and how a run runs
RUN_ONLY_KEYS = ("planner", "results_dir", "trials", "workers", "runner", "results", "tune")


def companions(results_dir, jobs: dict, registered=None) -> tuple[dict, list[str]]:
    """The configurations stored under ``results_dir`` that belong beside the expected ``jobs``
    (config hash -> job info with ``planner`` and ``trials``, :func:`bapp.run.sweep.expected_hashes`):
    those of another registered planner whose config equals an expected one's in every key
    but the planner and the run keys (:data:`RUN_ONLY_KEYS`), such as a plug-in planner run with
    ``bapp-run -m experiment=fig3 planner=...,greedy``. Returns ({hash: job info of the cell
    it joins, with its own planner}, notes); a planner with several such configurations in one
    cell is left out, with a note naming them.
    """
    from bapp.model.registry import look
    from bapp.results import iter_configs

    registered = registered or (lambda name: look(name) is not None)

    def cell_key(config: dict) -> str:
        import json

        return json.dumps({k: v for k, v in config.items() if k not in RUN_ONLY_KEYS}, sort_keys=True, default=str)

    stored = {h: m.get("config", {}) for h, m in iter_configs(results_dir)}
    cells: dict[str, tuple[str, dict, set]] = {}
    for h, job in jobs.items():
        if h in stored:
            key = cell_key(stored[h])
            _, _, planners = cells.setdefault(key, (h, job, set()))
            planners.add(job["planner"])
    found: dict[tuple[str, str], list[str]] = {}
    for h, config in stored.items():
        if h in jobs or not isinstance(config.get("planner"), dict):
            continue
        name = str(config["planner"].get("name"))
        key = cell_key(config)
        if key in cells and name not in cells[key][2] and registered(name):
            found.setdefault((key, name), []).append(h)
    out, notes = {}, []
    for (key, name), hashes in sorted(found.items()):
        first, job, _ = cells[key]
        if len(hashes) > 1:
            notes.append(f"planner {name}: {len(hashes)} configurations ({', '.join(sorted(hashes))}) in the cell of "
                         f"{job['experiment']} lethality={job['lethality']:g} ({first}); left out, since a cell "
                         "holds one per planner (--all-rows reads them all)")
            continue
        out[hashes[0]] = {**job, "planner": name}
    return out, notes


ROUND_COLUMNS = ("trial", "round", "entropy", "robots_lost")


def per_round(cell: pd.DataFrame, what: str, columns: Sequence[str] = ROUND_COLUMNS[2:]) -> pd.DataFrame:
    """One row per (trial, round): ``columns`` (round-level values such as entropy and
    robots_lost, the same on every robot's row) after that round's updates."""
    require_columns(cell, ["trial", "round", *columns], what)
    g = cell.groupby(["trial", "round"], sort=True)
    out = g.agg(**{c: (c, "first") for c in columns})
    return out.reset_index()


def curve_matrix(cell: pd.DataFrame, column: str, what: str, start: float | None) -> tuple[np.ndarray, np.ndarray, list]:
    """(x, M, trials): M[i, j] = ``column`` (a round-level value) of trial i after round x[j].

    ``start`` (1.0 for entropy, 0 for robots lost) is prepended at round 0, since the initial
    state gets no row. Rounds a trial does not have are NaN.
    """
    rounds = per_round(cell, what, (column,))
    wide = rounds.pivot(index="trial", columns="round", values=column).sort_index()
    x = wide.columns.to_numpy(dtype=float)
    m = wide.to_numpy(dtype=float)
    if start is not None:
        x = np.concatenate([[0.0], x])
        m = np.concatenate([np.full((m.shape[0], 1), float(start)), m], axis=1)
    return x, m, wide.index.tolist()


def per_trial(cell: pd.DataFrame, what: str) -> pd.DataFrame:
    """Per-trial summaries used by the report.

    Columns: ``trial``, ``final_entropy`` (after the last round), ``auc_entropy`` (mean
    normalised entropy over rounds 0..R, the initial 1.0 included: lower = faster),
    ``rounds_to_half`` (first round where entropy <= 0.5, interpolated; NaN if never),
    ``robots_lost`` (cumulative after the last round), ``rounds`` (rounds on disk).
    """
    from bapp.figures.stats import first_crossing

    x, m, trials = curve_matrix(cell, "entropy", what, start=1.0)
    _, lost, _ = curve_matrix(cell, "robots_lost", what, start=0.0)
    rows = []
    for i, t in enumerate(trials):
        ok = np.isfinite(m[i])
        xi, yi = x[ok], m[i][ok]
        li = lost[i][np.isfinite(lost[i])]
        rows.append(
            {
                "trial": int(t),
                "final_entropy": float(yi[-1]),
                "auc_entropy": float(yi.mean()),
                "rounds_to_half": first_crossing(xi, yi, 0.5),
                "robots_lost": float(li[-1]),
                "rounds": int(ok.sum() - 1),
            }
        )
    return pd.DataFrame(rows)


def cell_config(cell: pd.DataFrame, keys: Sequence[str]) -> dict:
    """The config hash and the values of ``keys`` (those present) of one cell."""
    out = {"config_hash": str(cell["config_hash"].iloc[0])}
    for k in keys:
        if k in cell.columns:
            v = cell[k].iloc[0]
            out[k] = v.item() if hasattr(v, "item") else v
    out["trials"] = int(cell["trial"].nunique()) if "trial" in cell.columns else 0
    return out


# ------------------------------------------------------------------ producing data
class RunnerFailed(RuntimeError):
    """The runner exited non-zero on a preset (it has printed its own one-line error)."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


#: seconds an interrupted bapp-run gets to write its finished trials before it is killed
RUNNER_GRACE = 120.0


def run_runner(cmd: list, quiet: bool = True) -> subprocess.CompletedProcess:
    """Run bapp-run and wait for it, also when this process is interrupted.

    subprocess.run kills its child 0.25 s after a Ctrl-C; bapp-run needs longer to write the
    trials it has finished, so an interrupt is passed on to it (a signal to the process group
    has already reached it; bapp-run takes a repeated one in its stride) and its exit awaited
    (at most :data:`RUNNER_GRACE` seconds)."""
    from bapp.run import interrupts

    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL if quiet else None)
    try:
        return subprocess.CompletedProcess(cmd, proc.wait())
    except KeyboardInterrupt as exc:
        interrupts.stay_deaf()  # a second Ctrl-C must not cut the wait short
        with contextlib.suppress(OSError):
            proc.send_signal(int(getattr(exc, "signum", signal.SIGINT)))
        try:
            proc.wait(timeout=RUNNER_GRACE)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise


def runs_here(sweep) -> bool:
    """Can the jobs of ``sweep`` (a :class:`bapp.run.sweep.Sweep`) run in this process, as Hydra's
    basic launcher would run them? Not with another launcher (SLURM, Ray, joblib), not for a
    tuning sweep (its sweeper reads each job's objective), not for a hazard map read from a
    file (bapp-run reads it again when the job starts), and not when ``BAPP_SUBPROCESS=1``
    asks for ``bapp-run -m`` (the tests compare both paths)."""
    from bapp.run import launchers

    if os.environ.get("BAPP_SUBPROCESS") or not launchers.in_process(sweep.launcher):
        return False
    return not any(j.tune.objective or j.mission.world.hazard == "file" for j in sweep.jobs)


def run_jobs(jobs, trials: Optional[int] = None, error_log=None, log: Callable = print,
             show: bool = False) -> int:
    """Trials 0..n-1 of each job (n = ``trials``, or the job's own ``trials``) through
    :func:`bapp.run.runner.run` in this process; an exit code as bapp-run gives it (0 done, 1 some
    trials failed, 2 the results cannot be written).

    One pool of worker processes is kept across the jobs (``keep_pool``; the caller calls
    :func:`bapp.run.runner.shutdown_pool` when done). Through ``bapp-run -m`` each job costs about
    0.8 s of composing and Hydra's job set-up while the workers wait; the trials, their seeds
    and the files are the same either way. ``show`` prints each job's summary as bapp-run
    does. A Ctrl-C propagates once the runner has written the trials it finished."""
    from bapp.run import runner
    from bapp.model.config import ConfigError

    failed = 0
    for j in jobs:
        m = j.mission
        n = j.trials if trials is None else trials
        try:
            report = runner.run(m, trials=n, seed=j.seed, workers=j.workers, results_dir=j.results_dir,
                                options=j.options, results_options=j.results_options, hazard_map=j.hazard_map,
                                resolved_config=dict(j.resolved, trials=n), error_log=error_log, keep_pool=True)
        except ConfigError as exc:  # every job was checked before the first ran: the disk changed since
            log(f"error: {exc}")
            return 2
        except OSError as exc:
            log(f"error: results_dir={str(j.results_dir)!r}: cannot write results ({type(exc).__name__}: {exc}); "
                "the trials written so far are kept")
            return 2
        if show:
            from bapp.results import format_reports

            print(format_reports([report]), flush=True)
        if report.failed:
            failed += 1
            log(f"{len(report.failed)} of {n} trials of config {report.config_hash} (planner={m.planner.name} "
                f"lethality={m.lethality}) failed" + (f"; tracebacks in {error_log}" if error_log else ""))
    if failed:
        log(f"the trials of {failed} configuration(s) failed; finished trials are kept; run the same command again")
        return 1
    return 0


def run_experiment(experiment: str, results_dir, overrides: Sequence[str] = (), *, quiet: bool = False,
                   error_log=None) -> None:
    """Ask the runner for the experiment preset (resumable: only missing trials are computed).

    Under Hydra's basic launcher the jobs run in this process (:func:`run_jobs`), else through
    ``bapp-run -m``. Raises :class:`RunnerFailed` with the exit code when trials are missing
    after it; a Ctrl-C propagates once the finished trials are written."""
    argv = ["-m", f"+experiment={experiment}", f"results_dir={Path(results_dir).resolve()}", *overrides]
    print("[bapp-figures] running:", " ".join(argv), file=sys.stderr, flush=True)
    from bapp.run.sweep import Refused, check_storage, compose_jobs

    try:  # the folders are checked only for jobs run here: bapp-run checks them itself
        sweep = compose_jobs(argv, every=True, check_dirs=False)
        here = bool(sweep.jobs) and runs_here(sweep)
        if here:
            check_storage(sweep.jobs)
    except Refused as exc:
        raise RunnerFailed(2, f"experiment={experiment}: {exc}") from None
    t0 = time.perf_counter()
    if here:
        def log(msg):
            print(f"[bapp-figures] {msg}", file=sys.stderr, flush=True)

        code = run_jobs(sweep.jobs, error_log=error_log, log=log, show=not quiet)
    else:
        code = run_runner([sys.executable, "-m", "bapp.cli", *argv], quiet=quiet).returncode
    if code != 0:
        raise RunnerFailed(code, f"the runner failed (exit {code}) on: {' '.join(argv)}")
    # each preset's wall time, so that a slow `make figures` says which preset it spent it on
    print(f"[bapp-figures] experiment={experiment}: trials done in {time.perf_counter() - t0:.1f} s",
          file=sys.stderr, flush=True)


# ------------------------------------------------------------------ config columns
#: result column -> dotted mission-config key. When a column is absent from the rows (the
#: mission writes only some config keys), it is filled from each config hash's manifest.
CONFIG_COLUMNS = {
    "density": "world.density",
    "explorer_malfunction": "robots.explorer_malfunction",
    "hifi_pool": "team.hifi_pool",
    "alpha_schedule": "planner.alpha_schedule",
    "alphas": "planner.alphas",
    "trigger": "planner.trigger",
    "budget_energy": "budget.energy",
    "team_relocate": "team.relocate",
    "hifi_reusable": "team.hifi_reusable",
    "belief_model": "belief.model",
    "failure_model": "world.failure_model",
    "prior": "belief.prior",
    # the constants the tuning studies search (figures.tuned shows the tuned values)
    "alpha_min": "planner.alpha_min",
    "alpha_max": "planner.alpha_max",
    "epsilon": "planner.epsilon",
    "theta_early": "planner.theta_early",
    "eps_max": "planner.eps_max",
    "kappa": "planner.kappa",
    "tau": "planner.tau",
}


def _lookup(tree, dotted: str):
    """Find a dotted key in a manifest, whether the config sits at the top or under a sub-dict."""
    parts = dotted.split(".")
    queue = [tree]
    while queue:
        node = queue.pop(0)
        if not isinstance(node, dict):
            continue
        cur, ok = node, True
        for p in parts:
            if isinstance(cur, dict) and p in cur:
                cur = cur[p]
            else:
                ok = False
                break
        if ok:
            return True, cur
        queue.extend(v for v in node.values() if isinstance(v, dict))
    return False, None


def alphas_label(value) -> str:
    """A short label of an alpha sweep for a results column (lists cannot be grouped on)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return ",".join(f"{float(a):g}" for a in value)
    return str(value)


def attach_config(df: pd.DataFrame, results_dir, columns: Sequence[str]) -> pd.DataFrame:
    """Add the requested :data:`CONFIG_COLUMNS` missing from ``df`` from the runner's manifests.

    A hash without a readable manifest gets NaN in those columns (selecting on them then
    names the missing cell).
    """
    need = [c for c in columns if c not in df.columns]
    if not need or df.empty:
        return df
    from bapp.run.store import read_manifest

    values: dict[str, dict] = {c: {} for c in need}
    for h in pd.unique(df["config_hash"]):
        try:
            manifest = read_manifest(results_dir, str(h))
        except (OSError, ValueError):
            continue
        for c in need:
            found, v = _lookup(manifest, CONFIG_COLUMNS[c])
            if found:
                values[c][h] = alphas_label(v) if c == "alphas" else v
    out = df.copy()
    for c in need:
        if values[c]:
            out[c] = out["config_hash"].map(values[c])
    return out
