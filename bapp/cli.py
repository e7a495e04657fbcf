"""``bapp-run``: the thin Hydra entry point (also ``python -m bapp.cli``).

Hydra composes ``conf/`` (shipped as the package ``bapp.conf``) against the typed schema
:class:`AppConfig`; the task function turns the composed config into a validated
:class:`bapp.config.MissionConfig` plus run keys and hands them to :func:`bapp.runner.run`.

Before Hydra starts anything, :func:`preflight` parses the overrides and composes and
validates the config of *every* job of a sweep, so a bad value ends the program within
seconds, before any trial, with one line on stderr naming the key, the value and what is
allowed (exit code 2). Exit codes: 0 all trials done, 1 some trial failed (or an internal
error, one line, traceback in the job's log), 2 bad input or results_dir not writable,
130 interrupted (Ctrl-C), 143 terminated (SIGTERM).

Interrupts: Ctrl-C or SIGTERM stops the workers at once, writes every finished trial, and
prints one line ending in ``resume with: cd <dir> && bapp-run <the same overrides>``;
further Ctrl-C presses are ignored while that happens. A damaged or foreign file in
results_dir is named in a ``bapp-run: warning: skipping <file>: <why>`` line and ignored.

Launchers. With Hydra's basic launcher (the default) every job runs in this process, one
after the other: the exit code and the sweep summary come from the jobs' reports, and the
worker pool is kept across the jobs. Any other launcher (``hydra/launcher=submitit_slurm``,
``submitit_local``, ``joblib``, ...) runs the jobs in other processes or on other machines,
whose state never comes back here; then each job shuts its pool down when it ends, and once
the launcher returns this process reads ``results_dir`` (a shared filesystem on a cluster):
the exit code is 1 when any trial of any job of the sweep is missing there (see
:func:`sweep_outcome`), and the summary is computed from the stored rows. See
:mod:`bapp.launchers` for the per-launcher checks and notes.
"""

from __future__ import annotations

import sys

if __name__ == "__main__":
    # `python -m bapp.cli` runs bapp-run's entry (Ctrl-C safe while Hydra imports, the quick
    # exit), which imports this file as the module bapp.cli; this copy defines nothing. The
    # entry module also becomes __main__, which spawned workers re-import (as __mp_main__):
    # this file would have made each of them import Hydra. Under `python -m cProfile -m
    # bapp.cli` the schema dataclasses of this copy could not even be resolved.
    from bapp import _entry

    sys.modules["__main__"] = _entry
    _entry.console()

import contextlib
import dataclasses
import difflib
import math
import os
import re
import shlex
import signal
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import hydra
from hydra.core.config_store import ConfigStore
from hydra.errors import HydraException, MissingConfigException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from . import launchers, registry, runner
from .runner import RunnerOptions
from .config import ConfigError, MissionConfig, PlannerConfig
from .schema import ForeignFileWarning

CONFIG_MODULE = "bapp.conf"
CONFIG_NAME = "config"
RUN_KEYS = ("trials", "seed", "workers", "results_dir")
#: columns that may tell summary rows apart, in display order
SUMMARY_KEYS = ("experiment", "planner", "lethality", "rows", "cols", "n_robots", "path_length")
PROG = "bapp-run"


@dataclass
class AppConfig(MissionConfig):
    """Schema of the whole composed config: the mission keys plus the run keys (SPEC section 9)."""

    trials: int = 5  # Monte Carlo trials, numbered from 0
    seed: int = 0  # root seed; trial i uses SeedSequence(seed, spawn_key=(i,))
    workers: Optional[int] = None  # worker processes; None = every CPU this process may use
    results_dir: str = "outputs/results"  # Parquet dataset directory
    runner: RunnerOptions = field(default_factory=RunnerOptions)
    # typed by the chosen planner's schema `<name>_schema` of the planner group (below)
    planner: PlannerConfig = field(default_factory=PlannerConfig)


ConfigStore.instance().store(name="bapp_app_schema", node=AppConfig)


def _register_planner_schemas() -> Optional[str]:
    """Store each registered planner's config class as `<name>_schema` of the planner group
    (conf/planner/<name>.yaml starts from it); the one-line problem of a broken plug-in, if any."""
    try:
        specs = registry.planner_specs()
    except ConfigError as exc:
        return str(exc)
    for spec in specs:
        ConfigStore.instance().store(group="planner", name=f"{spec.name}_schema", node=spec.config)
    return None


