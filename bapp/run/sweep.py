"""The jobs a ``bapp-run`` command line stands for: composed, validated, hashed.

A job is one validated mission config plus its run keys (:class:`Job`). :func:`compose_jobs`
composes every job of a command line (a single run or a ``-m`` sweep, a preset's own sweep
included) through Hydra's compose API, without running anything, so a bad value is refused
before any trial in one line (:class:`Refused`). :func:`expected_hashes` gives the figure
stage the config hashes a preset computes today, and :func:`sweep_outcome` says which jobs of
a sweep that ran elsewhere are incomplete in ``results_dir``. Nothing here prints.
"""

from __future__ import annotations

import contextlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bapp.run import io, resources, runner
from bapp.run.appconfig import CONFIG_MODULE, CONFIG_NAME, RUN_KEYS, EnvConfig, TrainConfig, TuneConfig
from bapp.model.config import ConfigError, MissionConfig, build_section
from bapp.run.errors import error_line, guess_override, parse_error_line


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
    env: EnvConfig = field(default_factory=EnvConfig)  # read by the learning environment (bapp.env) only
    train: TrainConfig = field(default_factory=TrainConfig)  # read by bapp-train only

    @property
    def config_hash(self) -> str:
        return runner.config_hash(self.mission, self.seed, self.hazard_map, self.options.trial_fn)


def build_job(cfg: DictConfig, check_files: bool = True, here: bool = True) -> Job:
    """Composed config -> validated plain objects. Raises ConfigError / OmegaConf errors.

    ``here``: the job runs on this machine, so its CPU and memory bounds are checked against
    it (:func:`bapp.run.resources.check`); a job another launcher sends to other machines (SLURM)
    is checked where it runs, before its first trial."""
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
    data.pop("report", None)  # read by the report and bapp-decide (bapp.figures.decide), not by a trial
    data.pop("decide", None)
    env = build_section(EnvConfig, data.pop("env", {}), "env").validate()  # bapp.env's, not a trial's
    train = build_section(TrainConfig, data.pop("train", {}), "train").validate()  # bapp-train's
    mission = MissionConfig.from_dict(data)
    runner.validate_run_keys(**run)
    if here:
        resources.check(mission, run["trials"], run["workers"], options.executor, options.threads)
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
               results_options, tune, env=env, train=train)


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

    jobs: list[Job]  # every job, validated
    note: Optional[str] = None  # a one-line note for stderr
    multirun: bool = False  # --multirun given
    launcher: Optional[dict] = None  # the composed hydra.launcher config
    dry: bool = False  # --cfg: the job was validated, Hydra prints its config, nothing runs


def canonical(argv: list[str]) -> list[str]:
    """The command line as Hydra is given it: ``+experiment=X`` (docs/model.md §9) means
    ``experiment=X``, since the defaults list already holds the (empty) experiment group; the
    same for ``+tuned=X`` (conf/tuned/)."""
    return [a[1:] if a.startswith(("+experiment=", "+tuned=")) else a for a in argv]


_COMPOSED: list[dict] = []  # the memos of the composed_once() blocks entered, innermost last


@contextlib.contextmanager
def composed_once():
    """Within this block, each command line is composed once by :func:`compose_jobs` without
    ``check_dirs``; a second call with the same argv gets the first call's jobs (the folders
    are not looked at by such a call, and the config files are taken as they were then).

    For bapp-figures, which composes every job of its presets to run them, and again to know
    which config hashes to read: 82 jobs, about 8 s a pass at 0.1 s a job. The hashes it reads
    are then by construction those it ran."""
    _COMPOSED.append({})
    try:
        yield
    finally:
        _COMPOSED.pop()


def compose_jobs(argv: list[str], every: bool = False, check_dirs: bool = True) -> Sweep:
    """Compose and validate the job(s) a command line would run.

    Returns a :class:`Sweep` of every job, each validated (``every`` is kept for callers;
    every job is composed whatever its value). Raises :class:`Refused` with one line naming
    the key, the value and what is allowed; a sweep is refused as a whole before its first job
    runs. A dry run (``--cfg``) is validated the same way (``Sweep.dry``); Hydra's other modes
    (``--help``, ``--info``, ...) and user-supplied config trees give no jobs: Hydra handles
    them. Inside :func:`composed_once`, a command line composed before without ``check_dirs``
    is not composed again.
    """
    memo = _COMPOSED[-1] if _COMPOSED and not check_dirs else None
    key = tuple(argv)
    if memo is not None and key in memo:
        s = memo[key]
        return Sweep(list(s.jobs), s.note, s.multirun, s.launcher, s.dry)
    s = _compose_jobs(list(argv), check_dirs)
    if memo is not None:
        memo[key] = Sweep(list(s.jobs), s.note, s.multirun, s.launcher, s.dry)
    return s


