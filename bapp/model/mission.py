"""One Monte Carlo trial: rounds of team deployments against one hidden hazard map.

A single-robot mission is a team of one: each round is one deployment. In every round each
robot of the team plans on the round's belief inside its own sector, all paths are executed
against the ground truth, and then the outcomes update the belief one after another
(docs/model.md §7). The trial is a pure function of (config, seed, trial index): the three
random streams — the world (hazard map, lethality), the execution (failure draws) and the
planner (tie-breaks, random walks) — are children of ``SeedSequence(seed, spawn_key=(trial,))``,
so in trial i every planner faces the same hazard map. Two more children, spawned after them so
that they stay the same, are the belief streams: the first goes to the first belief model of the
mission that draws random numbers (the joint belief's Gibbs sampler and posterior samples under
``belief.model=joint`` or ``belief.track=joint``, docs/model.md §11), the second to a second one.

The belief models sit behind :mod:`bapp.model.beliefs`; this loop reads the same for every model.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np

from bapp.model import team as _team
from bapp.model import world as _world
from bapp.model.beliefs import MissionBeliefs
from bapp.model.config import MissionConfig
from bapp.model.planners import Plan, PlanRequest
from bapp.model.registry import make_planner, planner_names
from bapp.model.search import Grid, region_row_views


@dataclass(frozen=True)
class RoundState:
    """What an observer (animation, Fig. 1) sees after each round's updates."""

    round: int
    belief: np.ndarray  # (rows, cols) after the round's updates
    truth: np.ndarray  # (rows, cols) bool
    base: tuple[int, int]  # base cell during the round
    sectors: np.ndarray  # (rows, cols) int labels, -1 at the base
    paths: list  # per robot, (k, 2) int array of (row, col)
    failed: list  # per robot, bool
    kinds: list  # per robot, "explorer" | "hifi"
    alphas: list  # per robot, alpha of the deployed path
    entropy: float  # normalised map entropy after the round


def streams(seed: int, trial: int) -> dict[str, np.random.Generator]:
    """The trial's independent random generators, derived in one place."""
    if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0; got {seed!r}")
    if not (isinstance(trial, (int, np.integer)) and not isinstance(trial, bool) and trial >= 0):
        raise ValueError(f"trial must be an integer >= 0; got {trial!r}")
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(trial),))
    world_ss, exec_ss, plan_ss = ss.spawn(3)
    (joint_ss,) = ss.spawn(1)
    (tracked_ss,) = ss.spawn(1)
    return {
        "world": np.random.Generator(np.random.PCG64(world_ss)),
        "execution": np.random.Generator(np.random.PCG64(exec_ss)),
        "planner": np.random.Generator(np.random.PCG64(plan_ss)),
        "joint": np.random.Generator(np.random.PCG64(joint_ss)),
        "tracked": np.random.Generator(np.random.PCG64(tracked_ss)),
    }


def initial_belief(cfg: MissionConfig) -> np.ndarray:
    b = np.full((cfg.grid.rows, cfg.grid.cols), cfg.prior)
    b[cfg.base_cell] = 0.0
    return b


def simulate(cfg: MissionConfig, seed: int, trial: int, hazard_map=None,
             observer: Optional[Callable[[RoundState], None]] = None, threads: int = 1) -> list[dict]:
    """Run one trial and return one record (dict) per robot deployment.

    `threads`: the robots of a round are planned on this many threads; the records are the
    same for any count (see :func:`bapp.model.team.plan_round`).

    Keys: experiment, planner, lethality, rows, cols, path_length, n_robots, trial, seed, round,
    robot, kind, alpha, hifi_triggered, path_cells (flat indices row*cols+col, path order),
    path_len, failed, entropy (normalised, after the round), robots_lost (cumulative, after
    the round), brier, base_row, base_col, malfunction, gain (planned Shannon gain),
    alpha_decisive (docs/model.md §12; None for planners without an alpha sweep), logloss (docs/model.md §12), then
    the belief models' columns (:class:`bapp.model.beliefs.MissionBeliefs`): with ``belief.track``
    (or ``belief.track_joint``) entropy_joint, brier_joint, logloss_joint, mf_gap (mean
    |B_mean_field - B_joint| over the map), and the joint model's joint_stderr (mean Monte
    Carlo standard error of its marginals, 0 when all exact) whenever it runs.
    """
    _check(cfg, threads)
    mission = Mission(cfg, seed, trial, hazard_map)
    while True:
        rnd = mission.begin_round()
        if rnd is None:
            return mission.records
        mission.finish_round(rnd, mission.plan_round(rnd, threads), observer)


