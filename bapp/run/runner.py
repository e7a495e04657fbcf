"""Monte Carlo trials -> worker processes -> Parquet chunks, with resume.

``run()`` takes a validated :class:`bapp.model.config.MissionConfig` and plain run options (no
Hydra here), works out which trials of this config hash are still missing in
``results_dir``, runs them in a process pool, and writes complete trials in chunks from the
parent process only (see :mod:`bapp.run.store`). Workers receive plain dicts and numpy arrays,
never a DictConfig; BLAS/OpenMP/numba threads are pinned to 1 in them. A trial is fully
determined by (config, seed, trial index): the trial function seeds itself from
``SeedSequence(seed, spawn_key=(trial,))``, so the results do not depend on the number of
workers or on the order trials finish.

Rows written by another model version (:data:`bapp.MODEL_VERSION`) are never mixed with new
ones: a resume that finds them refuses (``results.reuse=any`` accepts them).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, TextIO

import numpy as np

from bapp import MODEL_VERSION
from bapp.run import interrupts, io, resources
from bapp.model.config import ConfigError, MissionConfig, hashed_dict
from bapp.run.interrupts import Deferred, sigint_ignored
from bapp.run.provenance import describe, provenance
from bapp.run.schema import REQUIRED

DEFAULT_TRIAL_FN = "bapp.model.mission:simulate"
START_METHODS = ("spawn", "forkserver", "fork")
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
REUSE = ("same", "any")


@dataclass
class RunnerOptions:
    """How trials are executed; none of these changes a result (they are not hashed)."""

    start_method: str = "spawn"  # multiprocessing start method of the pool
    chunk_trials: int = 5  # completed trials per Parquet part file
    chunk_seconds: float = 60.0  # also flush when this long has passed since the last write
    resume: bool = True  # skip trials already stored for this config hash
    progress: bool = True  # tqdm bar on stderr (tqdm hides it when stderr is not a terminal)
    trial_fn: str = DEFAULT_TRIAL_FN  # "module:function" run per trial
    executor: str = "local"  # where trials run: "local" (the process pool) or "ray" (bapp.run.executors)
    ray_address: Optional[str] = None  # executor "ray": None = a local Ray runtime with `workers` CPUs
    threads: Optional[int] = None  # threads planning a trial's robots; None = 1 (see plan_threads)

    def validate(self) -> "RunnerOptions":
        if self.start_method not in START_METHODS:
            raise ConfigError(
                f"runner.start_method={self.start_method!r}: must be one of {', '.join(START_METHODS)}"
            )
        if not _is_int(self.chunk_trials) or self.chunk_trials < 1:
            raise ConfigError(f"runner.chunk_trials={self.chunk_trials!r}: must be an integer >= 1")
        if not isinstance(self.chunk_seconds, (int, float)) or not self.chunk_seconds > 0:
            raise ConfigError(f"runner.chunk_seconds={self.chunk_seconds!r}: must be a number > 0")
        if self.threads is not None and (not _is_int(self.threads) or self.threads < 1):
            raise ConfigError(f"runner.threads={self.threads!r}: must be an integer >= 1, or null for the default (1)")
        if ":" not in self.trial_fn:
            raise ConfigError(f"runner.trial_fn={self.trial_fn!r}: must be 'module:function'")
        from bapp.run.executors import check_executor

        check_executor(self.executor)
        return self


@dataclass
class ResultsOptions:
    """What a run may do with the rows already in ``results_dir``."""

    # same: refuse rows written by another model version (bapp.MODEL_VERSION); any: reuse them
    reuse: str = "same"

    def validate(self) -> "ResultsOptions":
        if self.reuse not in REUSE:
            raise ConfigError(f"results.reuse={self.reuse!r}: must be one of {', '.join(REUSE)}")
        return self


@dataclass
class RunReport:
    config_hash: str
    results_dir: Path
    trials: int  # trials requested
    skipped: int  # already stored, not recomputed
    completed: int  # computed and written by this run
    failed: list[tuple[int, str]] = field(default_factory=list)  # (trial, "Type: message")
    interrupted: bool = False

    @property
    def ok(self) -> bool:
        return not self.failed and not self.interrupted


#: Upper bounds of the run keys: a seed is stored in an int64 column; a million trials is far
#: beyond any experiment and keeps the bookkeeping (one future per trial) in memory.
MAX_SEED = 2**63 - 1
MAX_TRIALS = 1_000_000


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


# ---------------------------------------------------------------------- validation
def validate_run_keys(trials, seed, workers, results_dir) -> None:
    """Check the run keys of docs/model.md §9; raise ConfigError naming key, value, allowed."""
    if not _is_int(trials) or not 1 <= trials <= MAX_TRIALS:
        raise ConfigError(f"trials={trials!r}: must be an integer in [1, {MAX_TRIALS}]")
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:
        raise ConfigError(f"seed={seed!r}: must be an integer in [0, 2**63 - 1] (it is stored as int64)")
    if workers is not None and (not _is_int(workers) or workers < 1):
        raise ConfigError(
            f"workers={workers!r}: must be an integer >= 1, or null for every CPU this process may use "
            f"({default_workers()} here)"
        )
    if not isinstance(results_dir, (str, Path)) or not str(results_dir):
        raise ConfigError(f"results_dir={results_dir!r}: must be a directory path")


def resolve_trial_fn(spec: str) -> Callable[..., list[dict]]:
    """Import ``"module:function"``; raise ConfigError when that fails."""
    module, _, attr = spec.partition(":")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as exc:  # ValueError: an empty module name
        raise ConfigError(
            f"runner.trial_fn={spec!r}: cannot import it ({type(exc).__name__}: {exc}); "
            "allowed: an importable 'module:function'"
        ) from None
    if not callable(fn):
        raise ConfigError(f"runner.trial_fn={spec!r}: is not callable")
    return fn


def check_trial_fn(spec: str) -> None:
    """Raise ConfigError unless ``spec`` can be imported (see :func:`resolve_trial_fn`).

    bapp's own trial function is not imported for this: it is part of this package, and
    importing it loads numba (0.3 s) in a parent that may only hand trials to workers.
    """
    if spec != DEFAULT_TRIAL_FN:
        resolve_trial_fn(spec)


def plan_threads(threads: Optional[int], workers: int, cpus: Optional[int] = None) -> int:
    """Threads planning the robots of a trial next to ``workers`` trial processes: ``threads``,
    or 1 by default; never more than the CPUs allow beside the workers (workers x threads <=
    CPUs). The default is 1 even for a lone trial: on the 2-core reference machine a second
    thread did not shorten a round (docs/performance.md, "Large maps": the plans' kernels are short and the
    Python around them holds the GIL). The bound is checked with the others, before anything
    is written, by :func:`bapp.run.resources.check` (here again for direct callers)."""
    cpus = default_workers() if cpus is None else cpus
    if threads is None:
        return 1
    if workers * threads > cpus:
        raise ConfigError(f"runner.threads={threads} with workers={workers}: {workers * threads} threads "
                          f"exceed the {cpus} CPUs; allowed: workers x runner.threads <= {cpus}")
    return int(threads)


def default_workers() -> int:
    """The number of CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# ---------------------------------------------------------------------- identity
