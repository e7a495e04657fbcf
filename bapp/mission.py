"""One Monte Carlo trial: rounds of team deployments against one hidden hazard map.

A single-robot mission is a team of one: each round is one deployment. In every round each
robot of the team plans on the round's belief inside its own sector, all paths are executed
against the ground truth, and then the outcomes update the belief one after another
(SPEC section 7). The trial is a pure function of (config, seed, trial index): the three
random streams — the world (hazard map, lethality), the execution (failure draws) and the
planner (tie-breaks, random walks) — are children of ``SeedSequence(seed, spawn_key=(trial,))``,
so in trial i every planner faces the same hazard map. A fourth child, spawned after them so that
they stay the same, drives the Gibbs sampler and the posterior samples of the joint belief
(``belief.model=joint`` or ``belief.track_joint``, SPEC section 11).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np

from . import belief as _belief
from . import joint as _joint
from . import team as _team
from . import world as _world
from .config import MissionConfig
from .entropy import shannon
from .planners import PlanRequest
from .registry import make_planner, planner_names
from .search import Grid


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
    return {
        "world": np.random.Generator(np.random.PCG64(world_ss)),
        "execution": np.random.Generator(np.random.PCG64(exec_ss)),
        "planner": np.random.Generator(np.random.PCG64(plan_ss)),
        "joint": np.random.Generator(np.random.PCG64(joint_ss)),
    }


def initial_belief(cfg: MissionConfig) -> np.ndarray:
    b = np.full((cfg.grid.rows, cfg.grid.cols), cfg.prior)
    b[cfg.base_cell] = 0.0
    return b


def simulate(cfg: MissionConfig, seed: int, trial: int, hazard_map=None,
             observer: Optional[Callable[[RoundState], None]] = None, threads: int = 1) -> list[dict]:
    """Run one trial and return one record (dict) per robot deployment.

    `threads`: the robots of a round are planned on this many threads; the records are the
    same for any count (see :func:`bapp.team.plan_round`).

    Keys: experiment, planner, lethality, rows, cols, path_length, n_robots, trial, round,
    robot, kind, alpha, hifi_triggered, path_cells (flat indices row*cols+col, path order),
    path_len, failed, entropy (normalised, after the round), robots_lost (cumulative, after
    the round), brier, logloss (SPEC 12), seed, base_row, base_col, malfunction, gain (planned
    Shannon gain), alpha_decisive (SPEC 12; None for planners without an alpha sweep). With ``belief.track_joint`` also entropy_joint, brier_joint, logloss_joint (of
    the joint posterior's marginals), mf_gap (mean |B_mean_field - B_joint| over the map) and
    joint_stderr (mean Monte Carlo standard error of the joint marginals, 0 when all exact). Whenever the
    joint belief is on: joint_rhat (largest split R-hat of its sampled cells, 1.0 when all exact) and
    joint_converged (every sampled component met belief.tolerance and R-hat <= 1.01).

    ``belief.model=joint``: the planners see the marginals of :class:`bapp.joint.JointBelief`,
    recomputed from all outcomes after every round; ``belief.track_joint`` keeps the other belief
    beside the planners' one, on its own random stream, so no decision changes.
    """
    if not isinstance(cfg, MissionConfig):
        raise ValueError(f"cfg must be a MissionConfig; got {type(cfg).__name__}")
    cfg.validate()
    if not (isinstance(threads, (int, np.integer)) and not isinstance(threads, bool) and threads >= 1):
        raise ValueError(f"threads must be an integer >= 1; got {threads!r}")
    rng = streams(seed, trial)
    world = _world.generate(cfg, rng["world"], hazard_map)
    planner = make_planner(cfg.planner, rng["planner"])

    rows, cols = cfg.grid.rows, cfg.grid.cols
    grid = Grid(rows, cols, cfg.grid.allow_stay)
    n = cfg.team.explorers
    mode = cfg.team.partition
    T = cfg.effective_path_length
    r_total = cfg.robot_pool
    lam = model_lethality(cfg, world)
    fm = cfg.world.failure_model  # the world's, the update's and the planners' (SPEC 10)
    lam_flat = np.ascontiguousarray(lam.ravel())
    truth_f = world.truth.astype(np.float64)

    bc = cfg.belief
    use_joint = bc.model == "joint"
    joint_on = use_joint or bc.track_joint
    mf_on = not use_joint or bc.track_joint
    belief = initial_belief(cfg)  # the belief the planners see
    mf = joint = belief
    jb = None
    if joint_on:
        jb = _joint.JointBelief(belief, exact_max=bc.exact_max, samples=bc.samples, burn_in=bc.burn_in, thin=bc.thin,
                                chains=bc.chains, tolerance=bc.tolerance, max_samples=bc.max_samples)
    want_samples = use_joint and getattr(cfg.planner, "objective", None) == "mutual_info"
    h0 = float(np.sum(shannon(belief)))
    history = [1.0]
    base = cfg.base_cell
    lost = 0
    hifi_left = cfg.team.hifi_pool
    records: list[dict] = []
    common = {
        "experiment": cfg.experiment, "planner": cfg.planner.name, "lethality": float(cfg.lethality),
        "rows": rows, "cols": cols, "path_length": T, "n_robots": n, "trial": int(trial), "seed": int(seed),
    }

    for rnd in range(1, cfg.rounds + 1):
        available = r_total - lost
        if available <= 0:
            break  # the robot pool is exhausted: the mission ends
        if cfg.team.relocate and rnd > 1 and (rnd - 1) % cfg.team.relocate_every == 0:
            base = _team.relocate(belief, base, n, cfg.team.search_radius, cfg.team.explore_radius,
                                  cfg.team.tau_safe, cfg.team.partition_offset, mode, cfg.team.relocation_score)
        labels = _team.round_sectors((rows, cols), base, n, cfg.team.partition_offset, mode, belief)
        n_deploy = min(n, available)
        kinds = ["explorer"] * n_deploy
        triggered = -1
        if hifi_left > 0 and planner.wants_hifi(rnd, history):
            if mode == "none" or n_deploy == 1:
                triggered = 0
            else:
                triggered = int(np.argmax(_team.sector_entropy(belief, labels, n)[:n_deploy]))
            kinds[triggered] = "hifi"
            hifi_left -= 1

        # the robots plan in the window of the map their paths can reach (the whole map when small)
        regions = [0 if mode == "none" else j for j in range(n_deploy)]
        frame = _team.round_frame(grid, labels, base, regions, T)
        belief_local = frame.local(belief.ravel().copy())
        lam_local = frame.local(lam_flat)
        gammas = [_world.malfunction_of(kinds[j], cfg) for j in range(n_deploy)]  # the world's
        assumed = [model_malfunction(kinds[j], cfg) for j in range(n_deploy)]  # the model's
        post = None
        if want_samples:  # posterior layouts for the mutual_info objective, in the window
            samples = jb.sample(bc.mi_samples, rng["joint"]).reshape(bc.mi_samples, -1)
            post = np.stack([frame.local(x) for x in samples])
        reqs = [PlanRequest(grid=frame.grid, belief=belief_local, lethality=lam_local, malfunction=assumed[j],
                            allowed=frame.allowed(regions[j]), base=frame.base, path_length=T,
                            robots_lost=lost, robots_total=r_total, allow_revisit=cfg.grid.allow_revisit,
                            posterior_samples=post, failure_model=fm)
                for j in range(n_deploy)]
        plans = [replace(p, cells=frame.to_map(p.cells)) for p in _team.plan_round(planner, reqs, threads)]
        failed = [_world.execute(world, p.cells, g, rng["execution"], failure_model=fm) for p, g in zip(plans, gammas)]
        if mf_on:
            mf = _team.apply_outcomes(mf, [p.cells for p in plans], failed, lam, assumed, fm)
        if joint_on:
            for p, g, f in zip(plans, assumed, failed):
                if p.cells.size:
                    jb.observe(grid.rc(p.cells), f, lam, g, failure_model=fm)
            joint = jb.marginals(rng["joint"])
        belief = joint if use_joint else mf
        lost += int(sum(failed))
        if triggered >= 0 and cfg.team.hifi_reusable and not failed[triggered]:
            hifi_left += 1  # the high-fidelity robot came back and can be sent again
        ent = float(np.sum(shannon(belief))) / h0
        history.append(ent)
        brier = float(np.mean((belief - truth_f) ** 2))
        extra = {"logloss": _belief.logloss(belief, truth_f)}
        if joint_on:  # did the Gibbs chains converge (docs/model.md)? 1.0 and true when all was enumerated
            extra.update({"joint_rhat": float(np.max(jb.rhat)), "joint_converged": bool(jb.converged)})
        if bc.track_joint:
            extra.update({
                "entropy_joint": float(np.sum(shannon(joint))) / h0,
                "brier_joint": float(np.mean((joint - truth_f) ** 2)),
                "logloss_joint": _belief.logloss(joint, truth_f),
                "mf_gap": float(np.mean(np.abs(mf - joint))),
                "joint_stderr": float(np.mean(jb.stderr)),
            })
        for j, (p, g, f) in enumerate(zip(plans, gammas, failed)):
            records.append({
                **common, "round": rnd, "robot": j, "kind": kinds[j], "alpha": float(p.alpha),
                "hifi_triggered": j == triggered, "path_cells": [int(c) for c in p.cells],
                "path_len": int(p.cells.size), "failed": bool(f), "entropy": ent, "robots_lost": lost,
                "brier": brier, "base_row": int(base[0]), "base_col": int(base[1]), "malfunction": float(g),
                "gain": float(p.gain), "alpha_decisive": p.alpha_decisive, **extra,
            })
        if observer is not None:
            observer(RoundState(round=rnd, belief=belief.copy(), truth=world.truth.copy(), base=base,
                                sectors=labels, paths=[grid.rc(p.cells) for p in plans], failed=list(failed),
                                kinds=list(kinds), alphas=[float(p.alpha) for p in plans], entropy=ent))
    return records


def model_lethality(cfg: MissionConfig, world: "_world.World") -> np.ndarray:
    """The lethality map the planner and the belief update use: belief.lethality everywhere when
    set (a mismatch study, SPEC 10), else the true one when known, else the mean of its range."""
    if cfg.belief.lethality is not None:
        return np.full(world.lethality.shape, float(cfg.belief.lethality))
    w = cfg.world
    if w.lethality_known or w.lethality_low is None:
        return world.lethality
    return np.full(world.lethality.shape, 0.5 * (w.lethality_low + w.lethality_high))


def model_malfunction(kind: str, cfg: MissionConfig) -> float:
    """The gamma the planner and the belief update assume for a robot of `kind`: belief.malfunction
    for an explorer when set (a mismatch study, SPEC 10), else the robot's own; the hifi robot
    always keeps robots.hifi_malfunction (docs/model.md)."""
    if kind == "explorer" and cfg.belief.malfunction is not None:
        return float(cfg.belief.malfunction)
    return _world.malfunction_of(kind, cfg)


def warm_up() -> None:
    """Plan a tiny mission with every registered planner, so that this process has loaded the compiled
    kernels (numba's disk cache, about 0.4 s) before its first real trial.

    The runner calls it in each worker while the parent is still starting up. It touches no
    state a trial reads: every trial seeds its own generators from (seed, trial).
    """
    for name in planner_names():
        simulate(MissionConfig.from_dict({"grid": {"rows": 4, "cols": 4}, "rounds": 2, "path_length": 3,
                                          "team": {"explorers": 2}, "planner": {"name": name}}), seed=0, trial=0)