def _compose_jobs(argv: list[str], check_dirs: bool) -> Sweep:
    from hydra import compose, initialize_config_module
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra._internal.utils import get_args_parser
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = get_args_parser()

    def one_line(message: str):  # argparse's own error prints Hydra's 16-line usage block first
        raise Refused(f"{' '.join(message.split())}; see bapp-run --help")

    parser.error = one_line  # type: ignore[method-assign]
    try:
        args = parser.parse_args(canonical(argv))
    except SystemExit:  # an action that exits by itself (none of Hydra's flags does): Hydra does the same
        return Sweep([])
    if any(getattr(args, a, None) for a in ("shell_completion", "config_path", "config_dir", "experimental_rerun")):
        return Sweep([])
    shows = args.cfg or args.info or args.help or args.hydra_help
    if shows and not args.overrides:  # the default config: nothing of the user's to check
        return Sweep([])
    # a dry run (--cfg job|hydra|all) and --help/--info with overrides are validated like a
    # run, then Hydra prints: its own errors there were tracebacks or many lines
    dry = bool(shows)
    if (args.cfg or args.info) and args.multirun:  # Hydra's own words for this were a 20-line traceback
        flag = f"--cfg {args.cfg}" if args.cfg else "--info"
        raise Refused(f"{flag} with -m (--multirun): {flag} shows the config of one job, not of a sweep; "
                      f"allowed: one of them ({flag} without -m and with one value per key shows that job's "
                      "config; -m alone runs the sweep)")
    if dry:
        args.multirun = False
    config_name = args.config_name or CONFIG_NAME
    parser = OverridesParser.create()
    overrides = []
    for line in args.overrides:
        try:
            overrides.append(parser.parse_override(line))
        except HydraException as exc:
            raise Refused(parse_error_line(line, exc)) from None
    sweeps = [o for o in overrides if o.is_sweep_override()]
    if sweeps and not args.multirun:
        raise Refused(f"{sweeps[0].input_line}: several values need --multirun (-m); "
                       "for a list value write key=[a,b]")

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    try:
        with initialize_config_module(config_module=CONFIG_MODULE, version_base="1.3", job_name="bapp"):
            plain = [o.input_line for o in overrides if not o.is_sweep_override()]
            for o in overrides:  # glob(...) lists a group's options through the config loader
                o.config_loader = GlobalHydra.instance().config_loader()
            _check_group_options(overrides)
            _check_booleans(overrides)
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
                if preset_sweeps and not dry:
                    note = (f"bapp-run: note: this config declares a sweep over {', '.join(preset_sweeps)}; "
                            "running one job; add -m to run the whole sweep")
            else:
                lines = [f"{k}={v}" for k, v in preset_sweeps.items()] + list(args.overrides)
                try:
                    loader = GlobalHydra.instance().config_loader()
                    parsed = OverridesParser.create(config_loader=loader).parse_overrides(lines)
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
            from bapp.run import launchers

            here = not args.multirun or launchers.in_process(launcher)
            quick = _QuickCompose(compose, config_name) if len(job_lines) > MAX_PREFLIGHT_JOBS else None
            for lines in job_lines:
                try:
                    cfg = quick(list(lines)) if quick is not None else compose(config_name=config_name,
                                                                                overrides=list(lines))
                except Exception as exc:  # noqa: BLE001
                    raise Refused(error_line(exc, guess_override(exc, list(lines)))) from None
                try:
                    j = build_job(cfg, check_files=False, here=here)
                    if check_dirs:
                        _check_storage(j, checked_dirs)
                except (ConfigError, ValueError, TypeError, OmegaConfBaseException) as exc:
                    raise Refused(error_line(exc)) from None
                j.lines = list(lines)
                jobs.append(j)
            unread = _unread_note(overrides, jobs)
            if unread:
                note = f"{note}\n{unread}" if note else unread
            for spec in sorted({j.options.trial_fn for j in jobs}):
                try:
                    runner.check_trial_fn(spec)
                except ConfigError as exc:
                    raise Refused(str(exc)) from None
            return Sweep(jobs, note, bool(args.multirun), launcher, dry)
    finally:
        if GlobalHydra.instance().is_initialized():
            GlobalHydra.instance().clear()


