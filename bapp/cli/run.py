"""``bapp-run``: compose the config with Hydra, then hand each job to the runner.

:func:`main` composes and validates every job of the command line first
(:func:`bapp.run.sweep.compose_jobs`): a bad value ends the program before any trial, in one
line naming the key, the value and what is allowed. Hydra then calls the task once per job,
which builds the job and calls :func:`bapp.run.runner.run`. Exit codes: see
:mod:`bapp.run.interrupts` (0 done, 1 a trial failed, 2 bad input, 130/143 interrupted). With
Hydra's basic launcher the jobs run here and share one worker pool; with another launcher
(submitit, joblib) they run elsewhere, and the outcome is read back from ``results_dir``.
"""

from __future__ import annotations

import sys

import contextlib
import logging
import os
import shlex
import warnings
from pathlib import Path
from typing import Optional

import hydra
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from bapp.run import interrupts, launchers, runner, sweep
from bapp.model import registry
from bapp.run.appconfig import CONFIG_MODULE, CONFIG_NAME
from bapp.model.config import ConfigError
from bapp.run.errors import PROG, debug_enabled, error_line, first_line, full_traceback, log_traceback, one_line_warnings
from bapp.run.interrupts import BAD_INPUT, FAILED


class _Session:
    """The state of one :func:`main` call, shared with the task Hydra calls back."""

    def __init__(self, argv: list[str]) -> None:
        self.argv = argv
        self.exit_code = interrupts.OK
        self.reports: list[runner.RunReport] = []
        self.interrupted = False
        self.in_process = False  # jobs run in this process (not by a submitit/joblib launcher)
        self.notes: list[str] = []  # notes printed before the jobs; each job's bapp.log repeats them
        self.held = interrupts.Deferred()  # Ctrl-C held while Hydra composes (in its code it
        # could surface as another exception, with a traceback): it lands at the next run

    def fail(self, code: int, line: str) -> None:
        print(f"{PROG}: {line}", file=sys.stderr)
        run_log().error(line)
        self.exit_code = max(self.exit_code, code)


def run_log() -> logging.Logger:
    """A logger that writes to the run folder's ``bapp.log`` only (Hydra's job log file; the
    console gets its own copy of each line from print): the run's summary, notes and warnings.
    Outside a Hydra job it writes nowhere."""
    log = logging.getLogger("bapp.run")
    log.propagate = False
    log.setLevel(logging.INFO)
    files = [h for h in logging.getLogger().handlers if isinstance(h, logging.FileHandler)]
    log.handlers = files or [logging.NullHandler()]
    return log


@contextlib.contextmanager
def _warnings_to_run_log():
    """Copy every warning shown while a job runs into ``bapp.log``, as one line."""
    shown = warnings.showwarning

    def tee(message, category, filename, lineno, file=None, line=None):
        run_log().warning(f"{category.__name__}: {message}")
        shown(message, category, filename, lineno, file, line)

    warnings.showwarning = tee
    try:
        yield
    finally:
        warnings.showwarning = shown


_session = _Session([])


def _slurm_job_signals():
    """In a submitit SLURM job: SLURM's USR2 stops the trials cleanly (bapp.run.slurm.job_signals;
    elsewhere it does nothing)."""
    from bapp.run import slurm

    return slurm.job_signals()


def resume_command(argv: list[str]) -> str:
    """The shell command that resumes this run: the same overrides, from the same directory."""
    return f"cd {shlex.quote(os.getcwd())} && {shlex.join([PROG, *argv])}"


