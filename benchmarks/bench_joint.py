"""Speed and accuracy of the joint posterior (bapp.joint, docs/model.md §11).

    python -m benchmarks.bench_joint

* Gibbs: one posterior of the fig3 map (10x10, T = 15, lethality 0.9, one explorer) after the
  100 deployments of a Std-ITP mission, at the default sample counts (median of repeats);
* enumeration: one posterior of a 20-cell component (a chain of overlapping paths);
* accuracy: largest |Gibbs - enumeration| and largest standard error over small random maps
  with both outcomes, revisits, per-cell lethality and hifi robots;
* one fig3 trial of Std-ITP and of TID under belief.model=joint, at both lethalities.
"""

from __future__ import annotations

import json
import statistics
import time

import numpy as np

from bapp.model.config import MissionConfig
from bapp.joint import JointBelief
from bapp.model.mission import simulate


def _median(fn, repeat):
    """Median wall-clock and CPU seconds of fn() after one warm-up call (CPU time is what one
    core spends, unaffected by other processes sharing the machine)."""
    fn()
    wall, cpu = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {"wall": statistics.median(wall), "cpu": statistics.median(cpu)}


def fig3_outcomes(lethality=0.9, seed=0, trial=0, rounds=100):
    """(cells (k, 2), failed, malfunction) of every deployment of one fig3 Std-ITP mission."""
    cfg = MissionConfig.from_dict({"planner": {"name": "std_itp"}, "lethality": lethality, "rounds": rounds})
    cols = cfg.grid.cols
    out = []
    for r in simulate(cfg, seed, trial):
        c = np.asarray(r["path_cells"], dtype=np.int64)
        if c.size:
            out.append((np.stack([c // cols, c % cols], axis=1), bool(r["failed"]), float(r["malfunction"])))
    return cfg, out


def fig3_belief(lethality=0.9, rounds=100, **kwargs) -> JointBelief:
    cfg, outcomes = fig3_outcomes(lethality, rounds=rounds)
    prior = np.full((cfg.grid.rows, cfg.grid.cols), cfg.belief.prior)
    prior[cfg.base_cell] = 0.0
    jb = JointBelief(prior, **kwargs)
    for cells, failed, gamma in outcomes:
        jb.observe(cells, failed, lethality, gamma)
    return jb


def chain_belief(k=20, seed=5) -> JointBelief:
    """A single component of k cells: paths of 4 cells, each overlapping the next by 2."""
    rng = np.random.default_rng(seed)
    prior = rng.uniform(0.2, 0.8, size=(1, k))
    jb = JointBelief(prior)
    for j in range(0, k - 2, 2):
        # failures: only they link cells into one component (a return is folded into the prior)
        jb.observe(np.array([[0, c] for c in range(j, j + 4)]), True, 0.8, 0.1)
    return jb


def accuracy(cases=30, seed=0, **kwargs) -> dict:
    """Gibbs (every component sampled) against enumeration on random 3x3..4x4 maps."""
    rng = np.random.default_rng(seed)
    max_err, max_se, max_ratio = 0.0, 0.0, 0.0
    for _ in range(cases):
        shape = (int(rng.integers(3, 5)), int(rng.integers(3, 5)))
        rows, cols = shape
        prior = rng.uniform(0.05, 0.95, size=shape)
        lam = rng.uniform(0.3, 0.95, size=shape)
        exact, gibbs = JointBelief(prior), JointBelief(prior, exact_max=0, **kwargs)
        for _ in range(6):
            flat = list(rng.choice(rows * cols, size=int(rng.integers(1, 7)), replace=False))
            if rng.random() < 0.5:
                flat += list(rng.choice(flat, size=int(rng.integers(1, 3))))
            cells = np.array([[c // cols, c % cols] for c in flat])
            gamma = 0.01 if rng.random() < 0.3 else float(rng.uniform(0.02, 0.3))
            failed = bool(rng.random() < 0.6)
            model = "per_step" if rng.random() < 0.5 else "per_path"
            for jb in (exact, gibbs):
                jb.observe(cells, failed, lam, gamma, failure_model=model)
        err = np.abs(gibbs.marginals(np.random.default_rng(int(rng.integers(2**31)))) - exact.marginals())
        se = gibbs.stderr
        max_err = max(max_err, float(err.max()))
        max_se = max(max_se, float(se.max()))
        on = se > 0  # cells of sampled components; rounding-level errors do not count
        if on.any():
            max_ratio = max(max_ratio, float((err[on] / np.maximum(se[on], 1e-12)).max()))
    return {"cases": cases, "max_abs_error": max_err, "max_stderr": max_se, "max_error_over_stderr": max_ratio}


def trial_seconds(planner: str, lethality: float, objective: str | None = None, rounds: int | None = None) -> dict:
    """Wall and CPU seconds of one fig3 trial (10x10, T = 15, 100 deployments) under belief.model=joint.

    ``objective`` None keeps the planner's own default (Std-ITP: shannon, SIG/TID: be_prior): the
    typed configs refuse an objective a planner does not read (Std-ITP takes shannon or mutual_info).
    ``rounds`` shortens the trial (the tiny run of the bench test).
    """
    pc = {"name": planner} if objective is None else {"name": planner, "objective": objective}
    extra = {} if rounds is None else {"rounds": rounds}
    cfg = MissionConfig.from_dict({"planner": pc, "lethality": lethality, "belief": {"model": "joint"}, **extra})
    simulate(MissionConfig.from_dict({"planner": pc, "rounds": 3, "belief": {"model": "joint"}}), 0, 0)
    t, c = time.perf_counter(), time.process_time()
    simulate(cfg, 0, 1)
    return {"wall": time.perf_counter() - t, "cpu": time.process_time() - c}


def bench_joint(repeat=7, tiny=False) -> dict:
    """Every measure above; ``tiny`` runs each code path at a small size (the bench test)."""
    jb = fig3_belief(rounds=10 if tiny else 100)
    rng = np.random.default_rng(0)
    if tiny:
        repeat = 1
    # each repeat forgets the previous result: an unchanged component would otherwise be reused
    gibbs_s = _median(lambda: (jb._done.clear(), jb.marginals(rng)), repeat)
    stderr_max = float(jb.stderr.max())
    chain = chain_belief(k=8 if tiny else 20)
    enum_s = _median(lambda: (chain._done.clear(), chain.marginals()), repeat)
    rounds = 3 if tiny else None
    return {
        "gibbs_seconds_fig3_100_deployments": gibbs_s,
        "gibbs_fig3_max_stderr": stderr_max,
        "gibbs_defaults": {"samples": jb.samples, "burn_in": jb.burn_in, "thin": jb.thin,
                           "tolerance": jb.tolerance, "max_samples": jb.max_samples},
        "enumeration_seconds_20_cells": enum_s,
        "gibbs_vs_enumeration": accuracy(cases=2 if tiny else 30),
        "trial_seconds_fig3_joint": {
            **{f"{p} lethality={lam}": trial_seconds(p, lam, rounds=rounds) for p in ("std_itp", "tid")
               for lam in (0.7, 0.9)},
            "std_itp mutual_info lethality=0.9": trial_seconds("std_itp", 0.9, "mutual_info", rounds=rounds),
        },
    }


if __name__ == "__main__":
    print(json.dumps(bench_joint(), indent=2))
