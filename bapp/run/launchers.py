"""What ``bapp-run -m`` needs to know about the Hydra launcher that will run the sweep's jobs.

Hydra's basic launcher runs the jobs one after the other in the ``bapp-run`` process; the
submitit launchers (``hydra/launcher=submitit_slurm`` / ``submitit_local``, ``pip install
'bapp[slurm]'``) run each job as a SLURM job or a local subprocess, and the joblib launcher
(``hydra/launcher=joblib``, ``bapp[joblib]``) in a pool of loky worker processes. Jobs that
run elsewhere share nothing with ``bapp-run`` but ``results_dir``; :mod:`bapp.cli` reads the
outcome from there. This module only inspects the composed ``hydra.launcher`` config (plain
dict, before anything starts): which kind it is, and the one-line notes or refusals for
settings that would waste the machine.
"""

from __future__ import annotations

import shutil
import sys
from typing import Iterable, Optional

BASIC = "hydra._internal.core_plugins.basic_launcher.BasicLauncher"
PROG = "bapp-run"

#: launcher (or sweeper) option -> the bapp extra that installs its Hydra plugin
EXTRAS = {"submitit_slurm": "slurm", "submitit_local": "slurm", "atlas_slurm": "slurm", "joblib": "joblib",
          "optuna": "tune"}


def target(cfg: Optional[dict]) -> str:
    return str((cfg or {}).get("_target_") or BASIC)


def in_process(cfg: Optional[dict]) -> bool:
    """True when the launcher runs the jobs inside this process (Hydra's basic launcher)."""
    return target(cfg) == BASIC


def name(cfg: Optional[dict]) -> str:
    t = target(cfg)
    if t == BASIC:
        return "the basic launcher"
    if "submitit" in t:
        return f"hydra/launcher=submitit_{'slurm' if t.endswith('SlurmLauncher') else 'local'}"
    if "joblib" in t:
        return "hydra/launcher=joblib"
    return t


def missing_plugin_hint(option: str) -> str:
    """``"; pip install 'bapp[slurm]'"`` for a launcher option whose plugin is not installed."""
    extra = EXTRAS.get(option)
    return f"; for {option}: pip install 'bapp[{extra}]'" if extra else ""


def _cpus() -> int:
    from bapp.run.runner import default_workers

    return default_workers()


def check(cfg: Optional[dict], workers: Iterable[Optional[int]], err=None) -> Optional[str]:
    """Notes (printed on ``err``) and refusals (returned, one line) for the launcher of a sweep.

    ``cfg`` is the composed ``hydra.launcher`` (None when not a multirun), ``workers`` the
    ``workers`` values of the sweep's jobs. The notes name the key,
    its value and what to set instead; the refusal is a SLURM launcher where there is no SLURM.
    """
    err = err if err is not None else sys.stderr
    if cfg is None or in_process(cfg):
        return None
    t = target(cfg)
    ws = set(workers)
    if t.endswith("SlurmLauncher"):
        if shutil.which("srun") is None:  # submitit's own test; it would raise a bare RuntimeError later
            return (f"{name(cfg)}: no SLURM here (`srun` is not on PATH); run it on a SLURM login node, "
                    "or use hydra/launcher=submitit_local (the same launcher, local processes) or the basic "
                    "launcher (no hydra/launcher override) on this machine")
        cpt = cfg.get("cpus_per_task")
        if cpt is None:
            print(f"{PROG}: note: hydra.launcher.cpus_per_task is not set, so SLURM gives each job one CPU "
                  "and its trials run one at a time; set hydra.launcher.cpus_per_task=N (with workers=N or "
                  "null, which means every CPU SLURM gave the job)", file=err)
        elif isinstance(cpt, int) and any(w is not None and w > cpt for w in ws):
            print(f"{PROG}: note: workers={max(w for w in ws if w is not None)} exceeds "
                  f"hydra.launcher.cpus_per_task={cpt}: the worker processes would share {cpt} CPUs; "
                  "set workers=null to use exactly the CPUs of the job", file=err)
    elif "joblib" in t:
        cpus = _cpus()
        n_jobs = cfg.get("n_jobs", -1)
        jobs = cpus + 1 + n_jobs if isinstance(n_jobs, int) and n_jobs < 0 else n_jobs
        per_job = max((cpus if w is None else w) for w in ws) if ws else cpus
        if isinstance(jobs, int) and jobs * per_job > cpus:
            print(f"{PROG}: note: hydra/launcher=joblib runs up to {jobs} jobs at once (hydra.launcher.n_jobs="
                  f"{n_jobs}), each with {per_job} worker processes: {jobs * per_job} processes on {cpus} CPUs; "
                  "choose hydra.launcher.n_jobs x workers <= the CPU count", file=err)
    return None