@dataclass
class Round:
    """One round between its set-up and its outcomes: what every robot plans against.

    ``allowed`` holds, per robot, the flat map cells its path may enter (its sector, inside the
    round's window, never the base); ``frame`` is the window the planners plan in."""

    number: int
    base: tuple
    labels: np.ndarray
    triggered: int  # the robot sent as the high-fidelity one, -1 for none
    kinds: list
    frame: "_team.RoundFrame"
    regions: list
    _allowed: Optional[list] = None

    def allowed(self, j: int) -> np.ndarray:
        """Robot j's flat mask of enterable map cells (what its plan may hold)."""
        if self._allowed is None:
            self._allowed = [None] * len(self.kinds)
        if self._allowed[j] is None:
            f = self.frame
            mask = self.labels.ravel() == self.regions[j]
            if not f.whole:
                r0, r1, c0, c1 = f.window
                inside = np.zeros(self.labels.shape, dtype=bool)
                inside[r0:r1, c0:c1] = True
                mask &= inside.ravel()
            mask[self.base[0] * self.labels.shape[1] + self.base[1]] = False
            mask.setflags(write=False)
            self._allowed[j] = mask
        return self._allowed[j]


class Mission:
    """One trial as a sequence of rounds, each in three steps: :meth:`begin_round` (the base's
    move, the sectors, the high-fidelity trigger), the robots' paths (:meth:`plan_round`, or
    any other source of paths: a learning environment's actions), and :meth:`finish_round`
    (the world draws the outcomes from the trial's execution stream, the belief updates, the
    records are written). :func:`simulate` is this loop with the config's planner."""

    def __init__(self, cfg: MissionConfig, seed: int, trial: int, hazard_map=None):
        cfg.validate()
        self.cfg, self.seed, self.trial = cfg, seed, trial
        self.rng = streams(seed, trial)
        self.world = _world.generate(cfg, self.rng["world"], hazard_map)
        self.planner = make_planner(cfg.planner, self.rng["planner"])
        self.trip = _Trip(cfg, self.world)
        self.beliefs = MissionBeliefs(cfg.belief.model, cfg.tracked_model, initial_belief(cfg), self.world.truth,
                                      cfg.belief, [self.rng["joint"], self.rng["tracked"]])
        self.base, self.lost, self.hifi_left = cfg.base_cell, 0, cfg.team.hifi_pool
        self.history, self.records = [1.0], []
        self.next_round = 1
        self.done = False

    def begin_round(self) -> Optional[Round]:
        """Set up the next round, or None when the mission is over (its rounds run, or the
        robot pool exhausted)."""
        cfg, trip = self.cfg, self.trip
        rnd = self.next_round
        n_deploy = min(cfg.team.explorers, cfg.robot_pool - self.lost)
        if rnd > cfg.rounds or n_deploy <= 0:
            self.done = True
            return None  # the rounds are run, or the robot pool is exhausted: the mission ends
        beliefs = self.beliefs
        self.base = base = trip.base(rnd, self.base, beliefs)
        labels = _team.round_sectors(trip.shape, base, trip.n, cfg.team.partition_offset, trip.mode, beliefs.belief)
        triggered = (trip.hifi(labels, n_deploy, beliefs)
                     if self.hifi_left > 0 and self.planner.wants_hifi(rnd, self.history) else -1)
        self.hifi_left -= triggered >= 0
        kinds = ["hifi" if j == triggered else "explorer" for j in range(n_deploy)]
        regions = [0 if trip.mode == "none" else j for j in range(n_deploy)]
        frame = _team.round_frame(trip.grid, labels, base, regions, trip.T)
        self.next_round += 1
        return Round(rnd, base, labels, triggered, kinds, frame, regions)

    def plan_round(self, rnd: Round, threads: int = 1) -> list:
        """Every robot's plan by the config's planner (map cells)."""
        return self.trip.plan(self.planner, self.beliefs, rnd.frame, rnd.regions, rnd.base, rnd.kinds, self.lost,
                              threads)

    def requests(self, rnd: Round) -> list:
        """The robots' plan requests of this round (window cells), as the planners get them."""
        return self.trip.requests(self.beliefs, rnd.frame, rnd.regions, rnd.kinds, self.lost)

    def finish_round(self, rnd: Round, plans: list,
                     observer: Optional[Callable[[RoundState], None]] = None) -> list[dict]:
        """Execute the round's plans (map cells) against the world, update the belief, and
        return the round's records (also appended to :attr:`records`)."""
        trip, beliefs, kinds, triggered = self.trip, self.beliefs, rnd.kinds, rnd.triggered
        gammas = [trip.world_gamma[k] for k in kinds]  # the world's
        paths = [p.cells for p in plans]
        failed = _world.execute_round(self.world, paths, gammas, self.rng["execution"], failure_model=trip.fm)
        beliefs.observe(paths, failed, trip.lam, [trip.model_gamma[k] for k in kinds], trip.fm)
        self.lost += int(sum(failed))
        if triggered >= 0 and self.cfg.team.hifi_reusable and not failed[triggered]:
            self.hifi_left += 1  # the high-fidelity robot came back and can be sent again
        self.history.append(beliefs.entropy)
        rows = trip.rows(self.trial, self.seed, rnd.number, plans, kinds, gammas, failed, triggered, rnd.base,
                         self.lost, beliefs)
        self.records += rows
        if observer is not None:
            observer(RoundState(round=rnd.number, belief=beliefs.belief.copy(), truth=self.world.truth.copy(),
                                base=rnd.base, sectors=rnd.labels, paths=_per_path(trip.grid.rc, paths),
                                failed=list(failed), kinds=list(kinds), alphas=[float(p.alpha) for p in plans],
                                entropy=beliefs.entropy))
        return rows