_PLANNER_PROBLEM = _register_planner_schemas()


class _State:
    exit_code = 0
    reports: list[runner.RunReport] = []
    argv: list[str] = []
    interrupted = False

    #: True while main() runs the jobs in this very process (run mode or the basic launcher);
    #: False in a job that a submitit/joblib launcher started in another process
    in_process = False
    #: what the last _jobs() composed: --multirun given, and the hydra.launcher config
    multirun = False
    launcher: Optional[dict] = None
    workers: set = set()  # the `workers` values of the jobs preflight checked
    first_job: Optional["Job"] = None  # the first of them: its worker pool is started early


class Terminated(KeyboardInterrupt):
    """SIGTERM (a batch scheduler's stop, ``kill``): handled like Ctrl-C, exit code 143."""

    signum = signal.SIGTERM


def _interrupt_code(exc: BaseException) -> int:
    return 128 + int(getattr(exc, "signum", signal.SIGINT))


def _raise_terminated(signum, frame):
    raise Terminated()


class _Held:
    """Ctrl-C and SIGTERM held back while Hydra and OmegaConf compose configs.

    An interrupt raised inside their code could surface as another exception (an OmegaConf
    AttributeError with a traceback, an UnboundLocalError reported as bad input, exit 2).
    Composing takes a fraction of a second, so the signal waits for the next safe point:
    the start of a run (whose interrupt handling then applies) or the end of the command.
    Never held while a launcher waits for jobs running elsewhere."""

    handlers: Optional[dict] = None  # the live handlers while holding, else None
    signum: Optional[int] = None  # the first signal that arrived while holding


def _hold_interrupts() -> None:
    if _Held.handlers is not None or threading.current_thread() is not threading.main_thread():
        return

    def note(signum, frame):
        if _Held.signum is None:
            _Held.signum = signum

    _Held.handlers = {sig: signal.signal(sig, note) for sig in (signal.SIGINT, signal.SIGTERM)}


