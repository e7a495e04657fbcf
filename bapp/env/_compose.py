"""The overrides of an environment, composed and validated by bapp-run's own code.

``compose(["lethality=0.7", "experiment=fig3"])`` is what ``bapp-run lethality=0.7
experiment=fig3`` would run, refused with bapp-run's one-line message (as a ValueError) when
bapp-run would refuse it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from bapp.run.appconfig import EnvConfig
from bapp.model.config import MissionConfig
from bapp.run.errors import PROG


class OverrideError(ValueError):
    """An override bapp-run refuses; the message is bapp-run's one line."""


@dataclass(frozen=True)
class Composed:
    mission: MissionConfig
    seed: int  # the root seed bapp-run's trials of this config use
    hazard_map: Any  # the map of world.hazard=file, else None
    env: EnvConfig
    overrides: tuple


def compose(overrides: Sequence[str] = ()) -> Composed:
    from bapp.run import sweep

    if isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides):
        raise OverrideError(f"overrides={overrides!r}: must be a list of override strings such as "
                            "['lethality=0.7', 'experiment=fig3']")
    lines = [str(o) for o in overrides]
    if any(o.startswith("-") for o in lines):
        bad = next(o for o in lines if o.startswith("-"))
        raise OverrideError(f"{bad}: not an override; allowed: key=value strings (no bapp-run flags)")
    try:
        plan = sweep.compose_jobs(lines, check_dirs=False)
    except sweep.Refused as exc:
        raise OverrideError(f"{PROG}: error: {exc}") from None  # the line bapp-run prints
    if len(plan.jobs) != 1:
        raise OverrideError(f"overrides={lines!r}: compose to {len(plan.jobs)} jobs; an environment runs one "
                            "config (give single values, no sweep)")
    job = plan.jobs[0]
    return Composed(job.mission, int(job.seed), job.hazard_map, job.env, tuple(lines))
