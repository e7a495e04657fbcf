"""The schema of the whole config ``bapp-run`` composes, registered with Hydra.

:class:`AppConfig` is the mission (:class:`bapp.model.config.MissionConfig`) plus the run keys
of docs/model.md §9 and the runner and results options. Hydra types every key of ``conf/``
against it, so a misspelt key or a wrongly typed value is refused while composing;
:func:`bapp.run.sweep.build_job` then validates ranges.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field
from typing import List, Optional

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
    """Practical margins δ per metric of the verdicts (docs/model.md §13; bapp.verdicts.DEFAULT_MARGINS,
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


ENV_REWARDS = ("shannon", "behavioral")


@dataclass
class EnvConfig:
    """The learning environment's keys (bapp.env): its reward; not part of any trial's config hash."""

    reward: str = "shannon"  # the map entropy whose drop is the reward: shannon | behavioral
    alpha: float = 1.0  # alpha of the behavioral entropy (reward=behavioral); 1 = Shannon
    loss_cost: float = 0.0  # subtracted from the reward per robot lost (>= 0)

    def validate(self) -> "EnvConfig":
        if self.reward not in ENV_REWARDS:
            raise ConfigError(f"env.reward={self.reward!r}: must be one of {', '.join(ENV_REWARDS)}")
        for key, value, low in (("alpha", self.alpha, 0.0), ("loss_cost", self.loss_cost, 0.0)):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            if not ok or value < low or (key == "alpha" and value == 0):
                allowed = "a finite number > 0" if key == "alpha" else "a finite number >= 0"
                raise ConfigError(f"env.{key}={value!r}: must be {allowed}")
        return self


TRAIN_LOGS = ("csv", "tensorboard")


@dataclass
class TrainConfig:
    """bapp-train (bapp.env.train): MaskablePPO on the environment of the composed config."""

    steps: int = 200_000  # environment steps (robot moves) to train for, in all
    seed: int = 1000  # root seed of the training trials: keep it apart from `seed`, which verdicts use
    envs: int = 4  # environments stepped side by side (their lethalities cycle through train.lethality)
    lethality: Optional[List[float]] = None  # lethalities the training environments cycle through; null = lethality
    out: str = "outputs/train"  # checkpoint.zip, progress.csv, policy.npz, train.json, learning_curve.png
    resume: bool = True  # go on from <out>/checkpoint.zip when it is there
    log: str = "csv"  # csv | tensorboard (tensorboard needs the tensorboard package)
    checkpoint_every: int = 20_000  # steps between checkpoints
    learning_rate: float = 0.0003
    n_steps: int = 1024  # steps per environment between updates
    batch_size: int = 256
    gamma: float = 0.995  # discount per move (15 moves a round)
    ent_coef: float = 0.01
    progress: bool = True  # a progress bar on stderr

    def validate(self) -> "TrainConfig":
        for key in ("steps", "envs", "checkpoint_every", "n_steps", "batch_size"):
            v = getattr(self, key)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(f"train.{key}={v!r}: must be an integer >= 1")
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0):
            raise ConfigError(f"train.seed={self.seed!r}: must be an integer >= 0")
        if self.log not in TRAIN_LOGS:
            raise ConfigError(f"train.log={self.log!r}: must be one of {', '.join(TRAIN_LOGS)}")
        for key in ("learning_rate", "gamma", "ent_coef"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"train.{key}={v!r}: must be a finite number >= 0")
        if not self.gamma <= 1:
            raise ConfigError(f"train.gamma={self.gamma!r}: must be in [0, 1]")
        for i, lam in enumerate(self.lethality or []):
            if not (isinstance(lam, (int, float)) and 0 <= lam <= 1):
                raise ConfigError(f"train.lethality[{i}]={lam!r}: must be a probability in [0, 1]")
        return self


@dataclass
class AppConfig(MissionConfig):
    """Schema of the whole composed config: the mission keys plus the run keys (docs/model.md §9)."""

    trials: int = 5  # Monte Carlo trials, numbered from 0
    seed: int = 0  # root seed; trial i uses SeedSequence(seed, spawn_key=(i,))
    workers: Optional[int] = None  # worker processes; None = every CPU this process may use
    results_dir: str = "outputs/results"  # Parquet dataset directory
    runner: RunnerOptions = field(default_factory=RunnerOptions)
    results: ResultsOptions = field(default_factory=ResultsOptions)
    tune: TuneConfig = field(default_factory=TuneConfig)
    report: ReportConfig = field(default_factory=ReportConfig)
    decide: DecideConfig = field(default_factory=DecideConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    # typed by the chosen planner's config class, the option of the planner group (below)
    planner: PlannerConfig = field(default_factory=PlannerConfig)


ConfigStore.instance().store(name=SCHEMA_NAME, node=AppConfig)


# the `planner` group: one config per registered planner, its config class as schema, each
# loaded only when selected (bapp.run.planner_source)
planner_source.install()