def config_hash(mission: MissionConfig, seed: int, hazard_map: np.ndarray | None = None,
                trial_fn: str = DEFAULT_TRIAL_FN) -> str:
    """16 hex digits identifying what a trial computes: mission config, seed, map, trial fn.

    The trial count, workers, results_dir and the other runner options are left out, so a
    run with more trials extends (resumes) the same dataset. The model version is left out
    too: every part file records it, and :func:`check_stored_versions` refuses to resume
    from rows of another one, with a message saying so (a changed hash would silently start
    a second dataset next to the stale one instead). Mission keys the config does not read
    (:func:`bapp.model.config.unread_keys`, e.g. team.tau_safe without relocation) count as their
    defaults, as a planner's config holds only the keys it reads.
    """
    payload: dict[str, Any] = {"mission": hashed_dict(mission), "seed": int(seed)}
    if hazard_map is not None:
        payload["hazard_map_sha256"] = io.array_digest(hazard_map)
    if trial_fn != DEFAULT_TRIAL_FN:
        payload["trial_fn"] = trial_fn
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------- workers
#: per worker process: job key -> (MissionConfig, hazard map, trial function, extra columns)
_JOBS: dict[str, tuple] = {}


def _init_worker() -> None:
    """Pool initializer: one BLAS/OpenMP/numba thread per worker (the env is also set at spawn),
    and exit when the parent dies (a SIGKILLed run must not leave workers behind)."""
    for name in THREAD_ENV:
        os.environ[name] = "1"
    # Ctrl-C reaches the whole process group; the parent stops the workers itself (terminate),
    # so a worker must not die of it with a traceback, or half-way through a result
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # SLURM's warning signal (USR2, sent to every process of a job step before preemption or the
    # time limit) is the parent's to handle (bapp.run.slurm): by default it would kill the worker
    signal.signal(signal.SIGUSR2, signal.SIG_IGN)
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="bapp-parent-watch", daemon=True).start()


