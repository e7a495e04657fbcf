"""`make bench`: speed of the hot path, printed as a table and written to outputs/bench.json.

Measured on whatever machine runs it; the README quotes the numbers of the 2-core reference
machine. Timings are medians of repeated runs after a warm-up call (numba compiles on first
use and caches on disk; the cold and warm first-call costs are reported separately).
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bapp.model.config import MissionConfig
from bapp.information import _tables_unchecked, score_flat
from bapp.model.planners import PlanRequest, make_planner
from bapp.model.registry import make_config
from bapp.model.search import Grid, allowed_cells, random_walk
from benchmarks.bench_joint import bench_joint
from benchmarks.bench_scaling import bench_scaling


def _median_time(fn, repeat: int, clock=time.perf_counter) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t = clock()
        fn()
        times.append(clock() - t)
    return statistics.median(times)


def candidate_paths(n: int, T: int, rows=10, cols=10, seed=0) -> np.ndarray:
    """Self-avoiding random walks from the centre: the shape of real beam candidates."""
    grid = Grid(rows, cols)
    base = grid.flat((rows // 2, cols // 2))
    allowed = allowed_cells(grid, None, base)
    rng = np.random.default_rng(seed)
    out = np.empty((n, T), dtype=np.int64)
    k = 0
    while k < n:
        w = random_walk(grid, base, allowed, T, rng)
        if w.size == T:
            out[k] = w
            k += 1
    return out


def plain_python_shannon(belief, lam, gamma, path):
    """Reference: the docs/model.md §4 Shannon objective in plain Python (no numpy, no numba)."""
    def H(p):
        return 0.0 if p <= 0.0 or p >= 1.0 else -(p * math.log(p) + (1 - p) * math.log(1 - p))

    s = [belief[c] * (1 - lam[c]) + (1 - belief[c]) * (1 - gamma) for c in path]
    S = 1.0
    for v in s:
        S *= v
    gain = 0.0
    for c, si in zip(path, s):
        p, a = belief[c], 1 - lam[c]
        gain += H(p) - S * H(p * a / si) - (1 - S) * H(p * (1 - a * S / si) / (1 - S))
    return gain


def numpy_batched_shannon(tables, paths):
    """The same closed form as the kernel, batched with numpy over (N, T) arrays.

    Only here to measure what numba buys over numpy batching; self-avoiding paths only.
    """
    log_S = tables.log_s1[paths].sum(axis=1)
    S = np.exp(log_S)[:, None]
    p, r, q = tables.p[paths], tables.r[paths], tables.q[paths]
    x, y = r * S, q * S
    with np.errstate(divide="ignore", invalid="ignore"):
        acc = np.where(x < 1, p * (1 - x) * np.log1p(-x), 0.0) + np.where(y < 1, (1 - p) * (1 - y) * np.log1p(-y), 0.0)
    D = -np.expm1(log_S)
    Sv = S[:, 0]
    ln_D = np.where(Sv < 0.5, np.log1p(-Sv), np.log(D))
    gain = acc.sum(axis=1) - paths.shape[1] * D * ln_D - Sv * (tables.ent_p0[paths] + tables.cterm[paths]).sum(axis=1)
    return np.maximum(gain, 0.0)


def bench_scoring(T=15, n=200_000, m=2000):
    rng = np.random.default_rng(1)
    belief = rng.uniform(0.05, 0.95, 100)
    lam = np.full(100, 0.9)
    paths = candidate_paths(n, T)
    lengths = np.full(n, T, dtype=np.int64)
    out = {}
    for objective, alpha in (("shannon", 1.0), ("be_prior", 0.5), ("be_literal", 0.5)):
        tables = _tables_unchecked(belief, lam, 0.1, objective, alpha)
        dt = _median_time(lambda: score_flat(tables, paths, lengths), 5)
        out[objective] = n / dt
    # exactness and the plain-Python ratio on a subset
    tables = _tables_unchecked(belief, lam, 0.1, "shannon", 1.0)
    m = min(m, n)
    sub = paths[:m]
    b_list, l_list, sub_lists = belief.tolist(), lam.tolist(), sub.tolist()

    # the speed of this VM drifts by 10-30 % within a minute: the two are timed in alternation,
    # 5 pairs, and the ratio is the median of the per-pair ratios
    def python_pass():
        return [plain_python_shannon(b_list, l_list, 0.1, p) for p in sub_lists]

    def kernel_pass():
        return score_flat(tables, paths, lengths)

    ref = python_pass()  # also the warm-up; the kernel was warmed up above
    pairs = []
    for _ in range(5):
        t = time.perf_counter()
        python_pass()
        t_py = (time.perf_counter() - t) / m
        t = time.perf_counter()
        kernel_pass()
        t_fast = (time.perf_counter() - t) / n
        pairs.append((t_py, t_fast))
    py_rate = 1.0 / statistics.median(p[0] for p in pairs)
    fast = score_flat(tables, sub, lengths[:m])
    out["max_abs_diff_vs_python"] = float(np.max(np.abs(fast - np.array(ref))))
    dt = _median_time(lambda: numpy_batched_shannon(tables, paths), 3)
    out["numpy_batched_paths_per_s"] = n / dt
    out["max_abs_diff_numpy_vs_numba"] = float(np.max(np.abs(numpy_batched_shannon(tables, paths)
                                                              - score_flat(tables, paths, lengths))))
    out["python_paths_per_s"] = py_rate
    out["speedup_vs_python_per_pair"] = [a / b for a, b in pairs]
    out["speedup_vs_python"] = statistics.median(out["speedup_vs_python_per_pair"])
    return out


def _request(rows, cols, seed=0, T=15):
    grid = Grid(rows, cols)
    base = grid.flat((rows // 2, cols // 2))
    rng = np.random.default_rng(seed)
    belief = rng.uniform(0.05, 0.95, rows * cols)
    belief[base] = 0.0
    return PlanRequest(grid, belief, np.full(rows * cols, 0.9), 0.1, allowed_cells(grid, None, base), base, T, 5, 100)


def bench_plans(repeat=30):
    req = _request(10, 10)
    out = {}
    for name in ("std_itp", "sig", "tid"):
        planner = make_planner(make_config(name, beam_width=64), np.random.default_rng(0))
        out[name] = _median_time(lambda: planner.plan(req), repeat)
        out[f"{name}_cpu"] = _median_time(lambda: planner.plan(req), repeat, clock=time.process_time)
    return out


def bench_team_round(repeat=5):
    """One fig5 round: 15 tid robots on 20x20 (each in its sector), T = 15, on a mid-mission belief."""
    from bapp.model import team
    from bapp.model.mission import initial_belief

    cfg = MissionConfig.from_dict({"grid": {"rows": 20, "cols": 20}, "team": {"explorers": 15},
                                   "planner": {"name": "tid"}, "rounds": 40})
    grid = Grid(20, 20)
    base = cfg.base_cell
    rng = np.random.default_rng(0)
    belief = initial_belief(cfg)
    belief = np.where(belief > 0, rng.uniform(0.05, 0.95, belief.shape), 0.0)
    planner = make_planner(cfg.planner, np.random.default_rng(0))
    lam = np.full(400, 0.9)
    base_flat = grid.flat(base)

    def one_round():
        labels = team.sectors((20, 20), base, 15, 0.0, "radial", belief)
        for j in range(15):
            req = PlanRequest(grid, belief.ravel(), lam, 0.1, allowed_cells(grid, labels == j, base_flat),
                              base_flat, 15, 0, 600)
            planner.plan(req)

    return _median_time(one_round, repeat)


def bench_first_call(labels=("cold", "warm")):
    """Seconds to import bapp and plan once in a fresh process: cold (empty numba cache) and warm."""
    code = ("import time; t=time.perf_counter(); import numpy as np; from bapp.model.registry import make_config;"
            "from bapp.model.planners import make_planner; from benchmarks.run import _request;"
            "make_planner(make_config('tid'), np.random.default_rng(0)).plan(_request(10,10));"
            "print(time.perf_counter()-t)")
    root = Path(__file__).resolve().parent.parent
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label in labels:
            # warm without cold first: the cache this process uses (the tiny run of the test)
            env = dict(os.environ, NUMBA_CACHE_DIR=tmp) if "cold" in labels else dict(os.environ)
            out = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True)
            res[label] = float(out.stdout.strip().splitlines()[-1]) if out.returncode == 0 else math.nan
    return res


def fig3_tid_trial(trials=3, rounds=100) -> dict:
    """Seconds of one fig3 TID trial in this process (10x10, T = 15, one explorer, beam 64,
    7 alphas, 100 deployments), wall and CPU, median of ``trials`` trials after a warm-up
    trial, at both fig3 lethalities (target: <= 0.3 s)."""
    from bapp.model.mission import simulate

    out = {}
    for lam in (0.7, 0.9):
        cfg = MissionConfig.from_dict({"planner": {"name": "tid"}, "lethality": lam, "rounds": rounds})
        simulate(cfg, 0, 0)
        wall, cpu = [], []
        for trial in range(1, trials + 1):
            t, c = time.perf_counter(), time.process_time()
            simulate(cfg, 0, trial)
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        out[f"lethality={lam}"] = {"wall": statistics.median(wall), "cpu": statistics.median(cpu),
                                   "wall_runs": wall, "cpu_runs": cpu}
    out["wall"] = statistics.mean(v["wall"] for v in out.values())
    out["cpu"] = statistics.mean(v["cpu"] for k, v in out.items() if k.startswith("lethality"))
    return out


def _extension_set(n_parents: int, T: int = 15, seed: int = 2):
    """Beam-like parents on the bench's 10x10 belief (self-avoiding walks from the centre cut at
    1 .. T-1 cells) with their running state, and every feasible one-cell extension of each,
    grouped by parent as the beam makes them."""
    from bapp.information import SERIES_TERMS, _series_row

    rng = np.random.default_rng(seed)
    belief = rng.uniform(0.05, 0.95, 100)
    belief[55] = 0.0
    tables = _tables_unchecked(belief, np.full(100, 0.9), 0.1, "shannon", 1.0)
    t = tables
    rows = np.zeros((100, SERIES_TERMS))
    rhos = np.array([_series_row(t.p[c], t.r[c], t.q[c], rows[c]) for c in range(100)])
    walks = candidate_paths(n_parents, T, seed=seed)
    grid = Grid(10, 10)
    nbrs = grid.neighbours
    par_cells = np.zeros((n_parents, T), dtype=np.int64)
    par_len = np.zeros(n_parents, dtype=np.int64)
    par_state = np.zeros((n_parents, 4))
    par_coef = np.zeros((n_parents, SERIES_TERMS))
    ext_par, ext_cell = [], []
    for i, w in enumerate(walks):
        L = int(rng.integers(1, T))
        path = w[:L]
        par_cells[i, :L] = path
        par_len[i] = L
        par_state[i] = (t.log_s1[path].sum(), t.ent_p0[path].sum(), t.cterm[path].sum(), rhos[path].max())
        par_coef[i] = rows[path].sum(axis=0)
        for c in nbrs[path[-1]]:
            if c >= 0 and c != 55 and c not in path:
                ext_par.append(i)
                ext_cell.append(int(c))
    return (tables, rows, rhos, par_cells, par_len, par_state, par_coef,
            np.array(ext_par, dtype=np.int64), np.array(ext_cell, dtype=np.int64))


def _extension_kernels():
    from numba import njit

    from bapp.information import _finish_sa, _series_gain

    @njit(cache=False, nogil=True)
    def full(par_cells, par_len, par_state, ext_par, ext_cell, p, r, q, log_s1, ent_p0, cterm):
        """The reference beam's work per candidate: its path copied out, the closed form over it."""
        buf = np.empty(par_cells.shape[1] + 1, dtype=np.int64)
        tot = 0.0
        for e in range(ext_par.shape[0]):
            b = ext_par[e]
            c = ext_cell[e]
            L = par_len[b]
            for j in range(L):
                buf[j] = par_cells[b, j]
            buf[L] = c
            tot += _finish_sa(buf, L + 1, par_state[b, 0] + log_s1[c], par_state[b, 1] + ent_p0[c],
                              par_state[b, 2] + cterm[c], p, r, q)
        return tot

    @njit(cache=False, nogil=True)
    def incremental(par_cells, par_len, par_state, par_coef, ext_par, ext_cell, rows, rhos, p, r, q, log_s1,
                    ent_p0, cterm, s_cell, out_declined, closed_form):
        """The incremental beam's work per candidate: the series from the parent's state, and the
        closed form where the series declines (``closed_form``; False skips those candidates, so
        that the series' O(1) step is timed alone)."""
        buf = np.empty(par_cells.shape[1] + 1, dtype=np.int64)
        tot = 0.0
        declined = 0
        last = -1
        S_b = 0.0
        for e in range(ext_par.shape[0]):
            b = ext_par[e]
            c = ext_cell[e]
            L = par_len[b]
            if b != last:  # the beam takes a parent's S once for all its children (search._beam_kernel_inc)
                S_b = math.exp(par_state[b, 0])
                last = b
            l_s = par_state[b, 0] + log_s1[c]
            s0 = par_state[b, 1] + ent_p0[c]
            sc = par_state[b, 2] + cterm[c]
            rho = max(par_state[b, 3], rhos[c])
            s = _series_gain(S_b * s_cell[c], -(s0 + sc), par_coef, b, rows, c, L + 1, rho)
            if s < 0.0:
                declined += 1
                if not closed_form:
                    continue
                for j in range(L):
                    buf[j] = par_cells[b, j]
                buf[L] = c
                s = _finish_sa(buf, L + 1, l_s, s0, sc, p, r, q)
            tot += s
        out_declined[0] = declined
        return tot

    return full, incremental


