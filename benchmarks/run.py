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

from bapp.config import MissionConfig
from bapp.information import _tables_unchecked, score_flat
from bapp.planners import PlanRequest, make_planner
from bapp.registry import make_config
from bapp.search import Grid, allowed_cells, random_walk
from benchmarks.bench_joint import bench_joint
from benchmarks.bench_scaling import bench_scaling


def _median_time(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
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
    """Reference: the SPEC section 4 Shannon objective in plain Python (no numpy, no numba)."""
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


def bench_scoring(T=15, n=200_000):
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
    m = 2000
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


def bench_plans():
    req = _request(10, 10)
    out = {}
    for name in ("std_itp", "sig", "tid"):
        planner = make_planner(make_config(name, beam_width=64), np.random.default_rng(0))
        out[name] = _median_time(lambda: planner.plan(req), 30)
    return out


def bench_team_round():
    """One fig5 round: 15 tid robots on 20x20 (each in its sector), T = 15, on a mid-mission belief."""
    from bapp import team
    from bapp.mission import initial_belief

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

    return _median_time(one_round, 5)


def bench_first_call():
    """Seconds to import bapp and plan once in a fresh process: cold (empty numba cache) and warm."""
    code = ("import time; t=time.perf_counter(); import numpy as np; from bapp.registry import make_config;"
            "from bapp.planners import make_planner; from benchmarks.run import _request;"
            "make_planner(make_config('tid'), np.random.default_rng(0)).plan(_request(10,10));"
            "print(time.perf_counter()-t)")
    root = Path(__file__).resolve().parent.parent
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("cold", "warm"):
            env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
            out = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True)
            res[label] = float(out.stdout.strip().splitlines()[-1]) if out.returncode == 0 else math.nan
    return res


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


def _timed_run(tmp: str, name: str, workers: int, trials: int) -> dict:
    """One `bapp-run` run of the default experiment: wall seconds, the peak RSS of
    one of its worker processes, and its timeline (see benchmarks._timed)."""
    import threading

    root = Path(__file__).resolve().parent.parent
    timeline = os.path.join(tmp, f"{name}.timeline")
    env = dict(os.environ, BAPP_BENCH_TIMELINE=timeline,
               PYTHONPATH=os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")])))
    script = Path(sys.executable).with_name("bapp-run")  # the command of the README
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "bapp.cli"]
    cmd += [f"trials={trials}", f"workers={workers}",
           f"results_dir={tmp}/{name}", "runner.progress=false", "runner.trial_fn=benchmarks._timed:simulate"]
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


def bench_workers(trials=50, pairs=5):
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
                runs[workers].append(_timed_run(tmp, f"w{workers}n{trials}r{k}", workers, trials))
        for workers in (1, 2):
            rs = runs[workers]
            out[f"workers{workers}_trials{trials}"] = {
                "seconds": statistics.median(r["seconds"] for r in rs),
                "runs_seconds": [r["seconds"] for r in rs],
                "peak_worker_rss_mb": max(r["peak_worker_rss_mb"] for r in rs),
                "runs": rs}
        few = max(2, trials // 5)
        out[f"workers2_trials{few}"] = _timed_run(tmp, f"w2n{few}", 2, few)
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


def _ceiling_once(procs: int, trials: int) -> float:
    """Seconds from a common start until each of `procs` processes has run trials
    0 .. trials-1 (the same work in each, so no process waits for a longer share)."""
    root = Path(__file__).resolve().parent.parent
    start = time.time() + 3.0  # after every process has imported and warmed up
    cmd = [sys.executable, "-m", "benchmarks._ceiling", f"{start:.6f}", str(trials)]
    running = [subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, text=True) for _ in range(procs)]
    spans = []
    for p in running:
        out, _ = p.communicate()
        if p.returncode != 0:
            raise RuntimeError("benchmarks._ceiling failed")
        spans.append(tuple(float(x) for x in out.split()))
    if max(b for b, _ in spans) > start + 0.1:  # a late starter would not have run side by side
        raise RuntimeError("benchmarks._ceiling: a process warmed up for more than 3 s; rerun")
    return max(e for _, e in spans) - start


def bench_ceiling(trials=8, pairs=5):
    """What two cores give the trial work itself, with no runner: one process running
    `trials` trials alone, against two processes running them each at the same time. The
    speed-up is 2 x alone / together, per alternating pair (median reported); it bounds what
    any 2-worker run can reach on this machine at this time."""
    alone, together = [], []
    for k in range(pairs):
        for procs in ((1, 2) if k % 2 == 0 else (2, 1)):
            (alone if procs == 1 else together).append(_ceiling_once(procs, trials))
    ratios = [2 * a / b for a, b in zip(alone, together)]
    return {"trials_per_process": trials, "alone_s": alone, "two_at_once_s": together,
            "speedup_per_pair": ratios, "speedup": statistics.median(ratios)}


def main() -> int:
    if sys.argv[1:] == ["--workers-only"]:  # the 1- vs 2-worker part alone, as JSON on stdout
        print(json.dumps({"runner": bench_workers(), "ceiling": bench_ceiling()}, indent=2))
        return 0
    results = {"machine": {"python": platform.python_version(), "cpus": len(os.sched_getaffinity(0)),
                           "processor": platform.processor() or platform.machine()}}
    results["scoring_paths_per_s_T15"] = bench_scoring()
    results["plan_seconds_10x10_beam64"] = bench_plans()
    results["team_round_seconds_20x20_15_tid"] = bench_team_round()
    results["first_call_seconds"] = bench_first_call()
    results["runner_default_experiment"] = bench_workers()
    results["two_cores_without_runner"] = bench_ceiling()
    results["joint_belief"] = bench_joint()
    results["scaling"] = bench_scaling()
    from benchmarks.calibration import bench_calibration, calibration_rows  # A/A verdicts (issue 19)
    results["calibration"] = bench_calibration()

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
    rows += calibration_rows(results["calibration"])
    w = max(len(r[0]) for r in rows)
    print(f"{'measure':<{w}}  {'value':>14}  target")
    for name, val, target in rows:
        print(f"{name:<{w}}  {val:>14}  {target}")
    out = Path("outputs")
    out.mkdir(exist_ok=True)
    (out / "bench.json").write_text(json.dumps(results, indent=2) + "\n")
    print("written outputs/bench.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