def _job(key: str, payload: tuple) -> tuple:
    if key not in _JOBS:
        mission, hazard_map, trial_fn, extra, threads = payload
        if len(_JOBS) >= 8:  # a long multirun: keep the cache small
            _JOBS.clear()
        _JOBS[key] = (MissionConfig.from_dict(mission), hazard_map, resolve_trial_fn(trial_fn), extra, threads)
    return _JOBS[key]


def _run_one(key: str, payload: tuple, seed: int, trial: int
             ) -> tuple[int, Optional[list[dict]], Optional[str], Optional[str]]:
    """Run one trial (in a worker or in-process): (trial, records, error line, traceback).

    ``payload`` is plain data, (mission dict, hazard map or None, "module:function", extra
    columns, planning threads); ``key`` identifies it, so each worker builds the
    MissionConfig once per job. The trial function gets ``threads=`` only when it is above 1.

    A Ctrl-C or SIGTERM during the trial propagates as an interrupt, never as a failed trial,
    even when it comes back from a compiled kernel wrapped in a SystemError or was caught in
    the trial function (:func:`bapp.run.interrupts.behind`): the trial is recomputed on resume.
    """
    since = interrupts.arrivals()
    try:
        cfg, hazard_map, fn, extra, threads = _job(key, payload)
        kwargs = {} if hazard_map is None else {"hazard_map": hazard_map}
        if threads > 1:
            kwargs["threads"] = threads
        records = fn(cfg, seed, trial, **kwargs)
        records = [dict(r, **extra) for r in records]
        if not records:
            raise ValueError("the trial function returned no records")
        missing = [k for k in REQUIRED if k not in records[0]]
        if missing:
            raise ValueError(f"the trial function's records lack the columns {missing}")
        bad = {int(r["trial"]) for r in records} - {trial}
        if bad:
            raise ValueError(f"records of trial {trial} carry trial numbers {sorted(bad)}")
    except Exception as exc:  # noqa: BLE001 - reported per trial by the parent
        stop = interrupts.behind(exc, since)
        if stop is not None:
            raise stop from None
        return trial, None, f"{type(exc).__name__}: {exc}", traceback.format_exc()
    if interrupts.arrivals() != since:  # an interrupt the trial function swallowed: its rows are suspect
        raise interrupts.interrupt()
    return trial, records, None, None


def _warm(trial_fn: str) -> None:
    """A worker's first task when the pool is started ahead of a run: import the trial
    function, then call ``warm_up()`` of its module if it has one (``bapp.model.mission.warm_up``
    loads the compiled kernels from numba's disk cache). Nothing a trial reads is changed,
    and a failure here is left for the trials themselves to report."""
    with contextlib.suppress(Exception):
        resolve_trial_fn(trial_fn)
        hook = getattr(sys.modules.get(trial_fn.partition(":")[0]), "warm_up", None)
        if callable(hook):
            hook()


def prestart_pool(options: RunnerOptions, workers: Optional[int]) -> None:
    """Start the worker processes now, for a later ``run(..., keep_pool=True)`` with the same
    options and worker count, each warming up as in :func:`_warm`.

    A worker takes about a second to start (spawn, imports, loading compiled kernels); the
    CLI calls this as soon as it knows the first job, so that second overlaps with its own
    start-up (Hydra composing the config) instead of following it. A no-op for one worker
    and for ``executor="ray"``; :func:`shutdown_pool` stops the workers.
    """
    workers = default_workers() if workers is None else workers
    if options.executor != "local" or workers < 2:
        return
    pool = _get_pool(options, workers)
    with _single_threaded_env(), sigint_ignored():  # as in run(): 1 thread, deaf to Ctrl-C
        for _ in range(workers):
            pool.submit(_warm, options.trial_fn)


