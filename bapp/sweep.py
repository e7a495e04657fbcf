"""The jobs a ``bapp-run`` command line stands for: composed, validated, hashed.

A job is one validated mission config plus its run keys (:class:`Job`). :func:`compose_jobs`
composes every job of a command line (a single run or a ``-m`` sweep, a preset's own sweep
included) through Hydra's compose API, without running anything, so a bad value is refused
before any trial in one line (:class:`Refused`). :func:`expected_hashes` gives the figure
stage the config hashes a preset computes today, and :func:`sweep_outcome` says which jobs of
a sweep that ran elsewhere are incomplete in ``results_dir``. Nothing here prints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from . import io, runner
from .appconfig import CONFIG_MODULE, CONFIG_NAME, RUN_KEYS, TuneConfig
from .config import ConfigError, MissionConfig, build_section
from .errors import error_line, first_line, guess_override


class Refused(Exception):
    """A command line that cannot run; the message is the one line to print."""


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
    results_options: runner.ResultsOptions = field(default_factory=runner.ResultsOptions)
    tune: TuneConfig = field(default_factory=TuneConfig)
    lines: list = field(default_factory=list)  # the override lines this job was composed from

    @property
    def config_hash(self) -> str:
        return runner.config_hash(self.mission, self.seed, self.hazard_map, self.options.trial_fn)


def build_job(cfg: DictConfig, check_files: bool = True) -> Job:
    """Composed config -> validated plain objects. Raises ConfigError / OmegaConf errors."""
    data = _tidy_floats(OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True))
    assert isinstance(data, dict)
    data.pop("hydra", None)
    _check_int64(data)
    resolved = dict(data)
    missing = [k for k in RUN_KEYS if k not in data]
    if missing:  # e.g. removed with ~trials
        raise ConfigError(f"{missing[0]}: missing; every run needs it; allowed: {missing[0]}=<value> "
                          "(see `bapp-run --cfg job`)")
    run = {k: data.pop(k) for k in RUN_KEYS}
    options = build_section(runner.RunnerOptions, data.pop("runner", {}), "runner").validate()
    results_options = build_section(runner.ResultsOptions, data.pop("results", {}), "results").validate()
    tune = build_section(TuneConfig, data.pop("tune", {}), "tune").validate()
    data.pop("report", None)  # read by the report and bapp-decide (bapp.decide), not by a trial
    data.pop("decide", None)
    mission = MissionConfig.from_dict(data)
    runner.validate_run_keys(**run)
    results_dir = Path(run["results_dir"]).expanduser()
    if not results_dir.is_absolute():
        results_dir = Path.cwd() / results_dir
    hazard_map = None
    if mission.world.hazard == "file":
        hazard_map = io.load_hazard_map(mission.world.file, mission.grid.rows, mission.grid.cols)
    if check_files:
        io.check_writable(results_dir)
        runner.check_trial_fn(options.trial_fn)
    return Job(mission, run["trials"], run["seed"], run["workers"], results_dir, options, hazard_map, resolved,
               results_options, tune)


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


@dataclass
class Sweep:
    """What a command line composes to."""

    jobs: list[Job]  # validated jobs (for a huge sweep, a subset holding every swept value)
    note: Optional[str] = None  # a one-line note for stderr
    multirun: bool = False  # --multirun given
    launcher: Optional[dict] = None  # the composed hydra.launcher config


def canonical(argv: list[str]) -> list[str]:
    """The command line as Hydra is given it: ``+experiment=X`` (SPEC section 9) means
    ``experiment=X``, since the defaults list already holds the (empty) experiment group; the
    same for ``+tuned=X`` (conf/tuned/)."""
    return [a[1:] if a.startswith(("+experiment=", "+tuned=")) else a for a in argv]


def compose_jobs(argv: list[str], every: bool = False, check_dirs: bool = True) -> Sweep:
    """Compose and validate the job(s) a command line would run.

    Returns a :class:`Sweep` of the validated jobs (for a huge sweep, unless ``every``, a
    subset holding every swept value). Raises :class:`Refused` with one line naming the key,
    the value and what is allowed. Hydra's own modes (``--help``, ``--cfg``, ...) and
    user-supplied config trees give no jobs: Hydra handles them.
    """
    from hydra import compose, initialize_config_module
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra._internal.utils import get_args_parser
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        args = get_args_parser().parse_args(canonical(argv))
    except SystemExit:  # argparse already printed its usage line; Hydra will do the same
        return Sweep([])
    if any(getattr(args, a, None) for a in ("help", "hydra_help", "info", "cfg", "shell_completion",
                                            "config_path", "config_dir", "experimental_rerun")):
        return Sweep([])
    config_name = args.config_name or CONFIG_NAME
    parser = OverridesParser.create()
    overrides = []
    for line in args.overrides:
        try:
            overrides.append(parser.parse_override(line))
        except HydraException as exc:
            raise Refused(f"{line}: cannot parse this override ({first_line(str(exc))})") from None
    sweeps = [o for o in overrides if o.is_sweep_override()]
    if sweeps and not args.multirun:
        raise Refused(f"{sweeps[0].input_line}: several values need --multirun (-m); "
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
                raise Refused(error_line(exc, guess_override(exc, first))) from None
            launcher = OmegaConf.select(base, "hydra.launcher", default=None)
            launcher = OmegaConf.to_container(launcher, resolve=False) if launcher is not None else None
            params = OmegaConf.select(base, "hydra.sweeper.params", default=None)
            preset_sweeps = dict(OmegaConf.to_container(params)) if params else {}
            sweeper = OmegaConf.select(base, "hydra.sweeper._target_", default=None)
            note = None
            if args.multirun and sweeper is not None and not str(sweeper).endswith("BasicSweeper"):
                # a sweeper that chooses its own jobs (Optuna): the values it tries lie in its
                # search space, so only the config it starts from can be checked here
                job_lines = [first]
            elif not args.multirun:
                job_lines = [first]
                if preset_sweeps:
                    note = (f"bapp-run: note: this config declares a sweep over {', '.join(preset_sweeps)}; "
                            "running one job; add -m to run the whole sweep")
            else:
                lines = [f"{k}={v}" for k, v in preset_sweeps.items()] + list(args.overrides)
                try:
                    parsed = parser.parse_overrides(lines)
                    size = _sweep_size(parsed)
                    if size > MAX_SWEEP_JOBS:  # enumerating 10**7 jobs alone took minutes and 7 GB
                        raise Refused(f"-m: this sweep has {size:,} jobs; allowed: at most {MAX_SWEEP_JOBS:,} "
                                       "per command (split the sweep into several commands)")
                    job_lines = BasicSweeper.split_arguments(parsed, None)[0]
                except Refused:
                    raise
                except Exception as exc:  # noqa: BLE001
                    raise Refused(error_line(exc)) from None
            jobs: list[Job] = []
            checked_dirs: set[Path] = set()
            for lines in (job_lines if every else _covering(job_lines)):
                try:
                    cfg = compose(config_name=config_name, overrides=list(lines))
                except Exception as exc:  # noqa: BLE001
                    raise Refused(error_line(exc, guess_override(exc, list(lines)))) from None
                try:
                    j = build_job(cfg, check_files=False)
                    if check_dirs and j.results_dir not in checked_dirs:
                        io.check_writable(j.results_dir)
                        checked_dirs.add(j.results_dir)
                except (ConfigError, ValueError, TypeError, OmegaConfBaseException) as exc:
                    raise Refused(error_line(exc)) from None
                j.lines = list(lines)
                jobs.append(j)
            for spec in sorted({j.options.trial_fn for j in jobs}):
                try:
                    runner.check_trial_fn(spec)
                except ConfigError as exc:
                    raise Refused(str(exc)) from None
            return Sweep(jobs, note, bool(args.multirun), launcher)
    finally:
        if GlobalHydra.instance().is_initialized():
            GlobalHydra.instance().clear()


def expected_hashes(argv: list[str]) -> dict[str, dict[str, Any]]:
    """The config hashes the command line ``argv`` would compute, without running anything.

    For the figure stage: ``expected_hashes(["-m", "+experiment=fig3"])`` maps each hash of
    the preset's sweep (under the current code and configs) to its job's ``results_dir``,
    ``trials`` and key values, so ``bapp.results.load(d, config_hash=list(hashes))`` reads
    exactly the current configs' rows and ``bapp.results.done_trials`` tells what is missing.
    Raises ValueError with the one-line message when the command line is refused.
    """
    try:
        jobs = compose_jobs(list(argv), every=True, check_dirs=False).jobs
    except Refused as exc:
        raise ValueError(str(exc)) from None
    out: dict[str, dict[str, Any]] = {}
    for j in jobs:
        out[j.config_hash] = {"results_dir": str(j.results_dir), "trials": j.trials, "experiment": j.mission.experiment,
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


@dataclass
class JobOutcome:
    """How much of one job of a sweep is stored in its results_dir."""

    job: Job
    report: runner.RunReport  # trials requested and stored (as ``completed``)

    @property
    def missing(self) -> int:
        return self.report.trials - self.report.completed


def sweep_outcome(argv: list[str]) -> list[JobOutcome]:
    """The stored state of every job of a sweep whose jobs ran elsewhere (another launcher).

    Every job is composed again (no file is touched) to know its config hash and trial
    count; a job is complete when ``results_dir`` holds each of its trials.
    """
    from . import results  # pyarrow: only once results are read

    out = []
    for j in compose_jobs(list(argv), every=True, check_dirs=False).jobs:
        h = j.config_hash
        done = {t for t in results.done_trials(j.results_dir, h) if t < j.trials}
        out.append(JobOutcome(j, runner.RunReport(h, j.results_dir, j.trials, skipped=0, completed=len(done))))
    return out
