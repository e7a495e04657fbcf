"""The schema of the whole config ``bapp-run`` composes, registered with Hydra.

:class:`AppConfig` is the mission (:class:`bapp.model.config.MissionConfig`) plus the run keys
of SPEC section 9 and the runner and results options. Hydra types every key of ``conf/``
against it, so a misspelt key or a wrongly typed value is refused while composing;
:func:`bapp.run.sweep.build_job` then validates ranges.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field
from typing import Optional

from hydra.core.config_store import ConfigStore

from bapp.run import planner_source
from bapp.model.config import ConfigError, MissionConfig, PlannerConfig
from bapp.run.runner import ResultsOptions, RunnerOptions
from bapp.run.schema import TUNE_OBJECTIVES

CONFIG_MODULE = "bapp.conf"
CONFIG_NAME = "config"
SCHEMA_NAME = "bapp_app_schema"
#: the run keys: how many trials and where they go, not what a trial computes
RUN_KEYS = ("trials", "seed", "workers", "results_dir")


@dataclass
class TuneConfig:
    """What ``bapp-run`` returns to a Hydra sweeper that minimises (Optuna): nothing by default."""

    objective: Optional[str] = None  # null | entropy_auc | final_entropy | robots_lost | weighted
    weight: float = 1.0  # weighted = entropy_auc + weight * robots lost / robots deployed

    def validate(self) -> "TuneConfig":
        if self.objective is not None and self.objective not in TUNE_OBJECTIVES:
            raise ConfigError(f"tune.objective={self.objective!r}: must be null or one of {', '.join(TUNE_OBJECTIVES)}")
        if not isinstance(self.weight, (int, float)) or isinstance(self.weight, bool) or not 0 <= self.weight < math.inf:
            raise ConfigError(f"tune.weight={self.weight!r}: must be a finite number >= 0")
        return self


@dataclass
class MarginsConfig:
    """Practical margins δ per metric of the verdicts (SPEC 13; bapp.verdicts.DEFAULT_MARGINS,
    docs/model.md "Practical margins"). rounds_to_half is a share of the rounds run."""

    auc_entropy: float = 0.01
    final_entropy: float = 0.01
    robots_lost: float = 1.0
    rounds_to_half: float = 0.05


@dataclass
class ReportConfig:
    """How the report and bapp-decide read a comparison; not part of any trial's config hash."""

    margins: MarginsConfig = field(default_factory=MarginsConfig)


@dataclass
class DecideConfig:
    """bapp-decide: trials in batches until every comparison is decided (bapp.figures.decide)."""

    max_trials: int = 400  # trials per configuration at most (the last look)
    first_trials: Optional[int] = None  # the first look; null = the preset's trials
    out: Optional[str] = None  # REPORT.md + verdicts.json go here; null = outputs/decide/<experiment>


@dataclass
class AppConfig(MissionConfig):
    """Schema of the whole composed config: the mission keys plus the run keys (SPEC section 9)."""

    trials: int = 5  # Monte Carlo trials, numbered from 0
    seed: int = 0  # root seed; trial i uses SeedSequence(seed, spawn_key=(i,))
    workers: Optional[int] = None  # worker processes; None = every CPU this process may use
    results_dir: str = "outputs/results"  # Parquet dataset directory
    runner: RunnerOptions = field(default_factory=RunnerOptions)
    results: ResultsOptions = field(default_factory=ResultsOptions)
    tune: TuneConfig = field(default_factory=TuneConfig)
    report: ReportConfig = field(default_factory=ReportConfig)
    decide: DecideConfig = field(default_factory=DecideConfig)
    # typed by the chosen planner's config class, the option of the planner group (below)
    planner: PlannerConfig = field(default_factory=PlannerConfig)


ConfigStore.instance().store(name=SCHEMA_NAME, node=AppConfig)


# the `planner` group: one config per registered planner, its config class as schema, each
# loaded only when selected (bapp.run.planner_source)
planner_source.install()