def _per_path(fn, paths: list) -> list:
    """``[fn(c) for c in paths]`` for an elementwise map of flat cells (a grid's rc or a
    frame's to_map), in one call on the round's cells and split back per path."""
    if len(paths) < 2:
        return [fn(c) for c in paths]
    cells = fn(np.concatenate([np.asarray(c, dtype=np.int64) for c in paths]))
    ends = np.cumsum([len(c) for c in paths]).tolist()
    return [cells[a:b] for a, b in zip([0] + ends[:-1], ends)]  # np.split's pieces, without its overhead


def _check(cfg, threads) -> None:
    if not isinstance(cfg, MissionConfig):
        raise ValueError(f"cfg must be a MissionConfig; got {type(cfg).__name__}")
    cfg.validate()
    if not (isinstance(threads, (int, np.integer)) and not isinstance(threads, bool) and threads >= 1):
        raise ValueError(f"threads must be an integer >= 1; got {threads!r}")


class _Trip:
    """What a trial fixes before its first round, and the steps of a round that read it: the
    base's move, the high-fidelity robot's sector, the robots' plans and their rows."""

    def __init__(self, cfg: MissionConfig, world: "_world.World"):
        self.cfg = cfg
        self.shape = (cfg.grid.rows, cfg.grid.cols)
        self.grid = Grid(cfg.grid.rows, cfg.grid.cols, cfg.grid.allow_stay)
        self.n, self.mode, self.T = cfg.team.explorers, cfg.team.partition, cfg.effective_path_length
        self.lam = model_lethality(cfg, world)
        self.lam_flat = np.ascontiguousarray(self.lam.ravel())
        self.fm = cfg.world.failure_model  # the world's, the update's and the planners' (docs/model.md §10)
        self.want_samples = getattr(cfg.planner, "objective", None) == "mutual_info"
        # each kind's gamma, in the world and as the model assumes it (once, not once per robot)
        self.world_gamma = {k: _world.malfunction_of(k, cfg) for k in _world.KINDS}
        self.model_gamma = {k: model_malfunction(k, cfg) for k in _world.KINDS}
        self.common = {
            "experiment": cfg.experiment, "planner": cfg.planner.name, "lethality": float(cfg.lethality),
            "rows": cfg.grid.rows, "cols": cfg.grid.cols, "path_length": self.T, "n_robots": self.n,
        }

    def base(self, rnd: int, base, beliefs: MissionBeliefs):
        """The base of round `rnd`: relocated every team.relocate_every rounds (paper Alg. 2)."""
        t = self.cfg.team
        if t.relocate and rnd > 1 and (rnd - 1) % t.relocate_every == 0:
            return _team.relocate(beliefs.belief, base, self.n, t.search_radius, t.explore_radius, t.tau_safe,
                                  t.partition_offset, self.mode, t.relocation_score, beliefs.cell_entropy)
        return base

    def hifi(self, labels, n_deploy: int, beliefs: MissionBeliefs) -> int:
        """The robot sent as the high-fidelity one: the one of the sector holding most entropy."""
        if self.mode == "none" or n_deploy == 1:
            return 0
        h = _team.sector_entropy(beliefs.belief, labels, self.n, beliefs.cell_entropy)
        return int(np.argmax(h[:n_deploy]))

    def requests(self, beliefs: MissionBeliefs, frame, regions, kinds, lost: int) -> list:
        """Every robot's plan request, each in its sector, in the window of the map paths can reach."""
        cfg = self.cfg
        flat = beliefs.belief.ravel()
        local = frame.local(flat)
        if np.may_share_memory(local, flat):  # the model updates its map in place: plan on a copy
            local = local.copy()
        lam_local = frame.local(self.lam_flat)
        post = None
        if self.want_samples:  # posterior layouts for the mutual_info objective, in the window
            samples = beliefs.sample(cfg.belief.mi_samples).reshape(cfg.belief.mi_samples, -1)
            post = np.stack([frame.local(x) for x in samples])
        allowed = frame.allowed_rows(regions)
        allowed = region_row_views(allowed) or list(allowed)  # the row objects a batch recognises
        gamma = self.model_gamma
        return [PlanRequest(grid=frame.grid, belief=local, lethality=lam_local, malfunction=gamma[k],
                            allowed=allowed[j], base=frame.base, path_length=self.T, robots_lost=lost,
                            robots_total=cfg.robot_pool, allow_revisit=cfg.grid.allow_revisit,
                            posterior_samples=post, failure_model=self.fm)
                for j, k in enumerate(kinds)]

    def plan(self, planner, beliefs: MissionBeliefs, frame, regions, base, kinds, lost: int, threads: int) -> list:
        """Every robot's plan (map cells), planned in the round's window."""
        reqs = self.requests(beliefs, frame, regions, kinds, lost)
        plans = _team.plan_round(planner, reqs, threads)
        cells = _per_path(frame.to_map, [p.cells for p in plans])
        # a Plan made afresh costs a third of dataclasses.replace; a subclass keeps its own fields
        return [Plan(c, p.alpha, p.gain, p.candidates, p.alpha_decisive) if type(p) is Plan else replace(p, cells=c)
                for p, c in zip(plans, cells)]

    def rows(self, trial, seed, rnd, plans, kinds, gammas, failed, triggered, base, lost, beliefs) -> list[dict]:
        common = {**self.common, "trial": int(trial), "seed": int(seed)}
        ent, brier, extra = beliefs.entropy, beliefs.scores[0].brier, beliefs.columns()
        return [{**common, "round": rnd, "robot": j, "kind": kinds[j], "alpha": float(p.alpha),
                 "hifi_triggered": j == triggered, "path_cells": np.asarray(p.cells).astype(np.int64).tolist(),
                 "path_len": int(p.cells.size), "failed": bool(f), "entropy": ent, "robots_lost": lost,
                 "brier": brier, "base_row": int(base[0]), "base_col": int(base[1]), "malfunction": float(g),
                 "gain": float(p.gain), "alpha_decisive": p.alpha_decisive, **extra}
                for j, (p, g, f) in enumerate(zip(plans, gammas, failed))]