def bench_extensions(n=200_000, repeat=5, n_parents=20_000) -> dict:
    """Candidate extensions scored per second on one core, in this run:

    * whole T = 15 paths through score_flat (what the issue's "now" counts);
    * the reference beam's per-candidate work: a parent's path plus one cell, closed form over it;
    * the incremental beam's: the series from the parent's running state (closed form where the
      series declines), on the same parents and extensions, timed in alternation with the
      reference (median of per-pair ratios; this machine is shared);
    * the incremental kernel's series alone: the same extensions, those the series declines
      skipped instead of given the closed form (an O(T) pass over the path), so that the bench
      shows what those candidates cost.
    """
    rng = np.random.default_rng(1)
    belief = rng.uniform(0.05, 0.95, 100)
    tables = _tables_unchecked(belief, np.full(100, 0.9), 0.1, "shannon", 1.0)
    paths = candidate_paths(n, 15)
    lengths = np.full(n, 15, dtype=np.int64)
    out = {"whole_paths_per_s": n / _median_time(lambda: score_flat(tables, paths, lengths), repeat)}
    t, rows, rhos, pc, pl, ps, pcoef, ep, ec = _extension_set(n_parents)
    s_cell = np.exp(t.log_s1)
    full, incremental = _extension_kernels()
    declined = np.zeros(1, dtype=np.int64)
    ref_args = (pc, pl, ps, ep, ec, t.p, t.r, t.q, t.log_s1, t.ent_p0, t.cterm)
    inc_args = (pc, pl, ps, pcoef, ep, ec, rows, rhos, t.p, t.r, t.q, t.log_s1, t.ent_p0, t.cterm, s_cell, declined,
                True)
    skipped = np.zeros(1, dtype=np.int64)
    part_args = inc_args[:-2] + (skipped, False)  # the same kernel, the declined candidates skipped
    a, b = full(*ref_args), incremental(*inc_args)
    incremental(*part_args)
    pairs, part = [], []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        full(*ref_args)
        t1 = time.perf_counter()
        incremental(*inc_args)
        t2 = time.perf_counter()
        incremental(*part_args)
        part.append(time.perf_counter() - t2)
        pairs.append((t1 - t0, t2 - t1))
    m = ep.shape[0]
    out.update({
        "extensions": int(m),
        "full_path_extensions_per_s": m / statistics.median(x for x, _ in pairs),
        "incremental_extensions_per_s": m / statistics.median(y for _, y in pairs),
        # the same extensions over the series' time alone: the closed form's share taken out
        "series_part_extensions_per_s": m / statistics.median(part),
        "incremental_vs_full_per_pair": [x / y for x, y in pairs],
        "incremental_vs_full": statistics.median(x / y for x, y in pairs),
        "declined_share": float(declined[0]) / m,
        "sum_rel_diff": abs(a - b) / abs(a),
    })
    return out