_POOL: dict[str, Any] = {"key": None, "pool": None}


def _get_pool(options: RunnerOptions, workers: int) -> ProcessPoolExecutor:
    """The executor for (options, size), reused across runs until shut down: the local process
    pool, or for ``executor="ray"`` a :class:`bapp.run.executors.RayExecutor` (same submit/shutdown)."""
    from bapp.run import executors

    key = (options.executor, options.ray_address, options.start_method, workers)
    if _POOL["pool"] is None or _POOL["key"] != key:
        shutdown_pool()
        if options.executor == "ray":
            _POOL["pool"] = executors.RayExecutor(options.ray_address, workers, dict.fromkeys(THREAD_ENV, "1"))
        else:
            executors.restore_start_method(options.start_method)  # inside a joblib (loky) worker
            with _single_threaded_env():
                _POOL["pool"] = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                                    mp_context=multiprocessing.get_context(options.start_method))
        _POOL["key"] = key
    return _POOL["pool"]


def shutdown_pool(wait: bool = True, terminate: bool = False) -> None:
    """Stop the worker processes kept by ``run(..., keep_pool=True)`` (a no-op without any).

    ``terminate``: kill the workers now (SIGTERM) instead of letting them finish the trials
    they are running; an interrupted run uses it, so Ctrl-C stops a long trial at once.
    """
    pool, _POOL["pool"], _POOL["key"] = _POOL["pool"], None, None
    if pool is not None:
        if terminate:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                with contextlib.suppress(Exception):
                    proc.terminate()
        pool.shutdown(wait=wait, cancel_futures=True)