#: a config-group option as a command line may name it: a file name of the group, no path
_OPTION_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


_GROUPS: dict[str, list[str]] = {}


def _config_groups() -> list[str]:
    """Every config group Hydra can see (experiment, planner, ..., hydra/launcher, ...); call
    inside an initialised Hydra. Listed once per process (a few tenths of a second)."""
    from hydra.core.global_hydra import GlobalHydra

    if CONFIG_MODULE in _GROUPS:
        return _GROUPS[CONFIG_MODULE]
    loader = GlobalHydra.instance().config_loader()

    def walk(parent: str):
        for g in loader.list_groups(parent):
            full = f"{parent}/{g}" if parent else g
            yield full
            yield from walk(full)

    _GROUPS[CONFIG_MODULE] = list(walk(""))
    return _GROUPS[CONFIG_MODULE]


def _check_group_options(overrides) -> None:
    """Refuse a config-group option that is not a plain name (``tuned=../experiment/large``
    loaded another group's preset; ``tuned=../../x`` any YAML file on disk), before Hydra
    composes anything. Raises :class:`Refused` naming the group, the value and its options."""
    groups = None
    for o in overrides:
        if o.is_delete():
            continue
        key = o.key_or_group.lstrip("+~")
        if "." in key:  # a config key (grid.rows), never a group (planner, hydra/launcher)
            continue
        if o.is_sweep_override():
            if type(o.value()).__name__ != "ChoiceSweep":
                continue  # glob(...) matches only the group's own names; range(...) gives numbers
            values = list(o.sweep_string_iterator())
        else:
            values = [o.get_value_element_as_str()]
        odd = [v for v in values if v is None or v == "null" or not (_OPTION_NAME.fullmatch(v) and ".." not in v)]
        if not odd:
            continue
        if groups is None:  # listing the groups takes a while: only for a value that is no plain name
            groups = set(_config_groups())
        if key not in groups:
            continue
        for v in odd:
            from hydra.core.global_hydra import GlobalHydra

            names = sorted(n for n in GlobalHydra.instance().config_loader().get_group_options(key)
                           if not n.endswith("_schema"))
            if v is None or v == "null":  # Hydra's own words named neither the group nor a way out
                raise Refused(f"{key}=null: a {key} option must be named; allowed: {', '.join(names)}"
                              f"{f', or ~{key} to choose none' if key in ('experiment', 'tuned') else ''}")
            shown = f"{key}={v}" if len(v) <= 80 else f"{key}={v[:40]}...({len(v)} chars)"
            raise Refused(f"{shown}: not a {key} option (options are plain names, without '/' or '..'); "
                          f"allowed: {', '.join(names) or 'none is installed'}")


def _unread_note(overrides, jobs: list[Job]) -> Optional[str]:
    """A note naming the keys of the command line that no job of it reads (they are left out
    of the config hash, :func:`bapp.model.config.hashed_dict`), or None."""
    from bapp.model.config import unread_keys

    given = {o.key_or_group.lstrip("+~") for o in overrides if not o.is_delete()}
    if not jobs or not given:
        return None
    per_job = [unread_keys(j.mission) for j in jobs]
    keys = [k for k in sorted(given) if all(k in u for u in per_job)]
    if not keys:
        return None
    return "bapp-run: note: " + "; ".join(f"{k} is not read ({per_job[0][k]})" for k in keys) + \
        "; left out of the config hash"


def _bool_keys() -> set[str]:
    """The dotted keys the schema types as bool (a planner's: any registered planner's)."""
    import dataclasses
    import typing

    from bapp.run.appconfig import AppConfig
    from bapp.model.config import PlannerConfig
    from bapp.model import registry

    out: set[str] = set()

    def walk(cls, prefix):
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            hint = hints.get(f.name)
            if f.name == "planner" and prefix == "":
                for spec in registry.planner_specs():
                    walk(spec.config, "planner.")
            elif isinstance(hint, type) and dataclasses.is_dataclass(hint) and not issubclass(hint, PlannerConfig):
                walk(hint, f"{prefix}{f.name}.")
            elif hint is bool or hint == typing.Optional[bool]:
                out.add(prefix + f.name)

    walk(AppConfig, "")
    return out


