"""A trial function for the worker benchmark: ``bapp.model.mission.simulate``, plus one line per
trial (pid, trial, start, end in wall-clock seconds) appended to the file named by
``BAPP_BENCH_TIMELINE``.

The records are those of ``simulate``; only the config hash differs (it includes the trial
function). The timeline splits a run's wall time into trial time, start-up, the idle tail of
the worker that finished first, and shut-down, and gives the mean trial time with one and
with two workers busy, which is what bounds the speed-up on a given machine.
"""

from __future__ import annotations

import os
import time


def simulate(cfg, seed, trial, **kwargs):
    from bapp.model.mission import simulate as real

    start = time.time()
    records = real(cfg, seed, trial, **kwargs)
    end = time.time()
    path = os.environ.get("BAPP_BENCH_TIMELINE")
    if path:
        with open(path, "a") as fh:  # one short write per trial: O_APPEND keeps lines whole
            fh.write(f"{os.getpid()} {trial} {start:.6f} {end:.6f}\n")
    return records


def warm_up():
    from bapp.model.mission import warm_up as real

    real()
