"""How the cost of a mission grows with the map and the team: `python -m benchmarks.bench_scaling`.

For map sides 20, 100, 300, 1000 at 15 and 500 TID explorers (T = 15, beam 64, 7 alphas), on
1 and 2 planning threads (500 robots need more than 20x20 cells: that point is left out): seconds per round, seconds per robot-plan (the round divided by its
robots), the CPU seconds per round of the process (all its threads: on a shared machine
the steadier number) and the peak memory of the process, as medians over the rounds after
the first. Each point runs in a fresh process (its peak RSS
is its own; numba's cache is warmed by a tiny mission first). Also the cost of one plan at
1000x1000 against the same plan at 20x20. Prints a table, returns a dict (``make bench``
stores it in bench.json) and draws outputs/bench_scaling.png.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

SIDES = (20, 100, 300, 1000)
TEAMS = (15, 500)
THREADS = (1, 2)
#: rounds per point; its numbers are medians over the rounds after the first, which loads the
#: window and its tables cold (0.27-0.39 s against about 0.08 s for a 500-robot round)
ROUNDS = 6

_CHILD = """
import json, resource, sys, time
def peak_mb():
    # VmHWM: this process's own peak. ru_maxrss on Linux keeps the peak of the process that
    # forked it (a make bench parent of 470 MB made every point read 467 MB)
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
from bapp import information
from bapp.model import search
from bapp.model.config import MissionConfig
from bapp.model.mission import simulate
side, n, threads, rounds = (int(x) for x in sys.argv[1:5])
# on one thread, the time of the two calls a second thread shares (the batch beam kernel and
# the stacked tables): the rest of the round stays on one thread whatever runner.threads says
inner = [0.0]
def timed(fn):
    def call(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            inner[0] += time.perf_counter() - t
    return call
if threads == 1:
    search._sweep_batch = timed(search._sweep_batch)
    information._stack_into = timed(information._stack_into)
def cfg(rows, n, rounds):
    return MissionConfig.from_dict({"grid": {"rows": rows, "cols": rows}, "team": {"explorers": n}, "rounds": rounds,
                                    "planner": {"name": "tid"}, "lethality": 0.7})
simulate(cfg(6, 2, 1), 0, 0, threads=threads)  # load the compiled kernels
ticks, cpu, shared = [], [], []
def tick():
    ticks.append(time.perf_counter())
    cpu.append(time.process_time())
    shared.append(inner[0])
# a round ends with its rows; ticking there, not through simulate's observer, keeps out the
# copies of the map (belief and truth) that an observer is given every round and bapp-run never makes
from bapp.model import mission
rows = mission._Trip.rows
def ticked(self, *a, **k):
    out = rows(self, *a, **k)
    tick()
    return out
mission._Trip.rows = ticked
inner[0] = 0.0
t0, c0 = time.perf_counter(), time.process_time()
records = simulate(cfg(side, n, rounds), 0, 0, threads=threads)
rounds_s = [b - a for a, b in zip([t0] + ticks, ticks)]
cpu_s = [b - a for a, b in zip([c0] + cpu, cpu)]
shared_s = [b - a for a, b in zip([0.0] + shared, shared)]
deployed = [sum(1 for r in records if r["round"] == k + 1) for k in range(len(ticks))]
print(json.dumps({"round_s": rounds_s, "round_cpu_s": cpu_s, "deployed": deployed,
                  "shared_s": shared_s if threads == 1 else None, "peak_rss_mb": peak_mb()}))
"""

_PLAN = """
import json, statistics, sys, time
import numpy as np
from bapp.model import team
from bapp.model.planners import PlanRequest, make_planner
from bapp.model.registry import make_config
from bapp.model.search import Grid
reps = int(sys.argv[1])
out = {}
for side in (int(x) for x in sys.argv[2:]):
    grid = Grid(side, side)
    base = (side // 2, side // 2)
    rng = np.random.default_rng(0)
    belief = rng.uniform(0.05, 0.95, side * side)
    belief[base[0] * side + base[1]] = 0.0
    lam = np.full(side * side, 0.7)
    labels = team.sectors((side, side), base, 1)
    planner = make_planner(make_config("tid"), np.random.default_rng(0))
    frame = team.round_frame(grid, labels, base, [0], 15)  # once per round, not per plan
    local_belief, local_lam = frame.local(belief), frame.local(lam)
    times = []
    for k in range(reps + 1):
        t = time.perf_counter()
        # a new belief array each time: the plan computes its 7 alphas' tables, as a round's first robot does
        req = PlanRequest(frame.grid, local_belief.copy(), local_lam, 0.05, frame.allowed(0), frame.base, 15, 0, 100)
        planner.plan(req)
        times.append(time.perf_counter() - t)
    out[side] = statistics.median(times[1:])
print(json.dumps(out))
"""


def _run(code: str, *args) -> dict:
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=root, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"bench_scaling child failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_scaling(sides=SIDES, teams=TEAMS, threads=THREADS, rounds=ROUNDS, plan_reps=15, figure=True,
                  plan_sides=(20, 100, 1000), figure_path="outputs/bench_scaling.png") -> dict:
    """Every point of the docstring; smaller ``sides``/``teams``/``plan_sides`` run the same code
    at a small size (the bench test)."""
    points = []
    for side in sides:
        for n in teams:
            if n > side * side - 1:  # more robots than cells: not a valid mission
                continue
            for th in threads:
                t = time.perf_counter()
                r = _run(_CHILD, side, n, th, rounds)
                warm = slice(1, None) if len(r["round_s"]) > 1 else slice(None)  # the first round is cold
                per_round = statistics.median(r["round_s"][warm])
                per_plan = statistics.median(s / d for s, d in zip(r["round_s"][warm], r["deployed"][warm]) if d)
                points.append({"side": side, "robots": n, "threads": th, "round_s": per_round,
                               "round_cpu_s": statistics.median(r["round_cpu_s"][warm]),
                               # one thread: the part of a round two threads can share
                               "shared_s": None if r["shared_s"] is None else statistics.median(r["shared_s"][warm]),
                               "plan_s": per_plan, "peak_rss_mb": r["peak_rss_mb"], "rounds": r["round_s"],
                               "deployed": r["deployed"], "wall_s": time.perf_counter() - t})
    _thread_bounds(points)
    small, mid, big = (str(x) for x in plan_sides)
    plan = _run(_PLAN, plan_reps, *plan_sides)
    result = {"points": points, "plan_s_20": plan[small], "plan_s_100": plan[mid], "plan_s_1000": plan[big],
              "plan_ratio_1000_vs_20": plan[big] / plan[small], "plan_ratio_1000_vs_100": plan[big] / plan[mid],
              "plan_sides": list(plan_sides)}
    if figure:
        result["figure"] = str(draw(result, figure_path))
    return result


def _thread_bounds(points: list) -> None:
    """Each multi-thread point's speed-up over the one-thread point of its map and team, and the
    most it could be: Amdahl's bound from the one-thread round split into the part the threads
    share (kernel and tables, ``shared_s``) and the rest, which stays on one thread."""
    one = {(p["side"], p["robots"]): p for p in points if p["threads"] == 1}
    for p in points:
        base = one.get((p["side"], p["robots"]))
        if p["threads"] == 1 or base is None or not base["round_s"] > 0:
            continue
        shared = min(base["shared_s"], base["round_s"])
        p["speedup_vs_1"] = base["round_s"] / p["round_s"]
        p["shared_share_1"] = shared / base["round_s"]
        p["amdahl_bound"] = base["round_s"] / (base["round_s"] - shared + shared / p["threads"])


def draw(result: dict, path="outputs/bench_scaling.png") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for n in sorted({p["robots"] for p in result["points"]}):
        for th in sorted({p["threads"] for p in result["points"]}):
            pts = sorted((p for p in result["points"] if p["robots"] == n and p["threads"] == th),
                         key=lambda p: p["side"])
            x = [p["side"] for p in pts]
            style = dict(marker="o" if th == 1 else "s", linestyle="-" if th == 1 else "--",
                         label=f"{n} robots, {th} thread{'s' if th > 1 else ''}")
            axes[0].plot(x, [p["round_s"] for p in pts], **style)
            axes[1].plot(x, [p["plan_s"] * 1e3 for p in pts], **style)
            if th == 1:
                axes[2].plot(x, [p["peak_rss_mb"] for p in pts], marker="o", label=f"{n} robots")
    for ax, title in zip(axes, ("seconds per round", "ms per robot-plan", "peak memory (MB)")):
        ax.set_xscale("log")
        ax.set_xticks(list(SIDES), [str(s) for s in SIDES])
        ax.set_xlabel("map side (cells)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=7)
    axes[2].legend(fontsize=7)
    fig.suptitle("BAPP-TID, T = 15, beam 64, 7 alphas", fontsize=9)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def table(result: dict) -> str:
    lines = ["| map | robots | threads | s per round | CPU s per round | ms per robot-plan | peak memory (MB) |",
             "|---|---|---|---|---|---|---|"]
    for p in result["points"]:
        lines.append(f"| {p['side']}×{p['side']} | {p['robots']} | {p['threads']} | {p['round_s']:.3f} | "
                     f"{p['round_cpu_s']:.3f} | {p['plan_s'] * 1e3:.2f} | {p['peak_rss_mb']:.0f} |")
    for p in result["points"]:
        if "amdahl_bound" in p:
            lines.append(f"\n{p['robots']} robots on {p['side']}x{p['side']}, {p['threads']} threads vs 1: "
                         f"{p['speedup_vs_1']:.2f}x; the threads share {100 * p['shared_share_1']:.0f} % of the "
                         f"one-thread round (kernel and tables), so at most {p['amdahl_bound']:.2f}x")
    lines.append(f"\none TID plan from the centre, whole map as region (T 15, beam 64, 7 alphas): "
                 f"20x20 {result['plan_s_20'] * 1e3:.2f} ms, 100x100 {result['plan_s_100'] * 1e3:.2f} ms, "
                 f"1000x1000 {result['plan_s_1000'] * 1e3:.2f} ms; 1000 vs 20: "
                 f"{result['plan_ratio_1000_vs_20']:.2f}x, 1000 vs 100: {result['plan_ratio_1000_vs_100']:.2f}x")
    return "\n".join(lines)


if __name__ == "__main__":
    res = bench_scaling()
    print(table(res))
    out = Path("outputs")
    out.mkdir(exist_ok=True)
    (out / "bench_scaling.json").write_text(json.dumps(res, indent=2) + "\n")