@hydra.main(config_path=f"pkg://{CONFIG_MODULE}", config_name=CONFIG_NAME, version_base="1.3")
def _task(cfg: DictConfig) -> Optional[float]:
    from hydra.core.hydra_config import HydraConfig

    s = _session
    try:
        job = sweep.build_job(cfg)
    except (ConfigError, ValueError, TypeError, OmegaConfBaseException) as exc:
        if debug_enabled():
            print(full_traceback(exc), file=sys.stderr)
        return s.fail(BAD_INPUT, f"error: {error_line(exc)}")
    try:
        log: Optional[Path] = Path(HydraConfig.get().runtime.output_dir) / "failed-trials.log"
    except Exception:  # noqa: BLE001 - no Hydra run directory
        log = None
    for note in s.notes:
        run_log().warning(note)
    try:
        s.held.release()  # a Ctrl-C held back while Hydra composed this job lands here
        with _warnings_to_run_log(), _slurm_job_signals():
            report = runner.run(job.mission, trials=job.trials, seed=job.seed, workers=job.workers,
                                results_dir=job.results_dir, options=job.options,
                                results_options=job.results_options, hazard_map=job.hazard_map,
                                resolved_config=job.resolved, error_log=log,
                                keep_pool=s.in_process)
    except ConfigError as exc:  # every key was checked before the first job: the disk changed since
        s.fail(BAD_INPUT, f"error: {exc}")
        raise SystemExit(BAD_INPUT)  # a sweep stops here: its next job would meet the same disk
    except OSError as exc:  # e.g. the disk filled up while writing a chunk
        s.fail(BAD_INPUT, f"error: results_dir={str(job.results_dir)!r}: cannot write results "
                          f"({type(exc).__name__}: {exc}); the trials written so far are kept")
        raise SystemExit(BAD_INPUT)
    except Exception as exc:  # noqa: BLE001 - a bug of ours: one line here, the traceback in the log
        where = log_traceback(log, f"--- internal error in config {job.resolved.get('experiment')}")
        if debug_enabled():
            print(full_traceback(exc), file=sys.stderr)
        return s.fail(FAILED, f"error: internal error ({type(exc).__name__}: {first_line(str(exc))}); the trials "
                              "written so far are kept" + (f"; traceback in {where}" if where else ""))
    except KeyboardInterrupt as exc:
        from bapp.run import slurm

        if isinstance(exc, slurm.Preempted):  # SLURM's USR2 in a submitit job
            print(f"{PROG}: SLURM signalled this job (USR2: preempted, or its time limit is near); finished "
                  f"trials are kept in {job.results_dir}; submitit requeues the job or ends it", file=sys.stderr)
            slurm.hand_over(exc)  # requeue and exit, or raise submitit's error for the job's result
        interrupts.stay_deaf()
        s.exit_code, s.interrupted = interrupts.exit_code(exc), True
        print(f"{PROG}: interrupted; finished trials are kept in {job.results_dir}; "
              f"resume with: {resume_command(s.argv)}", file=sys.stderr)
        raise SystemExit(s.exit_code)
    if s.in_process:  # Hydra composes the next job of a sweep, or winds down
        s.held.hold()
    s.reports.append(report)
    _print_reports([report])
    run_log().info("summary of this job:\n" + _format_reports([report]))
    if report.failed:
        s.fail(FAILED, f"{len(report.failed)} of {report.trials} trials of config {report.config_hash} failed "
                       f"(trials {', '.join(str(t) for t, _ in report.failed)})"
                       + (f"; tracebacks in {log}" if log else ""))
    from bapp import results  # what a Hydra sweeper that minimises (Optuna) reads:
    return results.stored_objective(report, job.tune.objective, job.tune.weight) if job.tune.objective else None


def _format_reports(reports: list[runner.RunReport], stored_only: bool = False) -> str:
    from bapp import results  # pyarrow and pandas: only once results are read
    return results.format_reports(reports, stored_only=stored_only)


def _print_reports(reports: list[runner.RunReport], stored_only: bool = False) -> None:
    print(_format_reports(reports, stored_only=stored_only))


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``bapp-run`` (and ``python -m bapp.cli``)."""
    global _session
    argv = list(sys.argv[1:] if argv is None else argv)
    _session = _Session(argv)
    handlers = interrupts.terminate_raises()
    try:
        with one_line_warnings():
            _session.held.hold()
            try:
                code = _run(argv)
            except BaseException:
                _session.held.drop()
                raise
            _session.held.release()  # a Ctrl-C held back since the last run: the command stops here
            return code
    except KeyboardInterrupt as exc:  # before or between jobs, outside any trial
        interrupts.stay_deaf()
        print(f"{PROG}: interrupted; nothing is lost; resume with: {resume_command(argv)}", file=sys.stderr)
        return interrupts.exit_code(exc)
    finally:
        interrupts.restore(handlers)


def version() -> str:
    """What ``bapp-run --version`` prints: bapp's version, the model version and the commit."""
    from bapp import MODEL_VERSION, __version__
    from bapp.run.provenance import git_state

    commit, dirty = git_state()
    where = (f"git commit {commit[:12]}{' (with uncommitted changes)' if dirty else ''}" if commit
             else "git commit unknown (an installed package, not a git checkout)")
    return f"bapp {__version__}, model version {MODEL_VERSION}, {where}"


