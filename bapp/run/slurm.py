"""Hydra's submitit SLURM launcher, with a wait that always ends.

submitit learns that a job has ended from its result file or from ``sacct``. A job that ends
without writing its result (cancelled with ``scancel``, killed at its time limit before
submitit's signal handler ran, lost with its node) leaves only ``sacct`` to say so, and on a
cluster without accounting ``sacct`` says nothing: submitit's launcher then waits forever,
warning on every poll ("Bypassing sacct error"). :func:`install` makes that launcher submit as
it does, then wait (:func:`wait`) on two things instead: each job's result file, and whether SLURM
still holds the job (``squeue``, which needs no accounting). A job that has left the queue
and has no result a grace period later is recorded in :data:`ENDED` (its id, its overrides,
the state SLURM last showed or ``sacct`` gives, if any) and the sweep goes on; ``bapp-run``
reports each such job in one line with the command that resumes, and exits 1.

A job that SLURM requeues (preemption, ``scontrol requeue``, submitit's own requeue on
``USR2``) stays in the queue, so the wait goes on; when it runs again, bapp's runner skips the
trials already in ``results_dir``.

Needs ``bapp[slurm]``; ``bapp-run`` calls :func:`install` before a sweep through
``hydra/launcher=submitit_slurm`` or ``atlas_slurm``. submitit's per-poll sacct warnings are
counted and dropped (:data:`BYPASSED`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence

from hydra.core.utils import JobReturn, JobStatus

log = logging.getLogger(__name__)

#: states in which SLURM still holds a job that may yet run or write its result
ALIVE = {"PENDING", "RUNNING", "CONFIGURING", "COMPLETING", "REQUEUED", "REQUEUE_FED", "REQUEUE_HOLD",
         "RESIZING", "SUSPENDED", "SIGNALING", "STAGE_OUT", "PREEMPTED", "RESV_DEL_HOLD", "SPECIAL_EXIT"}
#: seconds a job may be out of the queue (or in an ended state) before its result file counts as
#: missing: the file may reach a shared filesystem late (submitit itself waits 15 s)
GRACE_S = float(os.environ.get("BAPP_SLURM_GRACE_S", "20"))
POLL_S = (1.0, 10.0)  # the wait polls every second at first, then at most every 10 s


@dataclass
class Ended:
    """A job of the sweep that ended without its result (or whose result is an error)."""

    job_id: str
    num: int  # the Hydra job number: the job's index in the sweep
    overrides: list
    state: str  # the SLURM state (CANCELLED, TIMEOUT, NODE_FAIL, ...), or "unknown"
    reason: str  # one line: what is known of how it ended
    log: str  # its submitit log file


#: the jobs of this process's SLURM sweeps that ended without a result, in the order noticed
ENDED: list[Ended] = []


class _CountBypass(logging.Filter):
    """Drops submitit's per-poll "Bypassing sacct error" warnings, counting them."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def filter(self, record: logging.LogRecord) -> bool:
        if "Bypassing sacct error" in record.getMessage():
            self.count += 1
            return False
        return True


BYPASSED = _CountBypass()