def _release_interrupts() -> None:
    """Put the live handlers back; deliver a signal that arrived meanwhile, as they would."""
    handlers, _Held.handlers = _Held.handlers, None
    if handlers is None:
        return
    for sig, handler in handlers.items():
        signal.signal(sig, handler)
    signum, _Held.signum = _Held.signum, None
    if signum is not None:
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _ignore_further_interrupts() -> None:
    """After the first Ctrl-C the program is on its way out (the runner already saved the
    finished trials): a second one must not turn the exit into a traceback."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def resume_command(argv: list[str]) -> str:
    """The shell command that resumes this run: the same overrides, from the same directory
    (results_dir and world.file may be relative to it)."""
    return f"cd {shlex.quote(os.getcwd())} && {shlex.join([PROG, *argv])}"


@contextlib.contextmanager
def _one_line_warnings():
    """Show a ForeignFileWarning (a damaged or foreign file in results_dir) as one line, once."""
    seen: set[str] = set()
    original = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ForeignFileWarning):
            text = f"{PROG}: warning: {message}"
            if text not in seen:
                seen.add(text)
                print(text, file=sys.stderr, flush=True)
        else:
            original(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():
        warnings.simplefilter("always", ForeignFileWarning)
        warnings.showwarning = show
        yield


# ---------------------------------------------------------------------- config -> run
@dataclass
class Job:
    mission: MissionConfig
    trials: int
    seed: int
    workers: Optional[int]
    results_dir: Path
    options: runner.RunnerOptions
    hazard_map: Any
    resolved: dict


def build_job(cfg: DictConfig, check_files: bool = True) -> Job:
    """Composed config -> validated plain objects. Raises ConfigError / OmegaConf errors."""
    data = _tidy_floats(OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True))
    assert isinstance(data, dict)
    data.pop("hydra", None)
    _check_int64(data)
    resolved = dict(data)
    run = {k: data.pop(k) for k in RUN_KEYS}
    options = runner.RunnerOptions(**data.pop("runner")).validate()
    mission = MissionConfig.from_dict(data)
    runner.validate_run_keys(**run)
    results_dir = Path(run["results_dir"]).expanduser()
    if not results_dir.is_absolute():
        results_dir = Path.cwd() / results_dir
    hazard_map = None
    if mission.world.hazard == "file":
        from .io import load_hazard_map

        hazard_map = load_hazard_map(mission.world.file, mission.grid.rows, mission.grid.cols)
    if check_files:
        runner.check_writable(results_dir)
        runner.check_trial_fn(options.trial_fn)
    return Job(mission, run["trials"], run["seed"], run["workers"], results_dir, options, hazard_map, resolved)


def _check_int64(value: Any, key: str = "") -> None:
    """Refuse integers beyond int64: the results columns and the numba kernels hold int64, so
    ``grid.rows=10**30`` would otherwise fail deep inside a trial or a Parquet write."""
    if isinstance(value, int) and not isinstance(value, bool) and not -2**63 <= value < 2**63:
        raise ConfigError(f"{key}={value}: too large; allowed: an integer in [-2**63, 2**63 - 1]")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_int64(v, f"{key}.{k}" if key else str(k))
    if isinstance(value, list):
        for i, v in enumerate(value):
            _check_int64(v, f"{key}[{i}]")


def _tidy_floats(value: Any) -> Any:
    """Round floats to 12 significant digits, recursively.

    Hydra's float ``range(0.5,1.0,0.1)`` sweep yields 0.7999999999999999; rounding makes it
    0.8, so the job is the same config (same hash, same rows) as ``lethality=0.8``.
    """
    if isinstance(value, float) and math.isfinite(value):
        return float(f"{value:.12g}")
    if isinstance(value, dict):
        return {k: _tidy_floats(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_tidy_floats(v) for v in value]
    return value


# ---------------------------------------------------------------------- error lines
def _known_keys() -> list[str]:
    keys: list[str] = []

    def walk(cls, prefix):
        if cls is PlannerConfig:  # every key some registered planner reads
            keys.extend(dict.fromkeys(f"{prefix}{k}" for s in registry.planner_specs() for k in s.keys))
            return
        for f in dataclasses.fields(cls):
            t = f.default_factory() if f.default_factory is not dataclasses.MISSING else None  # type: ignore[misc]
            if dataclasses.is_dataclass(t):
                walk(type(t), f"{prefix}{f.name}.")
            else:
                keys.append(prefix + f.name)

    walk(AppConfig, "")
    return keys


def _allowed(key: str) -> str:
    """What the schema allows for a dotted key, in words."""
    import typing

    cls: Any = AppConfig
    hint: Any = None
    element = key.endswith("]")
    for part in key.split("."):
        part = part.split("[", 1)[0]
        hints = typing.get_type_hints(cls) if dataclasses.is_dataclass(cls) else {}
        if cls is PlannerConfig:  # the keys of the planners' own config classes
            hints = {k: v for s in registry.planner_specs() for k, v in typing.get_type_hints(s.config).items()}
        if part not in hints:
            return "a value of the schema's type"
        hint = hints[part]
        cls = hint
    text = str(hint).replace("typing.", "")
    if element and text.startswith("List["):
        text = text[5:-1]
    optional = "Optional" in text or "None" in text
    for name, words in (("List[float]", "a list of numbers"), ("List[int]", "a list of integers"),
                        ("bool", "true or false"), ("int", "an integer"), ("float", "a number"),
                        ("str", "a string")):
        if name in text or text == f"<class '{name}'>":
            return words + (" or null" if optional else "")
    return text


def _first_line(text: str) -> str:
    for line in str(text).splitlines():
        if line.strip():
            return line.strip()
    return str(text).strip()


def error_line(exc: BaseException, override: str | None = None) -> str:
    """One line naming the key, the value and what is allowed, for any config error."""
    return _shorten(_error_line(exc, override))


def _shorten(line: str, limit: int = 60) -> str:
    """Abbreviate very long words (a 300-character value is quoted twice by OmegaConf)."""
    return re.sub(r"[^\s'\",:=/]{%d,}" % (limit + 1),
                  lambda m: f"{m.group(0)[:limit // 2]}...({len(m.group(0))} chars)", line)


def _error_line(exc: BaseException, override: str | None = None) -> str:
    if isinstance(exc, ConfigError):
        return str(exc)
    if isinstance(exc, MissingConfigException) and exc.missing_cfg_file and exc.options is not None:
        group, _, name = exc.missing_cfg_file.rpartition("/")
        allowed = ", ".join(sorted(o for o in exc.options if not o.endswith("_schema")))
        return f"{group}={name}: no such {group} option; allowed: {allowed}" + launchers.missing_plugin_hint(name)
    # a key refused inside a config file (not an override) comes as the exception's context
    cause = exc if isinstance(exc, OmegaConfBaseException) else (exc.__cause__ or exc.__context__)
    if isinstance(cause, OmegaConfBaseException):
        okey = override.split("=", 1)[0].lstrip("+~") if override else None
        key = okey or cause.full_key or "?"
        msg = _first_line(cause.msg or str(cause))
        spec = next((p for p in registry.planner_specs() if p.config is getattr(cause, "object_type", None)), None)
        if spec is not None and ("not in struct" in msg or "not in '" in msg):
            where = f"{key}={override.split('=', 1)[1]}" if override and "=" in override else key
            m = re.match(r"In '([^']+)'", str(exc))
            where += f" (in {m.group(1)})" if m else ""
            return f"{where}: unknown key for planner {spec.name}; allowed: {', '.join(spec.keys)}"
        if "not in struct" in msg or "not in '" in msg or type(cause).__name__ == "ConfigKeyError":
            near = difflib.get_close_matches(key, _known_keys(), n=3)
            hint = f"; did you mean {', '.join(near)}?" if near else "; see `bapp-run --cfg job` for every key"
            return f"{key}: unknown config key{hint}"
        value = override.split("=", 1)[1] if override and "=" in override else cause.value
        return f"{key}={value}: {msg}; allowed: {_allowed(key)}"
    text = _first_line(str(exc))
    m = re.match(r"Multiple values for (\S+)\. To override a value use 'override \S+: (.*)'", text)
    if m:  # `+planner=tid`: Hydra's advice is for a YAML defaults list, not a command line
        group, value = m.groups()
        return (f"+{group}={value}: {group} already has a value; allowed: {group}={value} "
                "(without +) to replace it")
    m = re.match(r"(\S+) appears more than once in the final defaults list", text)
    if m:
        return f"{m.group(1)}: chosen more than once (e.g. +{m.group(1)}=... twice); allowed: once"
    if override and override not in text:
        text = f"{override}: {text}"
    return text


# ---------------------------------------------------------------------- preflight
class _Refused(Exception):
    """A command line that cannot run; the message is the one line to print."""


def _jobs(argv: list[str], every: bool = False, check_dirs: bool = True) -> tuple[list[Job], Optional[str]]:
    """Compose and validate the job(s) a command line would run.

    Returns the validated jobs (for a huge sweep, unless ``every``, a subset holding every
    swept value) and an optional note for stderr. Raises :class:`_Refused` with one line
    naming the key, the value and what is allowed. Hydra's own modes (``--help``, ``--cfg``,
    ...) and user-supplied config trees give ``([], None)``: Hydra handles them.
    """
    from hydra import compose, initialize_config_module
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra._internal.utils import get_args_parser
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        args = get_args_parser().parse_args(argv)
    except SystemExit:  # argparse already printed its usage line; Hydra will do the same
        return [], None
    if any(getattr(args, a, None) for a in ("help", "hydra_help", "info", "cfg", "shell_completion",
                                            "config_path", "config_dir", "experimental_rerun")):
        return [], None
    config_name = args.config_name or CONFIG_NAME
    parser = OverridesParser.create()
    overrides = []
    for line in args.overrides:
        try:
            overrides.append(parser.parse_override(line))
        except HydraException as exc:
            raise _Refused(f"{line}: cannot parse this override ({_first_line(str(exc))})") from None
    sweeps = [o for o in overrides if o.is_sweep_override()]
    if sweeps and not args.multirun:
        raise _Refused(f"{sweeps[0].input_line}: several values need --multirun (-m); "
                       "for a list value write key=[a,b]")

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    try:
        with initialize_config_module(config_module=CONFIG_MODULE, version_base="1.3", job_name="bapp"):
            plain = [o.input_line for o in overrides if not o.is_sweep_override()]
            first = plain + [f"{o.get_key_element()}={next(iter(o.sweep_string_iterator()))}"
                             for o in sweeps if o.is_discrete_sweep()]
            try:
                base = compose(config_name=config_name, overrides=first, return_hydra_config=True)
            except Exception as exc:  # noqa: BLE001
                raise _Refused(error_line(exc, _guess_override(exc, first))) from None
            _State.multirun = bool(args.multirun)
            launcher = OmegaConf.select(base, "hydra.launcher", default=None)
            _State.launcher = OmegaConf.to_container(launcher, resolve=False) if launcher is not None else None
            params = OmegaConf.select(base, "hydra.sweeper.params", default=None)
            preset_sweeps = dict(OmegaConf.to_container(params)) if params else {}
            note = None
            if not args.multirun:
                job_lines = [first]
                if preset_sweeps:
                    note = (f"{PROG}: note: this config declares a sweep over {', '.join(preset_sweeps)}; "
                            "running one job; add -m to run the whole sweep")
            else:
                lines = [f"{k}={v}" for k, v in preset_sweeps.items()] + list(args.overrides)
                try:
                    parsed = parser.parse_overrides(lines)
                    size = _sweep_size(parsed)
                    if size > MAX_SWEEP_JOBS:  # enumerating 10**7 jobs alone took minutes and 7 GB
                        raise _Refused(f"-m: this sweep has {size:,} jobs; allowed: at most {MAX_SWEEP_JOBS:,} "
                                       "per command (split the sweep into several commands)")
                    job_lines = BasicSweeper.split_arguments(parsed, None)[0]
                except _Refused:
                    raise
                except Exception as exc:  # noqa: BLE001
                    raise _Refused(error_line(exc)) from None
            jobs: list[Job] = []
            checked_dirs: set[Path] = set()
            for lines in (job_lines if every else _covering(job_lines)):
                try:
                    cfg = compose(config_name=config_name, overrides=list(lines))
                except Exception as exc:  # noqa: BLE001
                    raise _Refused(error_line(exc, _guess_override(exc, list(lines)))) from None
                try:
                    j = build_job(cfg, check_files=False)
                    if check_dirs and j.results_dir not in checked_dirs:
                        runner.check_writable(j.results_dir)
                        checked_dirs.add(j.results_dir)
                except (ConfigError, ValueError, TypeError, OmegaConfBaseException) as exc:
                    raise _Refused(error_line(exc)) from None
                jobs.append(j)
            for spec in sorted({j.options.trial_fn for j in jobs}):
                try:
                    runner.check_trial_fn(spec)
                except ConfigError as exc:
                    raise _Refused(str(exc)) from None
            return jobs, note
    finally:
        if GlobalHydra.instance().is_initialized():
            GlobalHydra.instance().clear()


def preflight(argv: list[str]) -> Optional[str]:
    """Compose and validate every job of this command line; return an error line or None."""
    if _PLANNER_PROBLEM is not None:
        return _PLANNER_PROBLEM
    try:
        jobs, note = _jobs(argv)
    except _Refused as exc:
        return str(exc)
    _State.workers = {j.workers for j in jobs}
    _State.first_job = jobs[0] if jobs else None
    if note:
        print(note, file=sys.stderr)
    return None


def expected_hashes(argv: list[str]) -> dict[str, dict[str, Any]]:
    """The config hashes the command line ``argv`` would compute, without running anything.

    For the figure stage: ``expected_hashes(["-m", "+experiment=fig3"])`` maps each hash of
    the preset's sweep (under the current code and configs) to its job's ``results_dir``,
    ``trials`` and key values, so ``bapp.results.load(d, config_hash=list(hashes))`` reads
    exactly the current configs' rows and ``bapp.results.done_trials`` tells what is missing.
    Raises ValueError with the one-line message when the command line is refused.
    """
    from . import results  # pyarrow (and pandas for reading): only once results are read
    try:
        jobs, _ = _jobs(list(argv), every=True, check_dirs=False)
    except _Refused as exc:
        raise ValueError(str(exc)) from None
    out: dict[str, dict[str, Any]] = {}
    for j in jobs:
        h = runner.config_hash(j.mission, j.seed, j.hazard_map, j.options.trial_fn)
        out[h] = {"results_dir": str(j.results_dir), "trials": j.trials, "experiment": j.mission.experiment,
                  "planner": j.mission.planner.name, "lethality": j.mission.lethality,
                  "n_robots": j.mission.team.explorers, "path_length": j.mission.effective_path_length}
    return out


MAX_PREFLIGHT_JOBS = 200  # a sweep of up to this many jobs is validated job by job
PREFLIGHT_SAMPLE = 50  # ... a bigger one on a covering subset, thinned to this many when needed
MAX_SWEEP_JOBS = 100_000  # jobs of one multirun command


def _sweep_size(overrides) -> int:
    """Jobs of a multirun, from the parsed overrides, without enumerating them."""
    from hydra.core.override_parser.types import ChoiceSweep, RangeSweep

    size = 1
    for o in overrides:
        if not o.is_sweep_override():
            continue
        v = o.value()
        if isinstance(v, RangeSweep) and v.step:
            size *= max(0, math.ceil((v.stop - v.start) / v.step))
        elif isinstance(v, ChoiceSweep):
            size *= max(1, len(v.list))
    return size


def _covering(jobs: list[list[str]]) -> list[list[str]]:
    """All jobs of a sweep, or for a huge sweep a subset holding every swept value (for a key
    with more than PREFLIGHT_SAMPLE values: that many of them, evenly spread, first and last
    included).

    Type and range errors are per value, so the subset finds them; a bad *combination* or a
    value left out of the sample is still caught by the job itself, before its first trial.
    """
    if len(jobs) <= MAX_PREFLIGHT_JOBS:
        return jobs
    first: dict[str, dict[str, int]] = {}  # key -> override line -> first job holding it
    for i, job in enumerate(jobs):
        for line in job:
            first.setdefault(line.split("=", 1)[0], {}).setdefault(line, i)
    keep: set[int] = set()
    for where in first.values():
        idx = list(where.values())
        if len(idx) > PREFLIGHT_SAMPLE:  # seed=range(0,20000): 20000 values, 0.07 s each
            idx = [idx[round(k * (len(idx) - 1) / (PREFLIGHT_SAMPLE - 1))] for k in range(PREFLIGHT_SAMPLE)]
        keep.update(idx)
    return [jobs[i] for i in sorted(keep)]


def _guess_override(exc: BaseException, overrides: list[str]) -> Optional[str]:
    """The override an error is about, when the error names its key."""
    cause = exc.__cause__ if not isinstance(exc, OmegaConfBaseException) else exc
    key = getattr(cause, "full_key", None)
    text = str(exc)
    for line in reversed(overrides):  # the last override of a key is the one that counts
        k = line.split("=", 1)[0].lstrip("+~")
        if (key and k == key) or f"'{line}'" in text or f"'{k}'" in text:
            return line
    return None


# ---------------------------------------------------------------------- the task
@hydra.main(config_path=f"pkg://{CONFIG_MODULE}", config_name=CONFIG_NAME, version_base="1.3")
def _hydra_main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    try:
        job = build_job(cfg)
    except (ConfigError, ValueError, TypeError, OmegaConfBaseException) as exc:
        print(f"{PROG}: error: {error_line(exc)}", file=sys.stderr)
        _State.exit_code = max(_State.exit_code, 2)
        return
    try:
        error_log = Path(HydraConfig.get().runtime.output_dir) / "failed-trials.log"
    except Exception:  # noqa: BLE001
        error_log = None
    try:
        _release_interrupts()  # a Ctrl-C held back while Hydra composed this job lands here
        report = runner.run(
            job.mission, trials=job.trials, seed=job.seed, workers=job.workers,
            results_dir=job.results_dir, options=job.options, hazard_map=job.hazard_map,
            resolved_config=job.resolved, error_log=error_log, keep_pool=_State.in_process,
        )
    except ConfigError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        _State.exit_code = max(_State.exit_code, 2)
        return
    except OSError as exc:  # e.g. the disk filled up while writing a chunk
        print(f"{PROG}: error: results_dir={str(job.results_dir)!r}: cannot write results "
              f"({type(exc).__name__}: {exc}); the trials written so far are kept", file=sys.stderr)
        _State.exit_code = max(_State.exit_code, 2)
        return
    except Exception as exc:  # noqa: BLE001 - a bug of ours: one line here, the traceback in the log
        where = _log_traceback(error_log, f"--- internal error in config {job.resolved.get('experiment')}")
        print(f"{PROG}: error: internal error ({type(exc).__name__}: {_first_line(str(exc))}); "
              f"the trials written so far are kept" + (f"; traceback in {where}" if where else ""),
              file=sys.stderr)
        _State.exit_code = max(_State.exit_code, 1)
        return
    except KeyboardInterrupt as exc:
        _ignore_further_interrupts()
        code = _interrupt_code(exc)
        print(f"{PROG}: interrupted; finished trials are kept in {job.results_dir}; "
              f"resume with: {resume_command(_State.argv)}", file=sys.stderr)
        _State.exit_code = code
        _State.interrupted = True
        raise SystemExit(code)
    if _State.in_process:  # Hydra composes the next job of a sweep, or winds down
        _hold_interrupts()
    _State.reports.append(report)
    print_report([report], out=sys.stdout)
    if report.failed:
        print(f"{PROG}: {len(report.failed)} of {report.trials} trials of config {report.config_hash} failed "
              f"(trials {', '.join(str(t) for t, _ in report.failed)})"
              + (f"; tracebacks in {error_log}" if error_log else ""), file=sys.stderr)
        _State.exit_code = max(_State.exit_code, 1)


def _log_traceback(path: Optional[Path], header: str) -> Optional[Path]:
    """Append the current exception's traceback to ``path``; return it, or None if that failed."""
    import traceback

    if path is None:
        return None
    try:
        with open(path, "a") as fh:
            fh.write(f"{header}\n{traceback.format_exc()}\n")
    except OSError:
        return None
    return path