def bench_beam_rate(repeat=15) -> dict:
    """Candidate extensions per second inside the beam itself, one core: the seven searches of
    the bench's TID plan (10x10, beam 64, T = 15), candidates made over kernel time, with the
    two-pass scoring (search.PRUNE) and without it, alternating in this run. This counts all
    the kernel's work per candidate (bracket, pruning, series, selection, keys), which the
    per-extension lines above leave out."""
    from bapp.model import search
    from bapp.information import TableCache

    req = _request(10, 10)
    cfg = make_config("tid", beam_width=64)
    cache = TableCache()
    tabs = [cache.get(req.belief, req.lethality, req.malfunction, "shannon" if a == 1.0 else cfg.objective, float(a))
            for a in cfg.alphas]
    grid, T, W = req.grid, req.path_length, cfg.beam_width
    first = search.start_cells(grid, req.allowed, req.base)
    hk = search._hash_keys(grid)
    rng = np.random.default_rng(0)
    setups = [search.beam_setup(grid, req.allowed, req.base, T, W, rng, first, lazy=True) for _ in tabs]

    def plan(prune, counts):
        for t, (f, nbrs, noise, stream) in zip(tabs, setups):
            search._beam_kernel_inc(T, W, search.TIE_REL, f, nbrs, req.allowed, noise, stream, hk, t.p, t.log_path,
                                    t.log_s1, t.ent_p0, t.r, t.q, t.cterm, counts, prune)

    out = {}
    times = {True: [], False: []}
    for prune in (True, False):
        counts = np.zeros(4, dtype=np.int64)
        plan(prune, counts)
        out["pruned" if prune else "unpruned"] = {"candidates": int(counts[2]), "scored": int(counts[3])}
    for k in range(max(1, repeat)):
        for prune in ((True, False) if k % 2 == 0 else (False, True)):
            counts = np.zeros(4, dtype=np.int64)
            t0 = time.perf_counter()
            plan(prune, counts)
            times[prune].append(time.perf_counter() - t0)
    for prune, key in ((True, "pruned"), (False, "unpruned")):
        out[key]["kernel_s"] = statistics.median(times[prune])
        out[key]["extensions_per_s"] = out[key]["candidates"] / out[key]["kernel_s"]
    out["scored_share"] = out["pruned"]["scored"] / out["pruned"]["candidates"]
    return out


