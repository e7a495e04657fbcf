"""How many claim-cells could any test decide by a given trial count? A reference for the atlas.

    python -m benchmarks.atlas_reach RESULTS_DIR TRIALS [OVERRIDE ...]

Reads the stored rows of the claim-cells that the overrides select (``experiment=atlas`` unless
another experiment is given, e.g. ``world.failure_model=per_step world.density=0.2``), keeps
each configuration's first TRIALS trials, and prints for every claim-cell:

- bapp's own verdict on those trials (the cell alone, before the across-cell control);
- the trials that a *fixed-sample* z-test would need to reach the claim's cheapest statement
  with 80 % power, if the true means and standard deviations were the ones estimated from
  those trials.

The z-test is an idealised reference, not a rule bapp could use: it looks once, knows the
effect, ignores the adjustments within a claim (Holm, Bonferroni) and across cells (e-BH), and
assumes normal means. Any test valid at every look needs more trials than it. So the count of
claim-cells it reaches by a trial budget is an upper bound on what a valid rule can decide
there (up to the estimates' own noise).
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path
from typing import Sequence

from scipy.stats import norm

from bapp import verdicts

POWER = 0.8
USAGE = "usage: python -m benchmarks.atlas_reach RESULTS_DIR TRIALS [OVERRIDE ...]"


def fixed_trials(gap: float, sd: float, level: float, power: float = POWER) -> float:
    """Trials for a one-sided z-test at ``level`` to detect a true distance ``gap`` from its
    null with probability ``power``, at standard deviation ``sd``: ``((z_level + z_power) sd /
    gap)^2``; infinite when the truth is not on the test's side of its null (``gap <= 0``)."""
    if not gap > 0:
        return math.inf
    z = norm.isf(level) + norm.ppf(power)
    return (z * sd / gap) ** 2 if sd > 0 else 1.0


def cheapest(requirements: Sequence[verdicts.Requirement], alpha: float = verdicts.ALPHA,
             power: float = POWER) -> tuple[str, float]:
    """The claim's statement that the fixed z-test reaches first, and its trials: "holds" needs
    every requirement (an ``any`` requirement: its easiest comparison) better at ``alpha / 2``;
    "does not hold" one comparison worse at ``alpha / 2``; "no difference larger than δ" one
    requirement within δ on every comparison, each side at ``alpha``."""
    def req(r):
        ns = [fixed_trials(c.mean, c.sd, alpha / 2, power) for c in r.comparisons]
        return min(ns) if r.mode == "any" else max(ns)

    cs = [c for r in requirements for c in r.comparisons]
    options = {
        verdicts.HOLDS: max(req(r) for r in requirements),
        verdicts.FAILS: min(fixed_trials(-c.mean, c.sd, alpha / 2, power) for c in cs),
        verdicts.NO_DIFFERENCE: min(max(fixed_trials(c.margin - abs(c.mean), c.sd, alpha, power)
                                        for c in r.comparisons) for r in requirements),
    }
    best = min(options, key=options.get)
    return best, options[best]


def main(argv=None) -> int:
    from bapp.figures import decide

    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2 or not argv[1].isdigit() or int(argv[1]) < 1:
        print(USAGE, file=sys.stderr)
        return 2
    results_dir, n = argv[0], int(argv[1])
    overrides = list(argv[2:])
    if not any(a.startswith("experiment=") for a in overrides):
        overrides.insert(0, "experiment=atlas")
    try:
        p = decide.plan([*overrides, f"results_dir={results_dir}", f"decide.max_trials={n}",
                         f"decide.out={Path(tempfile.gettempdir()) / 'bapp-atlas-reach'}"])
    except decide.BadInput as exc:
        print(f"bapp: {exc}", file=sys.stderr)
        return 2
    from bapp.figures.data import MissingDataError

    try:
        df = decide.load_rows(p.results_dir, p.jobs, {j.config_hash: n for j in p.jobs}, p.experiment)
    except MissingDataError as exc:
        print(f"bapp: {exc}", file=sys.stderr)
        return 2
    if df.empty:
        print(f"bapp: {results_dir}: no stored rows for these configurations", file=sys.stderr)
        return 2
    budgets = (200, 400, 800, 1600, 3200, 6400)
    needed, decided = [], 0
    print(f"{'claim':22s} {'cell':88s} {'bapp, this cell alone':30s} {'z-test reaches':28s} trials")
    for cell in decide.claim_cells(p.experiment, df, p.jobs, p.margins):
        reqs = cell.evaluate(df).requirements
        verdict = verdicts.decide(reqs).verdict
        decided += verdicts.is_decided(verdict)
        which, need = cheapest(reqs)
        needed.append(need)
        where = decide.setting_text(cell.setting, p.experiment)
        print(f"{cell.claim:22s} {where:88s} {verdict[:30]:30s} {which[:28]:28s} {need:8.0f}")
    print(f"\n{len(needed)} claim-cells; bapp decides {decided} on their own at {n} trials (before e-BH)")
    for b in budgets:
        print(f"  the fixed z-test (80 % power) reaches {sum(x <= b for x in needed)} by {b} trials")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
