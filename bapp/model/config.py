"""Typed, validated parameters of one mission (one Monte Carlo trial).

These plain dataclasses are the contract between the experiment layer (Hydra, in
``bapp.cli``) and the simulation core. They know nothing of Hydra or files: the CLI
registers them as structured-config schemas and turns the composed config into a
:class:`MissionConfig`; the core only ever sees a validated ``MissionConfig``.

Every default here is the default of ``docs/model.md`` (section numbers in the comments), and the
only place it is written: the YAML files of ``conf/`` document keys but repeat no planner
default. A planner's keys are its own config class (:class:`PlannerConfig` and one subclass
per planner, tied to it by :func:`bapp.model.registry.register_planner`), which checks them.
:func:`MissionConfig.validate` raises :class:`ConfigError` naming the key, the value and what
is allowed, so a bad value is refused before any trial starts.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, List, Optional

from bapp.model import registry
from bapp.model.base import ConfigError, PlannerConfig  # noqa: F401  (re-exported: bapp.model.config.ConfigError)

OBJECTIVES = ("shannon", "be_prior", "be_literal")  # the behavioural objectives of SIG and TID (docs/model.md §4)
STD_ITP_OBJECTIVES = ("shannon", "mutual_info")  # mutual_info: under belief.model=joint only (docs/model.md §11)
BELIEF_MODELS = ("mean_field", "joint")  # the built-in ones; bapp.model.beliefs.belief_names() adds plug-ins
HAZARD_MODELS = ("bernoulli", "clusters", "file")
FAILURE_MODELS = ("per_step", "per_path")  # how a robot malfunctions (docs/model.md §1, 10); as bapp.belief.FAILURE_MODELS
SELECTIONS = ("shannon", "own")
PARTITIONS = ("none", "radial", "entropy_balanced")
ALPHA_SCHEDULES = ("loss", "fixed")
RELOCATION_SCORES = ("all_sectors", "nonempty")  # bapp.model.team.relocation_score (docs/model.md §7)
# sanity bounds: far beyond any experiment of the paper, small enough that a typo
# (rounds=10**18) is refused instead of running for ever or exhausting memory
MAX_CELLS = 1_000_000
MAX_ROUNDS = 1_000_000
MAX_PATH = 10_000




@dataclass
class GridConfig:
    rows: int = 10  # grid height in cells (docs/model.md §1)
    cols: int = 10  # grid width in cells (docs/model.md §1)
    base: Optional[List[int]] = None  # initial base cell [row, col]; None = centre (rows//2, cols//2)
    allow_stay: bool = False  # add the stay move to the 8 neighbour moves (docs/model.md §1)
    allow_revisit: bool = False  # paths may revisit cells (docs/model.md §5); off = self-avoiding


@dataclass
class WorldConfig:
    hazard: str = "bernoulli"  # ground-truth model: bernoulli | clusters | file (docs/model.md §1)
    density: float = 0.2  # bernoulli: P(cell is a hazard) (docs/model.md §1; unstated in the paper)
    count: int = 3  # clusters: number of disc-shaped blobs
    radius: float = 1.5  # clusters: blob radius in cells
    file: Optional[str] = None  # file: path of a CSV/NPY 0/1 map (read by the CLI, not the core)
    # per-cell lethality drawn uniformly from [lethality_low, lethality_high] when both are set;
    # otherwise every hazard has the scalar `lethality` of the mission (docs/model.md §1)
    lethality_low: Optional[float] = None
    lethality_high: Optional[float] = None
    # does the planner (and the belief update) know each cell's lethality? false = it assumes
    # the mean (lethality_low + lethality_high) / 2 everywhere (bapp's choice; docs/model.md)
    lethality_known: bool = True
    # how a robot malfunctions: per_step = with gamma on every step onto a safe cell (docs/model.md §1);
    # per_path = at most once per deployment, with gamma, wherever it goes (docs/model.md §10). The belief
    # update and every objective use the same model as the world.
    failure_model: str = "per_step"


@dataclass
class RobotsConfig:
    explorer_malfunction: float = 0.10  # per-step failure rate gamma of a disposable explorer (docs/model.md §1)
    hifi_malfunction: float = 0.01  # per-step failure rate gamma of a high-fidelity robot (docs/model.md §1)


@dataclass
class BeliefConfig:
    # initial P(hazard) of every cell but the base (docs/model.md §2), or the word "density": the
    # world's hazard density (world.hazard=bernoulli only) (docs/model.md §10)
    prior: Any = 0.5
    # belief the planners see: mean_field (docs/model.md §2) | joint (exact posterior, docs/model.md §11) | a plug-in's name
    model: str = "mean_field"
    # a second model kept beside it, fed the same outcomes, changing no decision; adds its
    # columns (bapp.model.beliefs.MissionBeliefs). null = none
    track: Optional[str] = None
    # docs/model.md §11's spelling: track=joint (under model=joint: track=mean_field)
    track_joint: bool = False
    exact_max: int = 20  # joint: components of at most this many cells are enumerated exactly (docs/model.md §11)
    samples: int = 500  # joint: Gibbs sweeps kept per round of the chains, split between them (docs/model.md §11)
    burn_in: int = 50  # joint: Gibbs sweeps discarded at the start of each chain (docs/model.md §11)
    thin: int = 1  # joint: keep every thin-th Gibbs sweep (docs/model.md §11)
    chains: int = 4  # joint: independent Gibbs chains; their split R-hat diagnoses convergence (docs/model.md)
    tolerance: float = 0.003  # joint: the chains go on while a cell's Monte Carlo standard error exceeds this
    max_samples: int = 20000  # joint: the sweep limit, Gibbs sweeps kept per posterior over all chains
    mi_samples: int = 128  # joint posterior samples behind the mutual_info objective (docs/model.md §11)
    # what the planner and the belief update *assume* (mismatch studies, docs/model.md §10); null = the
    # world's values. lethality: one scalar lambda for every cell (replaces the model
    # lethality of world.lethality_known); malfunction: the explorers' gamma only, the hifi
    # robot keeps robots.hifi_malfunction (docs/model.md). The world keeps its own values.
    lethality: Optional[float] = None
    malfunction: Optional[float] = None


@dataclass
class RandomConfig(PlannerConfig):
    """Random baseline (docs/model.md §6): it reads no key."""

    name: str = "random"


@dataclass
class BeamConfig(PlannerConfig):
    """The key of every planner that plans by beam search."""

    beam_width: int = 64  # partial paths kept per step of the forward search (docs/model.md §5)

    def validate(self, prefix: str = "planner") -> "BeamConfig":
        super().validate(prefix)
        _int(self.beam_width, f"{prefix}.beam_width", 1)
        return self


@dataclass
class StdItpConfig(BeamConfig):
    """Std-ITP (docs/model.md §6): beam search on the expected drop of Shannon map entropy, or on the
    exact mutual information of the path outcome under the joint belief (docs/model.md §11)."""

    name: str = "std_itp"
    objective: str = "shannon"  # shannon | mutual_info (needs belief.model=joint) (docs/model.md §4, 11)

    def validate(self, prefix: str = "planner") -> "StdItpConfig":
        super().validate(prefix)
        _choice(self.objective, f"{prefix}.objective", STD_ITP_OBJECTIVES)
        return self


@dataclass
class SweepConfig(BeamConfig):
    """The keys of the planners that plan one path per alpha and deploy the best (SIG, TID)."""

    objective: str = "be_prior"  # behavioural objective: be_prior | be_literal | shannon (docs/model.md §4)
    selection: str = "shannon"  # score that picks among the per-alpha paths: shannon | own (docs/model.md §6)

    def validate(self, prefix: str = "planner") -> "SweepConfig":
        super().validate(prefix)
        _choice(self.objective, f"{prefix}.objective", OBJECTIVES)
        _choice(self.selection, f"{prefix}.selection", SELECTIONS)
        return self


@dataclass
class SigConfig(SweepConfig):
    """BAPP-SIG, paper Alg. 1 (docs/model.md §6): alpha-hat = alpha_min + (alpha_max - alpha_min) r_lost / r_total,
    then one path per alpha of {alpha-hat - epsilon, ..., alpha-hat + epsilon} in steps of delta."""

    name: str = "sig"
    alpha_min: float = 0.3  # alpha-hat when no robot has been lost yet (docs/model.md §6)
    alpha_max: float = 1.5  # alpha-hat when every robot of the pool has been lost (docs/model.md §6)
    epsilon: float = 0.2  # half-width of the sweep around alpha-hat (docs/model.md §6)
    delta: float = 0.1  # step of the sweep (docs/model.md §6)
    alpha_floor: float = 0.05  # sweep values are clipped to >= alpha_floor (docs/model.md §6)
    alpha_schedule: str = "loss"  # loss = alpha-hat follows the losses; fixed = stays at alpha_min (ablation)

    def validate(self, prefix: str = "planner") -> "SigConfig":
        super().validate(prefix)
        for key in ("alpha_min", "alpha_max", "alpha_floor"):
            _num(getattr(self, key), f"{prefix}.{key}", 0.0, None, open_left=True)
        if self.alpha_min > self.alpha_max:
            raise ConfigError(f"{prefix}.alpha_min={self.alpha_min}: must be <= {prefix}.alpha_max={self.alpha_max}")
        _num(self.epsilon, f"{prefix}.epsilon", 0.0, None)
        _num(self.delta, f"{prefix}.delta", 0.0, None, open_left=True)
        if self.epsilon / self.delta > 1000:
            raise ConfigError(
                f"{prefix}.delta={self.delta}: the sweep 2*epsilon/delta would have over 2000 values; "
                "allowed: delta >= epsilon/1000"
            )
        _choice(self.alpha_schedule, f"{prefix}.alpha_schedule", ALPHA_SCHEDULES)
        return self


@dataclass
class TidConfig(SweepConfig):
    """BAPP-TID (docs/model.md §6): a broad alpha sweep plus entropy-triggered high-fidelity deployments.

    With H_k the normalised map entropy after deployment k and dH = H_{d-1-tau} - H_{d-1},
    deployment d uses a high-fidelity robot when d <= d_T and dH < theta_early, or when
    d > d_T and dH < max(eps_min, eps_max - kappa * d).
    """

    name: str = "tid"
    alphas: List[float] = field(default_factory=lambda: [0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0])  # (docs/model.md §6)
    tau: int = 3  # window (deployments) of the entropy-progress test (docs/model.md §6)
    d_T: int = 20  # last deployment of the early phase (docs/model.md §6)
    theta_early: float = 0.01  # early-phase threshold on the entropy drop (docs/model.md §6)
    eps_max: float = 0.01  # the late-phase threshold starts here ... (docs/model.md §6)
    eps_min: float = 0.002  # ... never goes below this ... (docs/model.md §6)
    kappa: float = 1e-4  # ... and falls by kappa per deployment (docs/model.md §6)
    trigger: bool = True  # entropy-triggered high-fidelity deployments on/off (ablation)

    def validate(self, prefix: str = "planner") -> "TidConfig":
        super().validate(prefix)
        if len(self.alphas) == 0:
            raise ConfigError(f"{prefix}.alphas=[]: must hold at least one alpha > 0")
        for i, a in enumerate(self.alphas):
            _num(a, f"{prefix}.alphas[{i}]", 0.0, None, open_left=True)
        _int(self.tau, f"{prefix}.tau", 1)
        _int(self.d_T, f"{prefix}.d_T", 0)
        for key in ("theta_early", "eps_max", "eps_min", "kappa"):
            _num(getattr(self, key), f"{prefix}.{key}", 0.0, None)
        _bool(self.trigger, f"{prefix}.trigger")
        return self


@dataclass
class TeamConfig:
    explorers: int = 1  # robots deployed per round (docs/model.md §7)
    hifi_pool: int = 20  # high-fidelity robots available to the TID trigger (docs/model.md §6)
    # false: every triggered deployment uses up one robot of the pool; true: a high-fidelity
    # robot that returns goes back to the pool (bapp's choice; docs/model.md)
    hifi_reusable: bool = False
    pool: Optional[int] = None  # r_total for SIG; None = explorers * rounds (docs/model.md §7)
    partition: str = "radial"  # none | radial | entropy_balanced (docs/model.md §7)
    partition_offset: float = 0.0  # angle (radians) where the first sector starts
    relocate: bool = False  # mobile base relocation (paper Alg. 2, docs/model.md §7)
    relocate_every: int = 5  # rounds between relocations
    search_radius: int = 3  # r_s: Chebyshev radius of candidate base cells
    explore_radius: float = 8.0  # r_e: Euclidean radius of the entropy score
    tau_safe: float = 0.3  # candidate base cells need belief < tau_safe
    # all_sectors: a candidate's score is the mean over all n sectors, an empty one counting 0;
    # nonempty: over the non-empty sectors only (drives the base to the map edge) (docs/model.md §7)
    relocation_score: str = "all_sectors"


@dataclass
class BudgetConfig:
    # total steps per round (n * T); when set, path_length = energy // team.explorers (fig5b)
    energy: Optional[int] = None


@dataclass
class MissionConfig:
    experiment: str = "default"  # name written into every record
    lethality: float = 0.9  # P(robot fails | steps on a hazard) (docs/model.md §1)
    path_length: int = 15  # T, cells per path after leaving the base (docs/model.md §1)
    rounds: int = 100  # rounds (deployments of the whole team) per trial (docs/model.md §7)
    grid: GridConfig = field(default_factory=GridConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    robots: RobotsConfig = field(default_factory=RobotsConfig)
    belief: BeliefConfig = field(default_factory=BeliefConfig)
    planner: PlannerConfig = field(default_factory=SigConfig)  # the config class of planner.name
    team: TeamConfig = field(default_factory=TeamConfig)
    budget: BudgetConfig = field(default_factory=BudgetConfig)

    # ------------------------------------------------------------------ derived values
    @property
    def effective_path_length(self) -> int:
        """T actually used: the energy budget split over the team when a budget is set."""
        if self.budget.energy is not None:
            return self.budget.energy // self.team.explorers
        return self.path_length

    @property
    def base_cell(self) -> tuple[int, int]:
        if self.grid.base is None:
            return (self.grid.rows // 2, self.grid.cols // 2)
        return (int(self.grid.base[0]), int(self.grid.base[1]))

    @property
    def prior(self) -> float:
        """The initial P(hazard) of every cell but the base: belief.prior, or world.density."""
        return float(self.world.density if self.belief.prior == "density" else self.belief.prior)

    @property
    def tracked_model(self) -> Optional[str]:
        """The belief model kept beside the planners' one: belief.track, or the one
        belief.track_joint names (the joint, or the mean-field one under model=joint)."""
        b = self.belief
        if b.track is not None:
            return b.track
        return self.tracked_model_of_track_joint() if b.track_joint is True else None

    @property
    def robot_pool(self) -> int:
        """r_total of BAPP-SIG."""
        return self.team.pool if self.team.pool is not None else self.team.explorers * self.rounds

    def tracked_model_of_track_joint(self) -> str:
        return "mean_field" if self.belief.model == "joint" else "joint"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "MissionConfig":
        """Build from a nested dict (unknown keys are an error), then validate."""
        sub = {
            "grid": GridConfig,
            "world": WorldConfig,
            "robots": RobotsConfig,
            "belief": BeliefConfig,
            "team": TeamConfig,
            "budget": BudgetConfig,
        }
        kwargs: dict[str, Any] = {}
        names = {f.name for f in dataclasses.fields(cls)}
        for key, value in data.items():
            if key not in names:
                raise ConfigError(f"{key}: unknown key; allowed: {', '.join(sorted(names))}{did_you_mean(key, names)}")
            if key == "planner":
                kwargs[key] = planner_config(value)
            elif key in sub:
                kwargs[key] = build_section(sub[key], value, key)
            else:
                kwargs[key] = value
        cfg = cls(**kwargs)
        cfg.validate()
        return cfg

    # ------------------------------------------------------------------ validation
    def validate(self) -> "MissionConfig":
        """Raise ConfigError on the first out-of-range value; return self when all is well."""
        _str(self.experiment, "experiment")
        _prob(self.lethality, "lethality")
        _int(self.path_length, "path_length", 1, MAX_PATH)
        _int(self.rounds, "rounds", 1, MAX_ROUNDS)

        g = self.grid
        _int(g.rows, "grid.rows", 1)
        _int(g.cols, "grid.cols", 1)
        if g.rows * g.cols > MAX_CELLS:
            raise ConfigError(
                f"grid.rows x grid.cols={g.rows}x{g.cols}: must hold at most {MAX_CELLS:,} cells"
            )
        if g.rows * g.cols < 2:
            raise ConfigError(
                f"grid.rows x grid.cols={g.rows}x{g.cols}: must hold at least 2 cells (one is the base)"
            )
        if g.base is not None:
            if len(g.base) != 2:
                raise ConfigError(f"grid.base={list(g.base)}: must be [row, col] or null")
            r, c = g.base
            _int(r, "grid.base[0]", 0, g.rows - 1)
            _int(c, "grid.base[1]", 0, g.cols - 1)
        _bool(g.allow_stay, "grid.allow_stay")
        _bool(g.allow_revisit, "grid.allow_revisit")

        w = self.world
        _choice(w.hazard, "world.hazard", HAZARD_MODELS)
        _prob(w.density, "world.density")
        _int(w.count, "world.count", 0)
        _num(w.radius, "world.radius", 0.0, None)
        if w.hazard == "file" and not w.file:
            raise ConfigError("world.file=null: world.hazard=file needs the path of a CSV/NPY 0/1 map")
        if (w.lethality_low is None) != (w.lethality_high is None):
            raise ConfigError(
                f"world.lethality_low={w.lethality_low}, world.lethality_high={w.lethality_high}: "
                "set both (per-cell lethality) or neither (scalar lethality)"
            )
        if w.lethality_low is not None:
            _prob(w.lethality_low, "world.lethality_low")
            _prob(w.lethality_high, "world.lethality_high")
            if w.lethality_low > w.lethality_high:
                raise ConfigError(
                    f"world.lethality_low={w.lethality_low}: must be <= world.lethality_high={w.lethality_high}"
                )

        _bool(w.lethality_known, "world.lethality_known")
        _choice(w.failure_model, "world.failure_model", FAILURE_MODELS)
        _prob(self.robots.explorer_malfunction, "robots.explorer_malfunction", open_right=True)
        _prob(self.robots.hifi_malfunction, "robots.hifi_malfunction", open_right=True)
        if self.belief.prior == "density":
            if w.hazard != "bernoulli":
                raise ConfigError(f"belief.prior=density: needs world.hazard=bernoulli (the only hazard model "
                                  f"with a density), not {w.hazard}; allowed: a probability in (0, 1)")
            if not 0.0 < w.density < 1.0:
                raise ConfigError(f"belief.prior=density: world.density={w.density} must be in (0, 1) to be a prior")
        elif not _is_num(self.belief.prior) or not 0.0 < self.belief.prior < 1.0:
            raise ConfigError(f"belief.prior={self.belief.prior!r}: must be a probability in (0, 1) or density")
        b = self.belief
        model_cls = _belief_model(b.model, "belief.model")
        _bool(b.track_joint, "belief.track_joint")
        if b.track is not None:
            _belief_model(b.track, "belief.track")
            if b.track == b.model:
                others = [n for n in _beliefs().belief_names() if n != b.model]
                raise ConfigError(f"belief.track={b.track}: is the planners' model already (belief.model={b.model}); "
                                  f"allowed: {', '.join(others + ['null'])}")
            if b.track_joint is True and b.track != self.tracked_model_of_track_joint():
                raise ConfigError(f"belief.track_joint=true: tracks {self.tracked_model_of_track_joint()} beside "
                                  f"belief.model={b.model}, but belief.track={b.track}; allowed: one of the two")
        _int(b.exact_max, "belief.exact_max", 0, 26)
        _int(b.samples, "belief.samples", 20, MAX_ROUNDS)
        _int(b.burn_in, "belief.burn_in", 0, MAX_ROUNDS)
        _int(b.thin, "belief.thin", 1, 1000)
        _int(b.chains, "belief.chains", 1, 64)
        _num(b.tolerance, "belief.tolerance", 0.0, 1.0)
        _int(b.max_samples, "belief.max_samples", 20, 10_000_000)
        if b.samples > b.max_samples:
            raise ConfigError(f"belief.samples={b.samples}: must be <= belief.max_samples={b.max_samples} "
                              "(the Gibbs sweep limit)")
        # as bapp.joint.JointBelief: every chain keeps at least 4 sweeps and its share of the 20 batches
        need = b.chains * max(4, -(-20 // b.chains))
        if b.samples < need:
            raise ConfigError(f"belief.samples={b.samples}: must be >= {need} with belief.chains={b.chains} "
                              "(every chain keeps at least 4 sweeps and its share of the 20 batch means)")
        _int(b.mi_samples, "belief.mi_samples", 1, 100_000)
        if b.lethality is not None:
            _prob(b.lethality, "belief.lethality")
        if b.malfunction is not None:
            _prob(b.malfunction, "belief.malfunction", open_right=True)

        p = self.planner
        spec = registry.planner_spec(p.name) if isinstance(p, PlannerConfig) else None
        if spec is None or not isinstance(p, spec.config):
            raise ConfigError(f"planner={p!r}: must be the config class the planner's name is registered "
                              f"with; allowed: {registry.describe_configs()}")
        p.validate("planner")
        check = getattr(p, "check_mission", None)  # a planner config's checks against the whole mission
        if callable(check):
            check(self)
        if getattr(p, "objective", None) == "mutual_info" and not model_cls.samples():
            raise ConfigError(
                f"planner.objective=mutual_info: needs belief.model=joint or another model that draws posterior "
                f"samples (got belief.model={b.model}); the mutual information is computed on samples of the posterior"
            )

        t = self.team
        _int(t.explorers, "team.explorers", 1, g.rows * g.cols - 1)
        _int(t.hifi_pool, "team.hifi_pool", 0)
        _bool(t.hifi_reusable, "team.hifi_reusable")
        if t.pool is not None:
            _int(t.pool, "team.pool", 1)
        _choice(t.partition, "team.partition", PARTITIONS)
        _num(t.partition_offset, "team.partition_offset", None, None)
        _bool(t.relocate, "team.relocate")
        _int(t.relocate_every, "team.relocate_every", 1)
        _int(t.search_radius, "team.search_radius", 0)
        _num(t.explore_radius, "team.explore_radius", 0.0, None)
        _prob(t.tau_safe, "team.tau_safe")
        _choice(t.relocation_score, "team.relocation_score", RELOCATION_SCORES)

        if self.budget.energy is not None:
            _int(self.budget.energy, "budget.energy", 1)
            if self.budget.energy < t.explorers:
                raise ConfigError(
                    f"budget.energy={self.budget.energy}: too small for one step per robot with "
                    f"team.explorers={t.explorers}; allowed: budget.energy >= team.explorers"
                )
        _check_assumptions(self)
        return self


# ---------------------------------------------------------------------- assumed vs true model
def _check_assumptions(cfg: "MissionConfig") -> None:
    """Refuse an assumed model (belief.lethality, belief.malfunction) under which outcomes the
    world can produce have probability zero: the belief update cannot absorb them, and the
    mission would stop with ImpossibleOutcome in the middle of a trial.

    With assumed malfunction gamma = 0 an explorer fails only on a hazard. Then
    * assumed lethality 1: a return proves every cell of the path safe (belief 0), so a later
      failure there is impossible -- and the world produces one if its explorers malfunction
      (gamma > 0) or if a robot can walk over a hazard and come back (lethality < 1);
    * assumed lethality 0: no failure is possible at all -- yet the world fails explorers when
      gamma > 0, or when its hazards are lethal (lethality > 0).
    For 0 < assumed lethality < 1 (or gamma > 0) every outcome keeps a positive probability.
    """
    b, w = cfg.belief, cfg.world
    if b.lethality is None and b.malfunction is None:
        return  # the world's own model: whatever it produces has positive probability under it
    lows = (w.lethality_low, w.lethality_high) if w.lethality_low is not None else (cfg.lethality, cfg.lethality)
    true_min, true_max = min(lows), max(lows)
    if b.lethality is not None:
        lam_min = lam_max = float(b.lethality)
    elif w.lethality_low is not None and not w.lethality_known:
        lam_min = lam_max = (w.lethality_low + w.lethality_high) / 2
    else:
        lam_min, lam_max = true_min, true_max
    gamma = cfg.robots.explorer_malfunction if b.malfunction is None else float(b.malfunction)
    true_gamma = cfg.robots.explorer_malfunction
    if gamma != 0:
        return
    names = ", ".join(f"{k}={v}" for k, v in (("belief.lethality", b.lethality), ("belief.malfunction", b.malfunction))
                      if v is not None)
    if lam_min == 1 and (true_gamma > 0 or true_min < 1):
        why = (f"an explorer can fail on cells proven safe (robots.explorer_malfunction={true_gamma})" if true_gamma > 0
               else f"a robot can cross a hazard and return (true lethality {true_min} < 1), making it 'safe'")
        raise ConfigError(f"{names}: this assumed model gives probability zero to outcomes the world produces: {why}; "
                          "allowed: belief.malfunction > 0, or belief.lethality < 1")
    if lam_max == 0 and (true_gamma > 0 or true_max > 0):
        raise ConfigError(f"{names}: this assumed model says an explorer never fails, but the world fails explorers "
                          f"(lethality {true_max}, robots.explorer_malfunction={true_gamma}); "
                          "allowed: belief.malfunction > 0, or belief.lethality > 0")


# ---------------------------------------------------------------------- helpers
def planner_config(value: Any, prefix: str = "planner") -> PlannerConfig:
    """A planner's typed config from a mapping with its ``name`` (default ``sig``), or as given.

    A key the named planner does not read is refused, naming the key, its value and the keys
    that planner allows.
    """
    if isinstance(value, PlannerConfig):
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"{prefix}={value!r}: must be a mapping with the planner's name and keys")
    name = value.get("name", "sig")
    spec = registry.planner_spec(name, key=f"{prefix}.name")
    allowed = [f.name for f in dataclasses.fields(spec.config)]
    for key, v in value.items():
        if key not in allowed:
            other = [s.name for s in registry.planner_specs() if set(value) == set(s.keys)]
            hint = (f" (these are the keys of planner {other[0]}: on the command line choose a planner "
                    f"with planner={name}, not planner.name={name})") if other else ""
            raise ConfigError(f"{prefix}.{key}={v!r}: unknown key for planner {name}; "
                              f"allowed: {', '.join(allowed)}{hint or did_you_mean(key, allowed, prefix + '.')}")
    return spec.config(**value)


def did_you_mean(key, names, prefix: str = "") -> str:
    """``; did you mean lethality?`` for a misspelt ``key`` close to one of ``names`` (else "")."""
    import difflib

    near = difflib.get_close_matches(str(key), sorted(map(str, names)), n=2)
    return f"; did you mean {' or '.join(prefix + n for n in near)}?" if near else ""


def build_section(cls, value, prefix):
    """``cls(**value)`` for a config section ``prefix``; an unknown key or a value that is not
    a mapping is a ConfigError naming it."""
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"{prefix}={value!r}: must be a mapping of {cls.__name__} keys")
    names = {f.name for f in dataclasses.fields(cls)}
    for key in value:
        if key not in names:
            raise ConfigError(f"{prefix}.{key}: unknown key; allowed: {', '.join(sorted(names))}"
                              f"{did_you_mean(key, names, prefix + '.')}")
    return cls(**value)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool)) and math.isfinite(v)


def _int(v, key, lo=None, hi=None):
    if not _is_int(v):
        raise ConfigError(f"{key}={v!r}: must be an integer{_range(lo, hi)}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ConfigError(f"{key}={v}: must be an integer{_range(lo, hi)}")


def _range(lo, hi) -> str:
    if lo is not None and hi is not None:
        return f" in [{lo}, {hi}]"
    if lo is not None:
        return f" >= {lo}"
    if hi is not None:
        return f" <= {hi}"
    return ""


def _num(v, key, lo, hi, open_left=False):
    if not _is_num(v):
        raise ConfigError(f"{key}={v!r}: must be a finite number{_nrange(lo, hi, open_left)}")
    if lo is not None and (v < lo or (open_left and v == lo)):
        raise ConfigError(f"{key}={v}: must be a finite number{_nrange(lo, hi, open_left)}")
    if hi is not None and v > hi:
        raise ConfigError(f"{key}={v}: must be a finite number{_nrange(lo, hi, open_left)}")


def _nrange(lo, hi, open_left) -> str:
    if lo is not None and hi is None:
        return f" {'>' if open_left else '>='} {lo}"
    return _range(lo, hi)


def _prob(v, key, open_right=False):
    if not _is_num(v) or v < 0 or v > 1 or (open_right and v == 1):
        allowed = "[0, 1)" if open_right else "[0, 1]"
        raise ConfigError(f"{key}={v!r}: must be a probability in {allowed}")


def _beliefs():
    from bapp.model import beliefs  # imported when a config is validated, not with this module (numba)

    return beliefs


def _belief_model(name, key) -> type:
    """The class of the belief model `name` (a built-in one or a plug-in's entry point)."""
    try:
        return _beliefs().model_class(name, key)
    except _beliefs().BeliefModelError as exc:
        raise ConfigError(str(exc)) from None


def _choice(v, key, allowed):
    if v not in allowed:
        raise ConfigError(f"{key}={v!r}: must be one of {', '.join(allowed)}")


def _bool(v, key):
    if not isinstance(v, bool):
        raise ConfigError(f"{key}={v!r}: must be true or false")


def _str(v, key):
    if not isinstance(v, str) or not v:
        raise ConfigError(f"{key}={v!r}: must be a non-empty string")


# ---------------------------------------------------------------------- keys a config does not read
#: (keys, why unread, condition): each key is not read by a mission when the condition holds
#: (checked by tests/model/test_config_hash.py, which runs both values and compares the rows)
_UNREAD = (
    (("team.relocate_every", "team.search_radius", "team.explore_radius", "team.tau_safe", "team.relocation_score"),
     "team.relocate=false", lambda c: not c.team.relocate),
    (("world.count", "world.radius"), "world.hazard is not clusters", lambda c: c.world.hazard != "clusters"),
    (("world.file",), "world.hazard is not file", lambda c: c.world.hazard != "file"),
    (("world.density",), "world.hazard is not bernoulli and belief.prior is not density",
     lambda c: c.world.hazard != "bernoulli" and c.belief.prior != "density"),
    (("world.lethality_known",), "world.lethality_low/high are not set", lambda c: c.world.lethality_low is None),
    (("belief.exact_max", "belief.samples", "belief.burn_in", "belief.thin", "belief.chains", "belief.tolerance",
      "belief.max_samples"),
     "no joint belief (belief.model=mean_field, belief.track_joint=false)",
     lambda c: c.belief.model != "joint" and not c.belief.track_joint),
    (("belief.mi_samples",), "planner.objective is not mutual_info",
     lambda c: getattr(c.planner, "objective", None) != "mutual_info"),
    (("path_length",), "budget.energy sets the path length", lambda c: c.budget.energy is not None),
)


def unread_keys(cfg: "MissionConfig") -> dict[str, str]:
    """The keys ``cfg`` does not read, each with the reason (see :data:`_UNREAD`)."""
    return {k: why for keys, why, unread in _UNREAD if unread(cfg) for k in keys}


def hashed_dict(cfg: "MissionConfig") -> dict[str, Any]:
    """``cfg.to_dict()`` with every key it does not read put back to its default: what the
    config hash covers, so that two configs differing only in such a key (with identical
    rows) are one dataset. A config whose unread keys hold their defaults keeps its hash."""
    data = cfg.to_dict()
    default = MissionConfig().to_dict()
    for key in unread_keys(cfg):
        *path, last = key.split(".")
        here, base = data, default
        for p in path:
            here, base = here[p], base[p]
        here[last] = base[last]
    return data
