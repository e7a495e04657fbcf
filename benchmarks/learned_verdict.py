"""The learned planner against TID, SIG and Std-ITP on fig3's trials, by the report's engine.

    python -m benchmarks.learned_verdict RESULTS_DIR [TRIALS]

Reads the fig3 rows of RESULTS_DIR (those ``bapp-decide experiment=fig3
planner=random,std_itp,sig,tid,learned`` ran), keeps trials 0..TRIALS-1 (default: every trial
all five planners share) and asks the engine of bapp.figures.report, per lethality and per
metric (entropy AUC, robots lost), whether ``learned`` beats each of tid, sig and std_itp:
the claim "learned is better than every one of them" and each paired comparison's outcome.
A fixed-sample test at the trial count given, not bapp-decide's sequential looks: run it once,
on the trials of bapp-decide's last look.
"""

from __future__ import annotations

import sys

from bapp import results
from bapp.figures import report

RIVALS = ("tid", "sig", "std_itp")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    df = results.load(argv[0], experiment="fig3")
    shared = None
    for p in ("learned",) + RIVALS:
        for lam in (0.7, 0.9):
            t = set(df[(df.planner == p) & ((df.lethality - lam).abs() < 1e-9)].trial)
            shared = t if shared is None else shared & t
    n = int(argv[1]) if len(argv) > 1 else len(shared)
    df = df[df.trial < n]
    summ_by_lam, _ = report._fig3(df, (0.7, 0.9), "fig3")
    print(f"trials 0..{n - 1} of fig3 (seed 0), paired by trial")
    for metric in ("auc_entropy", "robots_lost"):
        reqs = []
        for lam, summ in summ_by_lam.items():
            reqs += report.dominance("learned", RIVALS, metric).requirements(summ, None, prefix=f"λ={lam:g}:")
        decision = report.decide_claim(reqs)
        print(f"\nlearned beats {', '.join(RIVALS)} on {metric} at both λ: {decision.verdict}")
        for r in reqs:
            for c in r.comparisons:
                lo, hi = c.interval(0.95)
                print(f"  {c.key:<44} learned's advantage {c.mean:+.4f} [95 % {lo:+.4f}, {hi:+.4f}] "
                      f"(n={c.n}, δ={c.margin:g}) -> {decision.settled.get(c.key)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
