"""What one run may ask of the machine: worker processes, planning threads, memory.

Each bound is checked while the command line is validated, before anything is written or
any trial starts (:func:`check`, called by :func:`bapp.run.sweep.build_job` and again by
:func:`bapp.run.runner.run`). The bounds depend only on the configuration and on the machine
(its CPUs and memory), never on what ``results_dir`` already holds: a key that is refused
is refused whether or not its trials are on disk.

* ``workers``: at most :data:`MAX_WORKERS_PER_CPU` worker processes per CPU this process may
  use (with Ray, which may reach other machines: at most :data:`MAX_RAY_WORKERS`). More only
  queue behind each other; ``workers=10000`` used to fork until the pool broke.
* ``runner.threads``: the planning threads of a trial, at most the CPUs, and with the trial
  processes running at once (``min(workers, trials)``) at most the CPUs in all.
* memory: the scratch of the beam search (``planner.beam_width``, times the searches that run
  at once), of the joint belief (``belief.exact_max``: 2^k layouts of a component are
  enumerated; ``belief.samples``: the Gibbs draws kept per cell; ``belief.mi_samples``: the
  posterior layouts behind the mutual information) and a trial's rows (``rounds`` x
  ``team.explorers``) must fit in the machine's memory (the physical memory, or the cgroup's
  limit when lower).

The estimates count the arrays the kernels allocate (bapp.model.search._beam_kernel and
bapp.joint); they are lower bounds of the true use, so a refusal is never a false alarm.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Optional

from bapp.model.config import ConfigError, MissionConfig

MAX_WORKERS_PER_CPU = 4
MAX_RAY_WORKERS = 4096


def cpus() -> int:
    """The number of CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@functools.lru_cache(maxsize=None)  # read once per process: every job of a sweep asks
def machine_memory() -> Optional[int]:
    """Bytes of memory this process may use: the physical memory, or the cgroup limit when it
    is lower; None when neither can be read."""
    found = []
    try:
        found.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        pass
    for limit in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(limit).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) > 0:
            found.append(int(text))
    return min(found) if found else None


def beam_bytes(beam_width: int, path_length: int, moves: int) -> int:
    """Scratch of one beam search: the beams (2 x W x T cells), the tie-break noise (T x W x K),
    and per candidate (W x K) its parent, cell, hash, score, sort key and three running sums."""
    w, t, k = int(beam_width), int(path_length), int(moves)
    return 8 * w * (k * t + 2 * t + 8 * k + 5)


def joint_bytes(mission: MissionConfig) -> dict[str, int]:
    """Scratch of the joint belief, by the key that sets it: ``belief.exact_max``, the 2^k
    log-weights of the largest component it enumerates; ``belief.samples``, the Gibbs draws
    of a larger one (samples x cells: a float and a byte each). Empty without a joint belief."""
    b = mission.belief
    if b.model != "joint" and not b.track_joint:
        return {}
    cells = mission.grid.rows * mission.grid.cols - 1  # the base is known
    out = {"belief.exact_max": 8 * (1 << min(int(b.exact_max), max(cells, 0)))}
    if cells > b.exact_max:
        out["belief.samples"] = 9 * int(b.samples) * cells
    if getattr(mission.planner, "objective", None) == "mutual_info":  # the posterior layouts behind it
        out["belief.mi_samples"] = int(b.mi_samples) * (cells + 1)
    return out


#: bytes a result row takes at the least while its trial runs (a dict of some 30 values)
ROW_BYTES = 1024


def rows_bytes(mission: MissionConfig) -> int:
    """The rows one trial holds before they are written: one per robot and round."""
    return mission.team.explorers * mission.rounds * (ROW_BYTES + 8 * mission.effective_path_length)


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"


def check(mission: MissionConfig, trials: int, workers: Optional[int], executor: str = "local",
          threads: Optional[int] = None, n_cpus: Optional[int] = None, memory: Optional[int] = None) -> None:
    """Raise ConfigError (one line: the key, the value, what is allowed) when the run asks for
    more processes, threads or memory than the bounds of this module allow."""
    n_cpus = cpus() if n_cpus is None else n_cpus
    memory = machine_memory() if memory is None else memory
    if workers is not None:
        cap = MAX_RAY_WORKERS if executor == "ray" else MAX_WORKERS_PER_CPU * n_cpus
        where = "with runner.executor=ray" if executor == "ray" else \
            f"{MAX_WORKERS_PER_CPU} per CPU, and this process may use {n_cpus}"
        if workers > cap:
            raise ConfigError(f"workers={workers}: too many worker processes; allowed: an integer in [1, {cap}] "
                              f"({where}), or null for one per CPU")
    procs = min(n_cpus if workers is None else workers, trials)
    if threads is not None:
        if threads > n_cpus:
            raise ConfigError(f"runner.threads={threads}: more threads than the {n_cpus} CPUs; "
                              f"allowed: an integer in [1, {n_cpus}], or null for 1")
        if executor == "local" and procs * threads > n_cpus:
            raise ConfigError(f"runner.threads={threads} with workers={workers if workers is not None else 'null'}: "
                              f"{procs} trial processes x {threads} threads exceed the {n_cpus} CPUs; "
                              f"allowed: min(workers, trials) x runner.threads <= {n_cpus}")
    if not memory:
        return
    at_once = (procs if executor == "local" else 1) * (threads or 1)
    beam_width = getattr(mission.planner, "beam_width", None)
    if isinstance(beam_width, int) and not isinstance(beam_width, bool):
        moves = 8 + bool(mission.grid.allow_stay)
        t = mission.effective_path_length
        per = beam_bytes(beam_width, t, moves)
        if per * at_once > memory:
            most = max(1, memory // (at_once * beam_bytes(1, t, moves)))
            raise ConfigError(
                f"planner.beam_width={beam_width}: the beam search would need about {_size(per * at_once)} "
                f"({at_once} at once, path_length {t}), more than this machine's {_size(memory)}; "
                f"allowed: planner.beam_width <= {most:,} here")
    copies = procs if executor == "local" else 1
    if rows_bytes(mission) * copies > memory:
        t = mission.team
        raise ConfigError(f"rounds={mission.rounds} with team.explorers={t.explorers}: a trial's "
                          f"{t.explorers * mission.rounds:,} rows would need about {_size(rows_bytes(mission) * copies)} "
                          f"({copies} trials at once), more than this machine's {_size(memory)}; "
                          "allowed: fewer rounds or explorers")
    for key, per in joint_bytes(mission).items():
        if per * copies > memory:
            value = getattr(mission.belief, key.split(".")[1])
            raise ConfigError(f"{key}={value}: the joint belief would need about {_size(per * copies)} "
                              f"({copies} trial processes at once), more than this machine's {_size(memory)}; "
                              f"allowed: a smaller {key} (or fewer workers)")