def _run(argv: list[str]) -> int:
    s = _session
    if "--version" in argv:  # Hydra's own flag would print Hydra's version
        print(version())
        return interrupts.OK
    if "--help" in argv or "-h" in argv:
        # every planner plug-in is tried now, so that the planner group lists only those that
        # load and the footer names the others with their reason
        registry.planner_problems()
    try:
        plan = sweep.compose_jobs(argv)
        if plan.note:
            print(plan.note, file=sys.stderr)
            s.notes.append(plan.note)
        problem = launchers.check(plan.launcher if plan.multirun else None, {j.workers for j in plan.jobs})
    except sweep.Refused as exc:
        problem = str(exc)
        if debug_enabled():
            print(full_traceback(exc), file=sys.stderr)
    if problem is not None:
        print(f"{PROG}: error: {problem}", file=sys.stderr)
        return BAD_INPUT
    remote = plan.multirun and not launchers.in_process(plan.launcher)
    s.in_process = not remote
    if remote:  # the launcher waits for the jobs in this process: Ctrl-C must reach it
        s.held.release()
    elif plan.jobs and plan.jobs[0].trials > 1 and not plan.dry:
        # the workers start (and load their kernels) while Hydra composes the job again
        runner.prestart_pool(plan.jobs[0].options, plan.jobs[0].workers)
    if remote and launchers.target(plan.launcher).endswith("submitit_launcher.SlurmLauncher"):
        from bapp.run import slurm  # submitit's SLURM launcher waits through bapp's wait (bapp.run.slurm)

        slurm.install()
    saved, sys.argv = sys.argv, [sys.argv[0] if sys.argv else PROG, *sweep.canonical(argv)]
    try:
        _task()
    except BrokenPipeError:  # `bapp-run --help | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return interrupts.OK
    except KeyboardInterrupt as exc:  # only reaches here from a launcher waiting for its jobs
        interrupts.stay_deaf()
        print(f"{PROG}: interrupted; jobs already submitted may still be running (SLURM: squeue, scancel); "
              f"finished trials are saved; resume with: {resume_command(argv)}", file=sys.stderr)
        return interrupts.exit_code(exc)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else FAILED)
        if s.interrupted:
            return s.exit_code
        if code:
            return max(code, s.exit_code)
    finally:
        sys.argv, s.in_process = saved, False
        runner.shutdown_pool(terminate=True)  # the workers kept across the jobs are idle now
    if remote:
        return _remote_outcome(argv, launchers.name(plan.launcher))
    if len(s.reports) > 1:
        print("\nsummary of the sweep:")
        _print_reports(s.reports)
    return s.exit_code


def _remote_outcome(argv: list[str], launcher: str) -> int:
    """Exit code and summary of a sweep whose jobs ran elsewhere, read from results_dir."""
    outcomes = sweep.sweep_outcome(argv)
    incomplete = [o for o in outcomes if o.missing]
    ended = _ended_jobs(outcomes)
    _sacct_note()
    for o in incomplete:
        if id(o) in ended:
            continue
        m = o.job.mission
        print(f"{PROG}: config {o.report.config_hash} (experiment={m.experiment} planner={m.planner.name} "
              f"lethality={m.lethality}): {o.missing} of {o.job.trials} trials missing in {o.job.results_dir} "
              "after the sweep; its job's log and failed-trials.log under hydra.sweep.dir say why", file=sys.stderr)
    if incomplete:
        print(f"{PROG}: {len(incomplete)} of {len(outcomes)} jobs of the sweep are incomplete; re-run the same "
              "command to compute only the missing trials", file=sys.stderr)
    print(f"\nsummary of the sweep (read from results_dir; {len(outcomes)} jobs ran through {launcher}):")
    _print_reports([o.report for o in outcomes], stored_only=True)
    return FAILED if incomplete or ended else interrupts.OK


def _ended_jobs(outcomes: list) -> dict:
    """One line on stderr for each SLURM job of the sweep that ended without a result
    (:data:`bapp.run.slurm.ENDED`); returns {id(outcome): record} for those matched to a config."""
    mod = sys.modules.get("bapp.run.slurm")
    records = list(getattr(mod, "ENDED", []) or [])
    if not records:
        return {}
    resume = resume_command(_session.argv)
    out = {}
    for r in records:  # the Hydra job number is the job's index in the sweep, as composed here
        o = outcomes[r.num] if 0 <= r.num < len(outcomes) else None
        if o is not None:
            out[id(o)] = r
            m = o.job.mission
            what = (f"config {o.report.config_hash} (experiment={m.experiment} planner={m.planner.name} "
                    f"lethality={m.lethality}): {o.missing} of {o.job.trials} trials missing")
        else:
            what = " ".join(r.overrides)
        hint = "; or raise hydra.launcher.timeout_min" if r.state == "TIMEOUT" else ""
        print(f"{PROG}: SLURM job {r.job_id} {r.reason}; {what}; resume with: {resume}{hint} (log: {r.log})",
              file=sys.stderr)
    mod.ENDED.clear()
    return out


def _sacct_note() -> None:
    """submitit's per-poll "Bypassing sacct error" warnings, dropped (bapp.run.slurm.BYPASSED), in one line."""
    mod = sys.modules.get("bapp.run.slurm")
    n = getattr(getattr(mod, "BYPASSED", None), "count", 0)
    if n:
        print(f"{PROG}: note: sacct failed {n} times while submitit polled it (no accounting on this cluster?); "
              "the jobs were followed through squeue and their result files instead", file=sys.stderr)
        mod.BYPASSED.count = 0