@contextlib.contextmanager
def _single_threaded_env():
    """Children inherit the environment at spawn: pin BLAS/OpenMP/numba threads to 1 there."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update({k: "1" for k in THREAD_ENV})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# ---------------------------------------------------------------------- writing
class ChunkWriter:
    """Collects finished trials and writes them, a chunk of complete trials per part file.

    :meth:`accept` takes one trial's outcome (records, or an error line for a failed trial,
    which is reported on ``err`` and its traceback appended to ``error_log``); a chunk is
    written once ``chunk_trials`` trials wait or ``chunk_seconds`` passed since the last
    write (:meth:`tick` checks the clock while no trial finishes). :meth:`close` writes what
    is left and updates the manifest. A chunk write and its bookkeeping are never cut in
    half by Ctrl-C: the signal waits until they are done.
    """

    def __init__(self, root: Path, chash: str, metadata: dict, index_entry: dict, trials: int,
                 options: RunnerOptions, report: RunReport, err: TextIO, error_log: str | Path | None,
                 what: str):
        self.root, self.chash, self.metadata, self.index_entry = root, chash, metadata, index_entry
        self.trials, self.options, self.report = trials, options, report
        self.err, self.error_log, self.what = err, error_log, what
        self.buffer: dict[int, list[dict]] = {}
        self.last_flush = time.monotonic()

    def manifest(self) -> None:
        from bapp.run import store

        store.write_manifest(self.root, self.chash,
                               {**self.metadata, "trials_requested": self.trials, "updated": _now()},
                               self.index_entry)

    def accept(self, trial: int, records: Optional[list[dict]], line: Optional[str], tb: Optional[str]) -> None:
        if records is None:
            self.report.failed.append((trial, line))
            print(f"bapp-run: trial {trial} of config {self.chash} ({self.what}) failed: {line}",
                  file=self.err, flush=True)
            if self.error_log is not None and tb:
                with contextlib.suppress(OSError), open(self.error_log, "a") as fh:
                    fh.write(f"--- trial {trial} of config {self.chash}\n{tb}\n")
            return
        self.buffer[trial] = records
        if len(self.buffer) >= self.options.chunk_trials:
            self.flush()
        else:
            self.tick()

    def tick(self) -> None:
        if self.buffer and time.monotonic() - self.last_flush >= self.options.chunk_seconds:
            self.flush()

    def flush(self) -> None:
        from bapp.run import store

        if self.buffer:
            rows = [r for t in sorted(self.buffer) for r in self.buffer[t]]
            with Deferred():
                store.write_chunk(self.root, self.chash, rows, self.metadata)
                self.report.completed += len(self.buffer)
                self.buffer.clear()
        self.last_flush = time.monotonic()

    def close(self) -> None:
        from bapp.run import store

        with Deferred():  # the finished trials are written even if Ctrl-C is pressed again
            self.flush()
            self.index_entry["trials_done"] = len(store.done_trials(self.root, self.chash))
            with contextlib.suppress(OSError):
                self.manifest()


def check_stored_versions(results_dir: Path, chash: str, reuse: str = "same") -> None:
    """Refuse (ConfigError, one line) to add rows to a config whose stored rows were written
    by another model version, unless ``reuse == "any"``."""
    if reuse == "any" or not (Path(results_dir) / chash).is_dir():
        return
    from bapp.run import store  # pyarrow: only when there are rows to read

    for meta in store.stored_provenance(results_dir, chash):
        if meta.get("model_version") != MODEL_VERSION:
            raise ConfigError(
                f"results_dir={str(results_dir)!r}: config {chash} already holds rows of {describe(meta)}, "
                f"and this is model version {MODEL_VERSION}; allowed: a new results_dir, "
                "or results.reuse=any to accept the old rows"
            )


# ---------------------------------------------------------------------- running
def _trial_outcomes(todo: list[int], key: str, payload: tuple, seed: int, workers: int,
                    options: RunnerOptions, pending: Optional[dict] = None) -> Iterator[Optional[tuple]]:
    """Yield ``(trial, records, error line, traceback)`` for each trial of ``todo`` as it
    finishes, in this process or in the worker pool; ``None`` when ``chunk_seconds`` pass
    with no trial finishing (so the caller can write what waits). ``pending`` (a dict the
    caller holds) receives the futures not yielded yet: after an interrupt the caller keeps
    those already done (:func:`_harvest`)."""
    if options.executor == "local" and (workers == 1 or len(todo) == 1):
        for t in todo:
            yield _run_one(key, payload, seed, t)
        _JOBS.pop(key, None)
        return
    pool = _get_pool(options, workers)
    # workers are spawned lazily, on submit: with 1 thread each, and deaf to Ctrl-C from birth
    # (the parent handles it and terminates them)
    pending = {} if pending is None else pending
    with _single_threaded_env(), sigint_ignored():
        pending.update({pool.submit(_run_one, key, payload, seed, t): t for t in todo})
    # the parent needs pandas (pyarrow imports it at the first chunk write, the summary reads
    # with it): 0.4 s, best spent while the workers are busy with their first trials
    import pandas  # noqa: F401
    while pending:
        finished, _ = wait(pending, timeout=options.chunk_seconds, return_when=FIRST_COMPLETED)
        if not finished:
            yield None
        broken = False
        for fut in finished:
            t = pending.pop(fut)
            try:
                yield fut.result()
            except BrokenProcessPool as exc:
                broken = True
                yield t, None, f"worker process died ({exc})", None
            except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be unpickled
                yield t, None, f"{type(exc).__name__}: {exc}", None
        if broken:
            shutdown_pool(wait=False)


def run(
    mission: MissionConfig,
    *,
    trials: int,
    seed: int,
    results_dir: str | Path,
    workers: Optional[int] = None,
    options: RunnerOptions | None = None,
    results_options: ResultsOptions | None = None,
    hazard_map: np.ndarray | None = None,
    resolved_config: dict | None = None,
    error_log: str | Path | None = None,
    err: TextIO | None = None,
    keep_pool: bool = False,
) -> RunReport:
    """Run trials ``0 .. trials-1`` of ``mission`` that ``results_dir`` does not hold yet.

    Parameters
    ----------
    mission : the validated mission config (re-validated here).
    trials, seed, workers, results_dir : the docs/model.md §9 run keys (``workers=None``: every
        CPU this process may use; ``1`` runs in this process).
    options : executor, chunking, resume and progress options.
    results_options : whether rows of another model version may be reused.
    hazard_map : the 0/1 ground truth for ``world.hazard == "file"`` (rows x cols).
    resolved_config : the full resolved app config, stored in the manifest and file metadata.
    error_log : a file to append the tracebacks of failed trials to.
    err : where failures are reported, one line each (default ``sys.stderr``).
    keep_pool : keep the worker processes for the next ``run`` with the same start method
        and worker count (a multirun saves the spawn and import time of every job); call
        :func:`shutdown_pool` when done.

    Returns a :class:`RunReport`; never raises for a failing trial (see ``report.failed``).
    Raises ConfigError for a bad value or stored rows of another model version. A
    KeyboardInterrupt writes the trials already finished, then propagates.
    """
    from bapp.run import store  # here, not at the top: workers import this module and never write

    options = (options or RunnerOptions()).validate()
    reuse = (results_options or ResultsOptions()).validate().reuse
    mission.validate()
    validate_run_keys(trials, seed, workers, results_dir)
    if mission.world.hazard == "file" and hazard_map is None:
        raise ConfigError("world.hazard=file: the runner needs the loaded hazard map (bapp.run.io.load_hazard_map)")
    # every refusal before the first file is written (results_dir, manifest, lock)
    resources.check(mission, trials, workers, options.executor, options.threads)
    check_trial_fn(options.trial_fn)  # fail before any work when it cannot be imported
    chash = config_hash(mission, seed, hazard_map, options.trial_fn)
    check_stored_versions(Path(results_dir).expanduser(), chash, reuse)
    root = io.check_writable(results_dir)
    workers = default_workers() if workers is None else workers

    made_by = provenance()
    mission_dict = mission.to_dict()
    metadata = {"config_hash": chash, **made_by, "seed": seed, "mission": mission_dict,
                "config": resolved_config if resolved_config is not None else mission_dict}
    if hazard_map is not None:
        metadata["hazard_map_sha256"] = io.array_digest(hazard_map)
    index_entry = {"experiment": mission.experiment, "planner": mission.planner.name,
                   "lethality": mission.lethality, "trials_requested": trials, **made_by}
    what = f"experiment={mission.experiment} planner={mission.planner.name} lethality={mission.lethality}"
    report = RunReport(chash, root, trials, skipped=0, completed=0)
    writer = ChunkWriter(root, chash, metadata, index_entry, trials, options, report,
                         err if err is not None else sys.stderr, error_log, what)
    writer.manifest()

    store.remove_stale_temporaries(root, chash)
    done = store.done_trials(root, chash) if options.resume else set()
    todo = [t for t in range(trials) if t not in done]
    report.skipped = trials - len(todo)
    if not todo:
        return report

    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), desc=f"{mission.experiment}/{mission.planner.name} {chash[:8]}",
               unit="trial", disable=None if options.progress else True, file=sys.stderr, dynamic_ncols=True)
    payload = (mission_dict, hazard_map, options.trial_fn,
               {"config_hash": chash, "bapp_version": made_by["bapp_version"], "model_version": MODEL_VERSION},
               plan_threads(options.threads, min(workers, trials)))
    pending: dict[Future, int] = {}
    try:
        for outcome in _trial_outcomes(todo, f"{chash}-{os.getpid()}-{time.monotonic_ns()}", payload,
                                       seed, workers, options, pending):
            if outcome is None:
                writer.tick()
                continue
            writer.accept(*outcome)
            bar.update(1)
        if not keep_pool:
            shutdown_pool(terminate=True)  # every result is in: idle workers need no clean exit
    except BaseException as exc:
        # interrupted (or a write failed): stop the running trials now, they are recomputed on
        # resume; the finished ones are written below, and a second Ctrl-C waits for that
        with Deferred():
            try:
                _harvest(pending, writer)  # may fail like the write that brought us here
            finally:
                shutdown_pool(wait=False, terminate=True)
        report.interrupted = isinstance(exc, KeyboardInterrupt)
        raise
    finally:
        bar.close()
        writer.close()
    return report


def _harvest(pending: dict, writer: ChunkWriter) -> None:
    """Hand the writer every trial that finished in a worker but was not taken in yet (an
    interrupt can land before the parent reads a result, e.g. while it imports pandas on a
    loaded machine: those trials were lost). Failed or unfinished ones are left for resume."""
    for fut in [f for f in pending if f.done() and not f.cancelled()]:
        try:
            outcome = fut.result(timeout=0)
        except BaseException:  # noqa: BLE001 - a dead worker: recomputed on resume
            continue
        if outcome[1] is not None:
            writer.accept(*outcome)
    pending.clear()


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