def print_report(reports: list[runner.RunReport], out=sys.stdout, stored_only: bool = False) -> None:
    """Where the results are, and final entropy / robots lost per config (mean ± 95 % CI).

    ``stored_only``: the reports say only how many trials are stored (jobs that ran elsewhere).
    """
    from . import results  # pyarrow (and pandas for reading): only once results are read
    frames = []
    for r in reports:
        df = results.load(r.results_dir, config_hash=r.config_hash,
                          columns=["entropy", "robots_lost", *SUMMARY_KEYS])
        frames.append(df[df["trial"] < r.trials])  # this command's trials, not earlier extra ones
        if len(reports) == 1 and stored_only:
            print(f"results: {r.results_dir}  (config {r.config_hash}: {r.completed} of {r.trials} trials stored)",
                  file=out)
        elif len(reports) == 1:
            print(f"results: {r.results_dir}  (config {r.config_hash}: {r.trials} trials, "
                  f"{r.completed} computed now, {r.skipped} already there"
                  + (f", {len(r.failed)} failed" if r.failed else "") + ")", file=out)
    if not frames:
        return
    import pandas as pd

    df = pd.concat(frames, ignore_index=True)
    if df.empty:
        print("no completed trials to summarise", file=out)
        return
    if len(reports) > 1:
        dirs = sorted({str(r.results_dir) for r in reports})
        print(f"results of {len(reports)} jobs: {', '.join(dirs)}", file=out)
    by = [k for k in SUMMARY_KEYS if k == "planner" or df[k].nunique() > 1]
    if len(reports) == 1:
        by = ["planner", "lethality"]
    print(results.format_summary(results.summarize(df, by=by), by), file=out)
    print(f"load with: bapp.results.load({str(reports[0].results_dir)!r}, planner=..., lethality=...)", file=out)