def _check_booleans(overrides) -> None:
    """Refuse a boolean key given anything but true or false (``belief.track_joint=2`` became
    true: OmegaConf turns any non-zero number, and yes/on, into a bool)."""
    keys = None
    for o in overrides:
        if o.is_delete():
            continue
        if keys is None:
            keys = _bool_keys()
        key = o.key_or_group.lstrip("+~")
        if key not in keys:
            continue
        value = o.value()
        values = getattr(value, "list", None) if o.is_sweep_override() else [value]
        for v in values or []:
            if not isinstance(v, bool) and v is not None:
                raise Refused(f"{key}={v}: must be true or false")


def _check_storage(j: Job, checked_dirs: set) -> None:
    """The job's results_dir is writable (once per folder in ``checked_dirs``; it is created
    once every job passed) and holds no rows of another model version (ConfigError)."""
    if j.results_dir not in checked_dirs:
        io.check_writable(j.results_dir, create=False)
        checked_dirs.add(j.results_dir)
    runner.check_stored_versions(j.results_dir, j.config_hash, j.results_options.reuse)


def check_storage(jobs: list[Job]) -> None:
    """What :func:`compose_jobs` checks of the results folders (``check_dirs``), for jobs composed
    without it: raises :class:`Refused` with the one-line message of the first job that fails."""
    checked: set = set()
    for j in jobs:
        try:
            _check_storage(j, checked)
        except (ConfigError, ValueError) as exc:
            raise Refused(error_line(exc)) from None


def expected_hashes(argv: list[str]) -> dict[str, dict[str, Any]]:
    """The config hashes the command line ``argv`` would compute, without running anything.

    For the figure stage: ``expected_hashes(["-m", "+experiment=fig3"])`` maps each hash of
    the preset's sweep (under the current code and configs) to its job's ``results_dir``,
    ``trials`` and key values, so ``bapp.results.load(d, config_hash=list(hashes))`` reads
    exactly the current configs' rows and ``bapp.run.store.done_trials`` tells what is missing.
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


MAX_PREFLIGHT_JOBS = 200  # a sweep of up to this many jobs is composed by Hydra job by job; a bigger one
# (_QuickCompose) once per choice of config groups, then job by job from that


class _QuickCompose:
    """Compose the jobs of a big sweep fast: Hydra composes once per choice of config groups
    (and per ``+key``/``~key`` line), and each job's plain ``key=value`` lines are applied to a
    copy of that, as Hydra applies command-line overrides (``OmegaConf.update(cfg, key, value,
    merge=True)`` on the struct config, after the defaults list). Every job of the sweep is
    then validated before the first starts, at a few milliseconds per job instead of 0.07 s."""

    def __init__(self, compose, config_name: str) -> None:
        from hydra.core.override_parser.overrides_parser import OverridesParser

        self.compose, self.config_name = compose, config_name
        self.groups = set(_config_groups())
        self.parser = OverridesParser.create()
        self.bases: dict[tuple, DictConfig] = {}

    def _structural(self, line: str) -> bool:
        key = line.split("=", 1)[0]
        return key.startswith(("+", "~")) or key in self.groups or key.split("@", 1)[0] in self.groups

    def __call__(self, lines: list[str]) -> DictConfig:
        fixed = tuple(x for x in lines if self._structural(x))
        values = [self.parser.parse_override(x) for x in lines if x not in fixed]
        if any(isinstance(o.value(), dict) for o in values):  # a mapping merges into the last job's
            return self.compose(config_name=self.config_name, overrides=list(lines))
        cfg = self.bases.get(fixed)
        if cfg is None:
            cfg = self.bases[fixed] = self.compose(config_name=self.config_name, overrides=list(fixed))
        # the jobs of a sweep set the same keys: each one overwrites the last one's values (a
        # copy per job cost more than composing)
        for o in values:
            OmegaConf.update(cfg, o.key_or_group, o.value(), merge=True)
        return cfg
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
    from bapp.run import store  # pyarrow: only once results are read

    out = []
    for j in compose_jobs(list(argv), every=True, check_dirs=False).jobs:
        h = j.config_hash
        done = {t for t in store.done_trials(j.results_dir, h) if t < j.trials}
        out.append(JobOutcome(j, runner.RunReport(h, j.results_dir, j.trials, skipped=0, completed=len(done))))
    return out