def plans_both(repeat=30, pairs=3) -> dict:
    """Plan times (wall and CPU, medians) with the incremental beam and with the reference
    full-path kernel (search.INCREMENTAL off), alternating in this run."""
    from bapp.model import search

    out = {"incremental": {}, "reference": {}}
    for k in range(pairs):
        for mode in (("incremental", "reference") if k % 2 == 0 else ("reference", "incremental")):
            was = search.INCREMENTAL[0]
            search.INCREMENTAL[0] = mode == "incremental"
            try:
                res = bench_plans(repeat)
            finally:
                search.INCREMENTAL[0] = was
            for name, v in res.items():
                out[mode].setdefault(name, []).append(v)
    for mode in out:
        out[mode] = {name: statistics.median(v) for name, v in out[mode].items()}
    return out


def fig3_both(trials=3, rounds=100, pairs=2) -> dict:
    """fig3_tid_trial with the incremental beam and with the reference kernel, alternating."""
    from bapp.model import search

    out = {"incremental": [], "reference": []}
    for k in range(pairs):
        for mode in (("incremental", "reference") if k % 2 == 0 else ("reference", "incremental")):
            was = search.INCREMENTAL[0]
            search.INCREMENTAL[0] = mode == "incremental"
            try:
                out[mode].append(fig3_tid_trial(trials, rounds))
            finally:
                search.INCREMENTAL[0] = was
    return {mode: {"wall": statistics.median(r["wall"] for r in rs), "cpu": statistics.median(r["cpu"] for r in rs),
                   "runs": rs} for mode, rs in out.items()}


def bench_targets(tiny=False) -> dict:
    """The lines of the speed-targets table that belong to the beam and the planners, in one run,
    each beside the reference full-path kernel (search.INCREMENTAL off) of the same run."""
    plans = plans_both(repeat=2 if tiny else 40, pairs=1 if tiny else 3)
    return {"extensions": bench_extensions(n=2000 if tiny else 200_000, repeat=1 if tiny else 7,
                                           n_parents=200 if tiny else 20_000),
            "beam_rate": bench_beam_rate(repeat=1 if tiny else 15),
            "plans_s": plans["incremental"], "plans_reference_s": plans["reference"],
            "fig3_tid_trial_s": fig3_both(trials=1 if tiny else 3, rounds=3 if tiny else 100, pairs=1 if tiny else 2)}


