"""A/A calibration of the verdicts (SPEC 13, issue 19): how often a claim reads "holds" or
"does not hold" when nothing differs.

A null cell is the Fig. 3 claim layout (four planner labels x two lethality labels) where
every label is in truth the *same* planner at the *same* setting on independent seeds, so
every verdict "holds" or "does not hold" is wrong. The missions are cheap on purpose (the
rule's error rate is a property of the statistics, not of the planner): Std-ITP on a 6x6
grid, T = 5, 10 rounds, lambda = 0.9, drawn once as a pool of independent trials by the
runner (``bapp-run``, resumable). Each null cell takes, for each of its 8 labels, its own
trials from the pool, without replacement within the cell (a seeded permutation per cell);
across cells the pool is reused, so the cells are not independent of each other and the
Clopper-Pearson interval, which assumes they are, is only approximate.

Both rules are scored with the report's own requirement builder
(:func:`bapp.figures.report.fig3_requirements`) and the engine:

- fixed: the first ``fixed_trials`` trials of each label, one look;
- old: the report's rule before issue 19 (:func:`old_rule`), for comparison;
- sequential: ``bapp-decide``'s procedure (:func:`bapp.figures.decide.update`: looks doubling from
  ``first`` to ``max_trials``, O'Brien-Fleming-shaped alpha spending, decided comparisons
  frozen, stop when none is undecided).

    python -m benchmarks.calibration                # 200 cells -> outputs/calibration/aa.json
    python -m benchmarks.calibration --cells 40 --pool 400   # a quick look
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

PLANNER = "std_itp"
SETTING = ["lethality=0.9", "grid.rows=6", "grid.cols=6", "path_length=5", "rounds=10"]
SETTING_TEXT = "Std-ITP, 6x6 grid, T = 5, 10 rounds, λ = 0.9 (experiment=fig3 otherwise)"
LABELS = [(p, lam) for lam in (0.7, 0.9) for p in ("random", "std_itp", "sig", "tid")]
CLAIMS = ("tid_fastest", "sig_safest", "bapp_beats_baselines")


def pool(results_dir, trials: int, workers: int = 1) -> "object":
    """Per-trial summaries (bapp.figures.data.per_trial) of ``trials`` independent null missions."""
    from bapp.figures.data import load, per_trial

    cmd = [sys.executable, "-m", "bapp.cli", "experiment=fig3", f"planner={PLANNER}", *SETTING,
           f"trials={trials}", f"workers={workers}", f"results_dir={Path(results_dir).resolve()}"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    df = load(results_dir, planner=PLANNER)
    return per_trial(df, "A/A pool").set_index("trial").sort_index()


def _summaries(pool_df, idx: np.ndarray, n: int) -> dict:
    """{λ: {planner: frame}} of a null cell: label j gets pool rows idx[j, :n] as trials 0..n-1."""
    import pandas as pd

    out: dict = {}
    for j, (p, lam) in enumerate(LABELS):
        frame = pool_df.iloc[idx[j, :n]].copy()
        frame.index = pd.RangeIndex(n, name="trial")
        out.setdefault(lam, {})[p] = frame
    return out


def score(pool_df, cells: int = 200, fixed_trials: int = 25, first: int = 10, max_trials: int = 80,
          spending: str = "obf", seed: int = 0) -> dict:
    """The false-verdict share per claim of the fixed and the sequential rule on ``cells`` null cells."""
    from bapp import verdicts
    from bapp.figures.decide import ClaimCell, update
    from bapp.figures.report import fig3_requirements

    schedule = verdicts.Schedule.doubling(first, max_trials, spending)
    need = len(LABELS) * max(max_trials, fixed_trials)
    if len(pool_df) < need:
        raise ValueError(f"--pool {len(pool_df)}: a null cell needs {need} distinct trials")
    rng = np.random.default_rng(seed)
    false = {(c, r): 0 for c in CLAIMS for r in ("old", "fixed", "sequential")}
    trials_used = {c: [] for c in CLAIMS}
    t0 = time.time()
    for _ in range(cells):
        idx = rng.permutation(len(pool_df))[:need].reshape(len(LABELS), -1)
        summ = _summaries(pool_df, idx, fixed_trials)
        for c in CLAIMS:
            reqs = fig3_requirements(c, summ)
            d = verdicts.decide(reqs)
            false[(c, "fixed")] += d.verdict in (verdicts.HOLDS, verdicts.FAILS)
            false[(c, "old")] += old_rule(reqs) in (verdicts.HOLDS, verdicts.FAILS)
        state = {c: ClaimCell(c, {}, None, None) for c in CLAIMS}
        live = set(CLAIMS)
        for n, share in zip(schedule.looks, schedule.shares):
            summ = _summaries(pool_df, idx, n)
            for c in sorted(live):
                cell = state[c]

                class _Claim:
                    requirements = fig3_requirements(c, summ)

                update(cell, _Claim, share)
                if not cell.decision.undecided:
                    live.discard(c)
                    trials_used[c].append(n)
            if not live:
                break
        for c in live:
            trials_used[c].append(schedule.looks[-1])
        for c in CLAIMS:
            false[(c, "sequential")] += state[c].decision.verdict in (verdicts.HOLDS, verdicts.FAILS)
    rows = []
    for (c, rule), k in false.items():
        lo, hi = verdicts.clopper_pearson(k, cells)
        name = {"sequential": "sequential", "fixed": f"fixed, {fixed_trials} trials",
                "old": f"old sign rule, {fixed_trials} trials"}[rule]
        rows.append({"claim": c, "rule": name,
                     "false": k, "cells": cells, "rate": k / cells, "low": lo, "high": hi,
                     "mean_trials": float(np.mean(trials_used[c])) if rule == "sequential" else float(fixed_trials)})
    return {"cells": cells, "planner": PLANNER, "setting": SETTING_TEXT + f"; pool of {len(pool_df)} trials; "
            f"sequential looks {', '.join(map(str, schedule.looks))} ({spending})",
            "seconds": round(time.time() - t0, 1), "rows": rows}


def old_rule(reqs) -> str:
    """The report's rule before issue 19, for comparison: every comparison on its own at 95 %
    (here the t interval; it was a bootstrap one), a claim fails as soon as one pair is against
    ("beats": worse on a metric and better on none), holds when all are for."""
    from bapp import verdicts

    signs = []
    for r in reqs:
        o = [c.outcome for c in r.comparisons]
        better, worse = verdicts.BETTER in o, verdicts.WORSE in o
        if r.mode == "any":
            signs.append(1 if better and not worse else -1 if worse and not better else 0)
        else:
            signs.append(1 if better else -1 if worse else 0)
    if any(x < 0 for x in signs):
        return verdicts.FAILS
    return verdicts.HOLDS if all(x > 0 for x in signs) else verdicts.UNDECIDED_CLAIM


def bench_calibration(cells: int = 200, pool_trials: int = 1600, out="outputs/calibration") -> dict:
    """The benchmark line: the pool (resumable, under ``out``), the scores, written to aa.json."""
    out = Path(out)
    p = pool(out / "results", pool_trials)
    res = score(p, cells=cells, max_trials=min(40, pool_trials // len(LABELS)))
    out.mkdir(parents=True, exist_ok=True)
    (out / "aa.json").write_text(json.dumps(res, indent=2) + "\n")
    return res


def calibration_rows(res: dict) -> list[tuple]:
    """(measure, value, target) rows of benchmarks/run.py's table."""
    return [(f"A/A false holds + does not hold, {r['claim']}, {r['rule']} ({r['cells']} null cells)",
             f"{100 * r['rate']:.1f} % [{100 * r['low']:.1f}, {100 * r['high']:.1f}]", "<= 5 %")
            for r in res["rows"]]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, default=200)
    ap.add_argument("--pool", type=int, default=1600, help="independent null trials drawn by the runner")
    ap.add_argument("--out", default="outputs/calibration")
    a = ap.parse_args(argv)
    res = bench_calibration(a.cells, a.pool, a.out)
    for name, val, target in calibration_rows(res):
        print(f"{name:<80} {val:>22}  {target}")
    print(f"written {Path(a.out) / 'aa.json'} ({res['seconds']:.0f} s of scoring)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
