"""The schema of the whole config ``bapp-run`` composes, registered with Hydra.

:class:`AppConfig` is the mission (:class:`bapp.config.MissionConfig`) plus the run keys
of SPEC section 9 and the runner and results options. Hydra types every key of ``conf/``
against it, so a misspelt key or a wrongly typed value is refused while composing;
:func:`bapp.sweep.build_job` then validates ranges.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from hydra.core.config_store import ConfigStore

from .config import MissionConfig
from .runner import ResultsOptions, RunnerOptions

CONFIG_MODULE = "bapp.conf"
CONFIG_NAME = "config"
SCHEMA_NAME = "bapp_app_schema"
#: the run keys: how many trials and where they go, not what a trial computes
RUN_KEYS = ("trials", "seed", "workers", "results_dir")


@dataclass
class AppConfig(MissionConfig):
    """Schema of the whole composed config: the mission keys plus the run keys (SPEC section 9)."""

    trials: int = 5  # Monte Carlo trials, numbered from 0
    seed: int = 0  # root seed; trial i uses SeedSequence(seed, spawn_key=(i,))
    workers: Optional[int] = None  # worker processes; None = every CPU this process may use
    results_dir: str = "outputs/results"  # Parquet dataset directory
    runner: RunnerOptions = field(default_factory=RunnerOptions)
    results: ResultsOptions = field(default_factory=ResultsOptions)


ConfigStore.instance().store(name=SCHEMA_NAME, node=AppConfig)