def target_rows(t: dict) -> list[tuple[str, str, str]]:
    e, p, r, f = t["extensions"], t["plans_s"], t["plans_reference_s"], t["fig3_tid_trial_s"]
    fi, fr = f["incremental"], f["reference"]
    rows = [("candidate extensions / s, one core, as whole T = 15 paths (score_flat)",
             f"{e['whole_paths_per_s'] / 1e6:.1f} M", ""),
            ("candidate extensions / s, one core, full-path reference (parent's path + 1 cell)",
             f"{e['full_path_extensions_per_s'] / 1e6:.1f} M", ""),
            (f"candidate extensions / s, one core, incremental ({100 * e['declined_share']:.0f} % left to the "
             f"closed form; {e['incremental_vs_full']:.1f}x the reference, median of pairs)",
             f"{e['incremental_extensions_per_s'] / 1e6:.1f} M", ">= 40 M"),
            ("  the same extensions, timed without those left to the closed form (the series' O(1) step alone)",
             f"{e['series_part_extensions_per_s'] / 1e6:.1f} M", "")]
    b = t.get("beam_rate")
    if b is not None:
        rows.append((f"candidate extensions / s, one core, inside the TID plan's beam (all its work per candidate; "
                     f"{100 * b['scored_share']:.0f} % scored past the bracket; without pruning "
                     f"{b['unpruned']['extensions_per_s'] / 1e6:.1f} M)",
                     f"{b['pruned']['extensions_per_s'] / 1e6:.1f} M", ">= 40 M"))
    for name, label, target in (("tid", "TID plan, 10x10, beam 64, 7 alphas", "<= 1.5"), ("sig", "SIG plan", "<= 1"),
                                ("std_itp", "Std-ITP plan", "<= 0.25")):
        rows.append((f"{label}, wall / CPU ms (reference kernel: {r[name] * 1e3:.2f} / {r[name + '_cpu'] * 1e3:.2f})",
                     f"{p[name] * 1e3:.2f} / {p[name + '_cpu'] * 1e3:.2f}", target))
    rows.append((f"fig3 TID trial in process, wall / CPU s, mean of lethality 0.7 and 0.9 (reference kernel: "
                 f"{fr['wall']:.2f} / {fr['cpu']:.2f})", f"{fi['wall']:.2f} / {fi['cpu']:.2f}", "<= 0.3"))
    return rows


def print_rows(rows) -> None:
    w = max(len(r[0]) for r in rows)
    print(f"{'measure':<{w}}  {'value':>14}  target")
    for name, val, target in rows:
        print(f"{name:<{w}}  {val:>14}  {target}")