# ---------------------------------------------------------------------- entry point
def sweep_outcome(argv: list[str], out=sys.stdout, err=sys.stderr) -> int:
    """Exit code and summary of a sweep whose jobs ran elsewhere, read from ``results_dir``.

    Every job of the sweep is composed again (no file is touched) to know its config hash and
    trial count; a job is complete when ``results_dir`` holds each of its trials. Returns 0
    when every job is complete, 1 otherwise (with one line per incomplete job on ``err``).
    """
    from . import results  # pyarrow (and pandas for reading): only once results are read
    jobs, _ = _jobs(list(argv), every=True, check_dirs=False)
    reports, incomplete = [], 0
    for j in jobs:
        h = runner.config_hash(j.mission, j.seed, j.hazard_map, j.options.trial_fn)
        done = {t for t in results.done_trials(j.results_dir, h) if t < j.trials}
        missing = j.trials - len(done)
        reports.append(runner.RunReport(h, j.results_dir, j.trials, skipped=0, completed=len(done)))
        if missing:
            incomplete += 1
            print(f"{PROG}: config {h} (experiment={j.mission.experiment} planner={j.mission.planner.name} "
                  f"lethality={j.mission.lethality}): {missing} of {j.trials} trials missing in {j.results_dir} "
                  "after the sweep; its job's log and failed-trials.log under hydra.sweep.dir say why", file=err)
    if incomplete:
        print(f"{PROG}: {incomplete} of {len(jobs)} jobs of the sweep are incomplete; re-run the same "
              "command to compute only the missing trials", file=err)
    print(f"\nsummary of the sweep (read from results_dir; {len(jobs)} jobs ran through "
          f"{launchers.name(_State.launcher)}):", file=out)
    print_report(reports, out=out, stored_only=True)
    return 1 if incomplete else 0


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``bapp-run`` (and ``python -m bapp.cli``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    _State.exit_code = 0
    _State.reports = []
    _State.argv = argv
    _State.interrupted = False
    in_main = threading.current_thread() is threading.main_thread()
    previous = {}
    if in_main:
        previous = {signal.SIGINT: signal.getsignal(signal.SIGINT),
                    signal.SIGTERM: signal.signal(signal.SIGTERM, _raise_terminated)}
    try:
        with _one_line_warnings():
            return _main(argv)
    except KeyboardInterrupt as exc:  # before or between jobs, outside any trial
        _ignore_further_interrupts()
        print(f"{PROG}: interrupted; nothing is lost; resume with: {resume_command(argv)}", file=sys.stderr)
        return _interrupt_code(exc)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _main(argv: list[str]) -> int:
    _State.multirun, _State.launcher = False, None
    _hold_interrupts()
    try:
        code = _main_held(argv)
    except BaseException:
        _Held.handlers = _Held.signum = None  # main() puts the handlers of before back
        raise
    _release_interrupts()  # a Ctrl-C held back since the last run: the command stops here
    return code


def _main_held(argv: list[str]) -> int:
    problem = preflight(argv)
    if problem is None:
        problem = launchers.check(_State.launcher if _State.multirun else None, _State.workers)
    if problem is not None:
        print(f"{PROG}: error: {problem}", file=sys.stderr)
        return 2
    remote = _State.multirun and not launchers.in_process(_State.launcher)
    _State.in_process = not remote
    if remote:  # the launcher waits for the jobs in this process: Ctrl-C must reach it
        _release_interrupts()
    first = _State.first_job
    if not remote and first is not None and first.trials > 1:
        # the workers start (and load their kernels) while Hydra composes the job again
        runner.prestart_pool(first.options, first.workers)
    saved = sys.argv
    sys.argv = [saved[0] if saved else PROG, *argv]
    try:
        _hydra_main()
    except BrokenPipeError:  # `bapp-run --help | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt as exc:  # only reaches here from a launcher waiting for its jobs
        _ignore_further_interrupts()
        print(f"{PROG}: interrupted; jobs already submitted may still be running (SLURM: squeue, scancel); "
              f"finished trials are saved; resume with: {resume_command(argv)}", file=sys.stderr)
        return _interrupt_code(exc)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if _State.interrupted:
            return _State.exit_code
        if code:
            return max(code, _State.exit_code)
    finally:
        sys.argv = saved
        _State.in_process = False
        # the workers kept across the jobs of a multirun; idle now (every run has returned),
        # so they are stopped rather than left to run their own slow interpreter exit
        runner.shutdown_pool(terminate=True)
    if remote:
        return sweep_outcome(argv)
    if len(_State.reports) > 1:
        print("\nsummary of the sweep:", file=sys.stdout)
        print_report(_State.reports, out=sys.stdout)
    return _State.exit_code