def model_lethality(cfg: MissionConfig, world: "_world.World") -> np.ndarray:
    """The lethality map the planner and the belief update use: belief.lethality everywhere when
    set (a mismatch study, docs/model.md §10), else the true one when known, else the mean of its range."""
    if cfg.belief.lethality is not None:
        return np.full(world.lethality.shape, float(cfg.belief.lethality))
    w = cfg.world
    if w.lethality_known or w.lethality_low is None:
        return world.lethality
    return np.full(world.lethality.shape, 0.5 * (w.lethality_low + w.lethality_high))


def model_malfunction(kind: str, cfg: MissionConfig) -> float:
    """The gamma the planner and the belief update assume for a robot of `kind`: belief.malfunction
    for an explorer when set (a mismatch study, docs/model.md §10), else the robot's own; the hifi robot
    always keeps robots.hifi_malfunction (docs/model.md)."""
    if kind == "explorer" and cfg.belief.malfunction is not None:
        return float(cfg.belief.malfunction)
    return _world.malfunction_of(kind, cfg)


def warm_up(everything: bool = False) -> None:
    """Plan a tiny mission with every registered planner, so that this process has loaded the compiled
    kernels (numba's disk cache, about 0.4 s) before its first real trial.

    The runner calls it in each worker while the parent is still starting up. It touches no
    state a trial reads: every trial seeds its own generators from (seed, trial).
    ``everything``: also the joint belief (with Std-ITP's mutual_info objective), the be_literal
    objective and the per_path failure model, so that numba's cache holds every kernel; the
    Makefile's install step runs this once (about 45 s on a fresh checkout), so that tests and
    first runs in several processes do not each compile the same kernels at once.
    """
    small = {"grid": {"rows": 4, "cols": 4}, "rounds": 2, "path_length": 3}
    for name in planner_names():
        simulate(MissionConfig.from_dict({**small, "team": {"explorers": 2}, "planner": {"name": name}}), seed=0,
                 trial=0)
    if everything:
        for extra in ({"belief": {"model": "joint"}, "planner": {"name": "tid"}},
                      {"belief": {"model": "joint"}, "planner": {"name": "std_itp", "objective": "mutual_info"}},
                      {"planner": {"name": "sig", "objective": "be_literal"}, "world": {"failure_model": "per_path"}}):
            simulate(MissionConfig.from_dict({**small, **extra}), seed=0, trial=0)