def _squeue(ids: set[str]) -> Optional[dict[str, str]]:
    """{job id: state} of the given array jobs' tasks SLURM still knows; None when squeue fails."""
    try:
        p = subprocess.run(["squeue", "-h", "-r", "-t", "all", "-o", "%i|%T", "-j", ",".join(sorted(ids))],
                           capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if p.returncode != 0:
        if "Invalid job id" in p.stderr:  # none of them is known any more
            return {}
        return None
    out = {}
    for line in p.stdout.splitlines():
        jid, _, state = line.strip().partition("|")
        if jid:
            out[jid] = state.strip()
    return out


def _sacct_state(job_id: str) -> Optional[str]:
    """The state accounting gives for one job, or None (no accounting, no record)."""
    try:
        p = subprocess.run(["sacct", "-n", "-X", "-P", "-o", "State", "-j", job_id], capture_output=True, text=True,
                           timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    states = [s.split()[0] for s in p.stdout.splitlines() if s.strip()] if p.returncode == 0 else []
    return states[-1] if states else None


def _reason_of_error(text: str) -> tuple[str, str]:
    """(state, one line) for a job whose result is an error raised by submitit or the task."""
    if "timed-out" in text or "timed out" in text:
        return "TIMEOUT", "stopped at its time limit (hydra.launcher.timeout_min) before its trials were done"
    last = [line.strip() for line in text.strip().splitlines() if line.strip()]
    return "FAILED", f"failed: {last[-1][:200] if last else 'no error text'}"


def install() -> None:
    """Make submitit's SLURM launcher wait through :func:`wait` (in this process: the one that
    submits and waits; the jobs themselves never call ``launch``). Idempotent."""
    from hydra_plugins.hydra_submitit_launcher.submitit_launcher import SlurmLauncher

    if getattr(SlurmLauncher.launch, "_bapp", False):
        return
    SlurmLauncher.launch = _launch
    logging.getLogger("submitit").addFilter(BYPASSED)


def _launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
    """submitit's ``SlurmLauncher.launch`` (hydra-submitit-launcher 1.2), the same submission,
    with :func:`wait` in place of its ``[j.results()[0] for j in jobs]``."""
    import submitit
    from hydra.core.singleton import Singleton
    from hydra.core.utils import filter_overrides
    from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf

    assert self.config is not None
    params = self.params
    init_params = {"folder": params["submitit_folder"]}
    specific_init_keys = {"max_num_timeout"}
    init_params.update(**{f"{self._EXECUTOR}_{x}": y for x, y in params.items() if x in specific_init_keys})
    init_keys = specific_init_keys | {"submitit_folder"}
    executor = submitit.AutoExecutor(cluster=self._EXECUTOR, **init_params)
    baseparams = set(BaseQueueConf.__dataclass_fields__)
    executor.update_parameters(**{x if x in baseparams else f"{self._EXECUTOR}_{x}": y
                                  for x, y in params.items() if x not in init_keys})
    log.info(f"Submitit '{self._EXECUTOR}' sweep output dir : {self.config.hydra.sweep.dir}")
    sweep_dir = Path(str(self.config.hydra.sweep.dir))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    if "mode" in self.config.hydra.sweep:
        os.chmod(sweep_dir, mode=int(str(self.config.hydra.sweep.mode), 8))
    job_params: list[Any] = []
    for idx, overrides in enumerate(job_overrides):
        idx = initial_job_idx + idx
        log.info(f"\t#{idx} : {' '.join(filter_overrides(overrides))}")
        job_params.append((list(overrides), "hydra.sweep.dir", idx, f"job_id_for_{idx}", Singleton.get_state()))
    jobs = executor.map_array(self, *zip(*job_params))
    return wait(jobs, [list(o) for o in job_overrides], initial_job_idx)


_launch._bapp = True  # type: ignore[attr-defined]


def wait(jobs, overrides: list, first_num: int = 0) -> list[JobReturn]:
    """Each job's JobReturn once it has a result or has left SLURM's queue without one."""
    returns: dict[int, JobReturn] = {}
    gone_since: dict[int, float] = {}
    last_state: dict[int, str] = {}
    t0 = time.monotonic()
    while len(returns) < len(jobs):
        for i, job in enumerate(jobs):
            if i not in returns and job.paths.result_pickle.exists():
                returns[i] = _result(job, first_num + i, overrides[i])
        left = {i for i in range(len(jobs)) if i not in returns}
        if not left:
            break
        states = _squeue({jobs[i].job_id.split("_")[0] for i in left})
        now = time.monotonic()
        for i in left:
            if states is None:  # the controller did not answer: nothing is known, keep waiting
                continue
            state = states.get(jobs[i].job_id, "").split(" ")[0]
            if state:
                last_state[i] = state
            if state in ALIVE:
                gone_since.pop(i, None)
                continue
            since = gone_since.setdefault(i, now)
            if now - since >= GRACE_S and not jobs[i].paths.result_pickle.exists():
                returns[i] = _ended(jobs[i], first_num + i, overrides[i], state or last_state.get(i))
        elapsed = time.monotonic() - t0
        time.sleep(POLL_S[0] if elapsed < 60 else POLL_S[1])
    return [returns[i] for i in range(len(jobs))]


def _result(job, num: int, overrides: list) -> JobReturn:
    try:
        ret = job.results()[0]
    except Exception as exc:  # noqa: BLE001 - the job's result is an error: one record, the sweep goes on
        st, reason = _reason_of_error(str(exc))
        return _record(job, num, overrides, st, reason)
    if getattr(ret, "status", None) == JobStatus.FAILED:  # the task raised (e.g. submitit's timeout error)
        st, reason = _reason_of_error(f"{type(ret._return_value).__name__}: {ret._return_value}")
        return _record(job, num, overrides, st, reason)
    return ret


def _ended(job, num: int, overrides: list, state: Optional[str]) -> JobReturn:
    # an ended state squeue showed (CANCELLED, TIMEOUT, ...) names how it ended; one it showed
    # while the job was alive (RUNNING) does not
    known = _sacct_state(str(job.job_id)) or (state if state and state not in ALIVE else None)
    if known:
        reason = f"left the queue without a result (SLURM state {known})"
    else:
        reason = "left the queue without a result (SLURM no longer knows it, and there is no accounting to ask)"
    return _record(job, num, overrides, known or "unknown", reason)


def _record(job, num: int, overrides: list, state: str, reason: str) -> JobReturn:
    ENDED.append(Ended(str(job.job_id), num, list(overrides), state, reason, str(job.paths.stdout)))
    ret = JobReturn(overrides=list(overrides))
    ret.status = JobStatus.COMPLETED  # the sweep goes on; bapp-run reports it from ENDED
    ret.return_value = None
    return ret


# ---------------------------------------------------------------------- inside a SLURM job
class Preempted(KeyboardInterrupt):
    """SLURM's warning signal (``USR2``: preemption, or the time limit near) reached the job while
    its trials ran: the runner stops as on Ctrl-C, keeping every finished trial, then
    :func:`hand_over` lets submitit requeue the job or end it."""

    signum = signal.SIGUSR2


_SUBMITIT_HANDLER: list = []  # submitit's USR2 handler, while :func:`job_signals` holds it


def _submitit_handler():
    """submitit's USR2 handler when this process is a submitit SLURM job, else None."""
    h = signal.getsignal(signal.SIGUSR2)
    return h if getattr(getattr(h, "__func__", None), "__qualname__", "") == "SignalHandler.checkpoint_and_try_requeue" \
        else None


@contextlib.contextmanager
def job_signals():
    """Within this block a submitit job's USR2 raises :class:`Preempted` (elsewhere submitit's
    own handler raises its error inside whatever runs, e.g. a trial, which counted as one failed
    trial while the job went on). Outside a submitit job it does nothing."""
    h = _submitit_handler()
    if h is None:
        yield
        return

    def stop(signum, frame):
        raise Preempted()

    _SUBMITIT_HANDLER.append(h)
    signal.signal(signal.SIGUSR2, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGUSR2, h)


def hand_over(exc: BaseException) -> None:
    """After :class:`Preempted` (the finished trials are written): submitit's handler, which
    requeues the job (when preempted, or timed out with ``hydra.launcher.max_num_timeout`` left:
    the job runs again and resumes) and exits, or raises its error (timed out for good), which
    the job's result carries to ``bapp-run``. Any other interrupt: nothing."""
    if isinstance(exc, Preempted) and _SUBMITIT_HANDLER:
        _SUBMITIT_HANDLER.pop()(signal.SIGUSR2, None)