def _peak_rss_of_children(proc, stop) -> int:
    """Poll the worker processes of `proc` and return the largest VmHWM (bytes) seen."""
    peak = 0
    while not stop.is_set():
        for pid in os.listdir("/proc"):
            if not pid.isdigit():
                continue
            try:
                with open(f"/proc/{pid}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
                if ppid != proc.pid:
                    continue
                with open(f"/proc/{pid}/status") as f:
                    for line in f:
                        if line.startswith("VmHWM:"):
                            peak = max(peak, int(line.split()[1]) * 1024)
            except (OSError, ValueError, IndexError):
                continue
        time.sleep(0.1)
    return peak


def _timeline(path: str, t0: float, wall: float, workers: int) -> dict:
    """Split one timed run into its parts, from the per-trial lines of benchmarks._timed."""
    per_pid: dict[str, list[tuple[float, float]]] = {}
    with open(path) as fh:
        for line in fh:
            pid, _trial, a, b = line.split()
            per_pid.setdefault(pid, []).append((float(a) - t0, float(b) - t0))
    spans = [s for v in per_pid.values() for s in v]
    busy = sum(b - a for a, b in spans)
    ends = [max(b for _, b in v) for v in per_pid.values()]
    return {
        "mean_trial_s": busy / len(spans),
        "startup_s": min(a for a, _ in spans),  # process start -> first trial starts
        "idle_tail_s": max(ends) - min(ends) if len(ends) == workers else math.nan,
        "shutdown_s": wall - max(ends),  # last trial ends -> process gone
        "processes": len(per_pid),
    }


def _bapp_run_cmd() -> list[str]:
    """The README's `bapp-run` beside this interpreter, else the same CLI as a module."""
    script = Path(sys.executable).with_name("bapp-run")
    return [str(script)] if script.exists() else [sys.executable, "-m", "bapp.cli"]


def _timed_run(tmp: str, name: str, workers: int, trials: int, extra=()) -> dict:
    """One `bapp-run` run of the default experiment: wall seconds, the peak RSS of
    one of its worker processes, and its timeline (see benchmarks._timed)."""
    import threading

    root = Path(__file__).resolve().parent.parent
    timeline = os.path.join(tmp, f"{name}.timeline")
    env = dict(os.environ, BAPP_BENCH_TIMELINE=timeline,
               PYTHONPATH=os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")])))
    cmd = _bapp_run_cmd() + [f"trials={trials}", f"workers={workers}", f"results_dir={tmp}/{name}",
                             "runner.progress=false", "runner.trial_fn=benchmarks._timed:simulate", *extra]
    t0 = time.time()
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    stop = threading.Event()
    box = {}
    th = threading.Thread(target=lambda: box.update(peak=_peak_rss_of_children(proc, stop)))
    th.start()
    _, err = proc.communicate()
    wall = time.perf_counter() - t
    stop.set()
    th.join()
    if proc.returncode != 0:
        raise RuntimeError(f"bench run failed: {err.strip()[-500:]}")
    return {"seconds": wall, "peak_worker_rss_mb": box["peak"] / 2**20, **_timeline(timeline, t0, wall, workers)}


def bench_workers(trials=50, pairs=5, extra=(), few_run=True):
    """Wall time of the default experiment (sig, 10x10, 100 rounds) with 1 and 2 workers, and
    the peak resident memory of one worker process (at `trials` and at trials // 5).

    This VM's speed drifts by 10-30 % within minutes, so `pairs` pairs of runs alternate in
    the order 1 2 | 2 1 | 1 2 ... (a slow minute then hurts both sides of a pair alike); the
    speed-up is the median of the per-pair ratios, every run is kept in bench.json. Each run
    also records its timeline: mean trial time alone vs. with both cores busy ("contention"),
    start-up, the idle tail and shut-down, which say where a shortfall comes from.
    """
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = {1: [], 2: []}
        for k in range(pairs):
            for workers in ((1, 2) if k % 2 == 0 else (2, 1)):
                runs[workers].append(_timed_run(tmp, f"w{workers}n{trials}r{k}", workers, trials, extra))
        for workers in (1, 2):
            rs = runs[workers]
            out[f"workers{workers}_trials{trials}"] = {
                "seconds": statistics.median(r["seconds"] for r in rs),
                "runs_seconds": [r["seconds"] for r in rs],
                "peak_worker_rss_mb": max(r["peak_worker_rss_mb"] for r in rs),
                "runs": rs}
        if few_run:  # the peak memory at fewer trials (not in the tiny run: the same code path)
            few = max(2, trials // 5)
            out[f"workers2_trials{few}"] = _timed_run(tmp, f"w2n{few}", 2, few, extra)
    per_pair = [a["seconds"] / b["seconds"] for a, b in zip(runs[1], runs[2])]
    contention = [b["mean_trial_s"] / a["mean_trial_s"] for a, b in zip(runs[1], runs[2])]
    out["speedup_2_vs_1"] = statistics.median(per_pair)
    out["speedup_2_vs_1_per_pair"] = per_pair
    out["speedup_2_vs_1_of_median_times"] = (out[f"workers1_trials{trials}"]["seconds"]
                                             / out[f"workers2_trials{trials}"]["seconds"])
    # a trial with both cores busy takes this many times as long as one alone (same pair)
    out["trial_time_2_vs_1"] = statistics.median(contention)
    out["trial_time_2_vs_1_per_pair"] = contention
    return out


def _ceiling_once(procs: int, trials: int, strict: bool = True, delay: float = 3.0) -> float:
    """Seconds from a common start until each of `procs` processes has run trials
    0 .. trials-1 (the same work in each, so no process waits for a longer share).
    ``strict`` False: a process that warmed up late is timed anyway (the tiny run of the test)."""
    root = Path(__file__).resolve().parent.parent
    start = time.time() + delay  # after every process has imported and warmed up
    cmd = [sys.executable, "-m", "benchmarks._ceiling", f"{start:.6f}", str(trials)]
    running = [subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, text=True) for _ in range(procs)]
    spans = []
    for p in running:
        out, _ = p.communicate()
        if p.returncode != 0:
            raise RuntimeError("benchmarks._ceiling failed")
        spans.append(tuple(float(x) for x in out.split()))
    if strict and max(b for b, _ in spans) > start + 0.1:  # a late starter would not have run side by side
        raise RuntimeError(f"benchmarks._ceiling: a process warmed up for more than {delay:g} s; rerun")
    return max(e for _, e in spans) - start


def bench_ceiling(trials=8, pairs=5, strict=True, delay=3.0):
    """What two cores give the trial work itself, with no runner: one process running
    `trials` trials alone, against two processes running them each at the same time. The
    speed-up is 2 x alone / together, per alternating pair (median reported); it bounds what
    any 2-worker run can reach on this machine at this time."""
    alone, together = [], []
    for k in range(pairs):
        for procs in ((1, 2) if k % 2 == 0 else (2, 1)):
            (alone if procs == 1 else together).append(_ceiling_once(procs, trials, strict, delay))
    ratios = [2 * a / b for a, b in zip(alone, together)]
    return {"trials_per_process": trials, "alone_s": alone, "two_at_once_s": together,
            "speedup_per_pair": ratios, "speedup": statistics.median(ratios)}


def _bapp_run_seconds(args: list[str]) -> float:
    """Wall seconds of one `bapp-run` command (the README's) in a scratch folder."""
    cmd = _bapp_run_cmd()
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        out = subprocess.run([*cmd, *args, "results_dir=r", "hydra.run.dir=h", "runner.progress=false"], cwd=tmp,
                             capture_output=True, text=True)
        took = time.perf_counter() - t
    if out.returncode != 0:
        raise RuntimeError(f"bapp-run {' '.join(args)} failed: {out.stderr.strip()[-500:]}")
    return took


def bench_mission_ratio(sides=(20, 1000), robots=15, rounds=40, pairs=2) -> dict:
    """Issue 22's mission: `robots` TID robots (radial sectors), `rounds` rounds, one trial on one
    worker, through `bapp-run`, on the small and the large map, in alternating pairs. The same
    command with one round is timed beside it, so the start-up (imports, Hydra, the pool, the
    kernels' cache) can be taken out: "mission" is the 40-round command minus the 1-round one."""
    small, big = sides
    runs: dict = {f"{side}_{n}": [] for side in sides for n in (rounds, 1)}
    for k in range(pairs):
        for side in (sides if k % 2 == 0 else sides[::-1]):
            for n in (rounds, 1):
                runs[f"{side}_{n}"].append(_bapp_run_seconds(
                    ["planner=tid", "team=radial", f"team.explorers={robots}", f"grid.rows={side}",
                     f"grid.cols={side}", f"rounds={n}", "trials=1", "workers=1", "lethality=0.7"]))
    med = {key: statistics.median(v) for key, v in runs.items()}
    mission = {side: med[f"{side}_{rounds}"] - med[f"{side}_1"] for side in sides}
    return {"sides": list(sides), "robots": robots, "rounds": rounds, "runs_s": runs, "median_s": med,
            "command_ratio": med[f"{big}_{rounds}"] / med[f"{small}_{rounds}"],
            "mission_s": {str(k): v for k, v in mission.items()},
            "mission_ratio": mission[big] / mission[small] if mission[small] > 0 else math.nan}


def threads_rows(scaling: dict) -> list[tuple[str, str, str]]:
    """The largest team on the largest map, 2 planning threads against 1, beside the most two
    threads could give (Amdahl, from the one-thread round's split: bench_scaling._thread_bounds)."""
    pts = [p for p in scaling["points"] if p["threads"] == 2 and "amdahl_bound" in p]
    if not pts:
        return []
    p = max(pts, key=lambda q: (q["robots"], q["side"]))
    return [(f"2 threads vs 1, {p['robots']} robots on {p['side']}x{p['side']} (the threads share "
             f"{100 * p['shared_share_1']:.0f} % of a one-thread round: at most {p['amdahl_bound']:.2f}x)",
             f"{p['speedup_vs_1']:.2f}x", ">= 1.6x")]


def mission_ratio_row(m: dict) -> tuple[str, str, str]:
    small, big = m["sides"]
    n = m["rounds"]
    ms, med = m["mission_s"], m["median_s"]
    whole_big, whole_small = med[f"{big}_{n}"], med[f"{small}_{n}"]
    return (f"{n}-round {m['robots']}-robot mission through bapp-run, {big}x{big} vs {small}x{small}: "
            f"whole command ({whole_big:.1f} vs {whole_small:.1f} s) "
            f"/ without start-up ({ms[str(big)]:.2f} vs {ms[str(small)]:.2f} s)",
            f"{m['command_ratio']:.2f}x / {m['mission_ratio']:.2f}x", "<= 1.3x")


USAGE = """usage: python -m benchmarks.run [--tiny OUT_DIR | --targets | --workers-only]

  (no option)     every measure; the table on stdout, outputs/bench.json (make bench)
  --targets       only the lines of the speed targets (beam scoring, plans, fig3 TID trial), in one run
  --tiny OUT_DIR  every code path at a tiny size, written to OUT_DIR/bench.json (the bench test;
                  its numbers mean nothing)
  --workers-only  the 1- vs 2-worker part alone, as JSON on stdout"""


def _bench_env(tiny: bool = False):
    """The learning environments' lines (benchmarks/bench_env.py); None without bapp[env]."""
    try:
        import gymnasium  # noqa: F401
        import pettingzoo  # noqa: F401
    except ImportError:
        return None
    from benchmarks.bench_env import bench_env

    return bench_env(tiny=tiny)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["--workers-only"]:  # the 1- vs 2-worker part alone, as JSON on stdout
        print(json.dumps({"runner": bench_workers(), "ceiling": bench_ceiling()}, indent=2))
        return 0
    if argv == ["--targets"]:
        t = bench_targets()
        print_rows(target_rows(t))
        print(json.dumps(t, indent=2))
        return 0
    tiny = len(argv) == 2 and argv[0] == "--tiny"
    if argv and not tiny:
        print(USAGE, file=sys.stderr)
        return 2
    out = Path(argv[1]) if tiny else Path("outputs")
    results = {"machine": {"python": platform.python_version(), "cpus": len(os.sched_getaffinity(0)),
                           "processor": platform.processor() or platform.machine()}, "tiny": tiny}
    if tiny:  # the same functions at sizes that take seconds, not minutes
        results["scoring_paths_per_s_T15"] = bench_scoring(n=400, m=20)
        results["targets"] = bench_targets(tiny=True)
        results["plan_seconds_10x10_beam64"] = results["targets"]["plans_s"]
        results["team_round_seconds_20x20_15_tid"] = bench_team_round(repeat=1)
        results["first_call_seconds"] = {**bench_first_call(labels=("warm",)), "cold": math.nan}
        results["runner_default_experiment"] = bench_workers(trials=3, pairs=1, extra=("rounds=2",), few_run=False)
        results["two_cores_without_runner"] = bench_ceiling(trials=1, pairs=1, strict=False, delay=1.0)
        results["joint_belief"] = bench_joint(tiny=True)
        results["scaling"] = bench_scaling(sides=(6,), teams=(2,), threads=(1, 2), rounds=1, plan_reps=1,
                                           plan_sides=(6, 8, 12), figure_path=str(out / "bench_scaling.png"))
        results["mission_ratio"] = bench_mission_ratio(sides=(6, 12), robots=2, rounds=2, pairs=1)
        results["env"] = _bench_env(tiny=True)
    else:
        results["scoring_paths_per_s_T15"] = bench_scoring()
        results["targets"] = bench_targets()
        results["plan_seconds_10x10_beam64"] = results["targets"]["plans_s"]
        results["team_round_seconds_20x20_15_tid"] = bench_team_round()
        results["first_call_seconds"] = bench_first_call()
        results["runner_default_experiment"] = bench_workers()
        results["two_cores_without_runner"] = bench_ceiling()
        results["joint_belief"] = bench_joint()
        results["scaling"] = bench_scaling()
        results["mission_ratio"] = bench_mission_ratio()
        results["env"] = _bench_env()
        from benchmarks.calibration import bench_calibration  # the verdicts' synthetic null families
        # (make calibrate adds the families drawn from 300-trial fig3 and atlas rows)
        results["calibration"] = bench_calibration(synthetic_only=True, log=lambda s: None)

    s = results["scoring_paths_per_s_T15"]
    p = results["plan_seconds_10x10_beam64"]
    rows = [
        ("candidate scoring, shannon (paths/s, T=15, 1 core)", f"{s['shannon']:,.0f}", ">= 1,000,000"),
        ("candidate scoring, be_prior (paths/s)", f"{s['be_prior']:,.0f}", ">= 1,000,000"),
        ("candidate scoring, be_literal (paths/s)", f"{s['be_literal']:,.0f}", ""),
        ("speed-up vs plain Python (shannon; median of 5 alternating pairs: "
         + ", ".join(f"{x:.0f}" for x in s["speedup_vs_python_per_pair"]) + ")", f"{s['speedup_vs_python']:,.0f}x",
         ">= 100x"),
        ("same closed form batched with numpy (paths/s)", f"{s['numpy_batched_paths_per_s']:,.0f}", ""),
        ("max |fast - plain Python| (nats)", f"{s['max_abs_diff_vs_python']:.1e}", "<= 1e-12"),
        ("std_itp plan, 10x10, beam 64 (ms)", f"{p['std_itp'] * 1e3:.2f}", "<= 3"),
        ("sig plan, 5 alphas (ms)", f"{p['sig'] * 1e3:.2f}", ""),
        ("tid plan, 7 alphas (ms)", f"{p['tid'] * 1e3:.2f}", "<= 20"),
        ("fig5 round, 15 tid robots, 20x20 (s)", f"{results['team_round_seconds_20x20_15_tid']:.3f}", "<= 0.3"),
        ("first plan in a new process, cold numba cache (s)", f"{results['first_call_seconds']['cold']:.1f}", ""),
        ("first plan in a new process, warm cache (s)", f"{results['first_call_seconds']['warm']:.2f}", ""),
    ]
    r = results["runner_default_experiment"]
    keys = [k for k in r if k.startswith("workers")]
    for k in keys:
        rows.append((f"default experiment, {k.replace('_', ', ')} (s)", f"{r[k]['seconds']:.1f}", ""))
    pairs = ", ".join(f"{x:.2f}" for x in r["speedup_2_vs_1_per_pair"])
    n = len(r["speedup_2_vs_1_per_pair"])
    rows.append((f"2 workers vs 1 worker, 50 trials (median of {n} alternating pairs: {pairs})",
                 f"{r['speedup_2_vs_1']:.2f}x", ">= 1.8x"))
    c = results["two_cores_without_runner"]
    rows.append((f"the same trials in 2 bare processes vs 1 (no runner; median of {len(c['speedup_per_pair'])} pairs: "
                 + ", ".join(f"{x:.2f}" for x in c["speedup_per_pair"]) + ")", f"{c['speedup']:.2f}x", ""))
    rows.append(("one trial's time with both cores busy vs alone (median of the pairs)",
                 f"{r['trial_time_2_vs_1']:.3f}x", ""))
    for k in keys[:2]:
        parts = r[k]["runs"]
        rows.append((f"{k.replace('_', ', ')}: start-up / idle tail / shut-down (s, medians)",
                     " / ".join(f"{statistics.median(p[x] for p in parts):.2f}"
                                for x in ("startup_s", "idle_tail_s", "shutdown_s")), ""))
    for k in keys[1:]:
        rows.append((f"peak memory of one worker, {k.replace('_', ', ')} (MB)", f"{r[k]['peak_worker_rss_mb']:.0f}",
                     "<= 300"))
    if "calibration" in results:  # not in the tiny run (it has a slow test of its own)
        from benchmarks.calibration import calibration_rows

        rows += calibration_rows(results["calibration"])
    if results.get("env"):
        from benchmarks.bench_env import env_rows

        rows += env_rows(results["env"])
    print_rows(rows)
    print("\nspeed targets, measured in this run:")
    print_rows(target_rows(results["targets"]) + [mission_ratio_row(results["mission_ratio"])]
               + threads_rows(results["scaling"]))
    out.mkdir(parents=True, exist_ok=True)
    results["when"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    from bapp.run.provenance import git_state

    results["git_commit"], results["git_dirty"] = git_state()
    bench = out / "bench.json"
    try:  # the earlier runs stay in the file, under "history" (the measurement record)
        earlier = json.loads(bench.read_text()) if bench.exists() else {}
    except (OSError, ValueError):
        earlier = {}
    history = earlier.pop("history", []) if isinstance(earlier, dict) else []
    results["history"] = history + ([earlier] if earlier else [])
    bench.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written {bench} ({len(results['history'])} earlier runs kept under 'history')")
    if not tiny:  # today's numbers in the user docs: the short table of README and docs/performance.md
        from benchmarks._tables import replace_between_markers, speed_table

        root = Path(__file__).resolve().parents[1]
        for page in (root / "README.md", root / "docs" / "performance.md"):
            if replace_between_markers(page, speed_table(results)):
                print(f"updated the speed table of {page.relative_to(root)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
