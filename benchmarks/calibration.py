"""Calibration of the verdicts: how often a comparison or a claim reads a false verdict when the
truth is known, on null families built from bapp's own paired differences and on synthetic ones
chosen to be hard (skewed, discrete, tied, constant, at the margin, at the range's ends).

Families (each with its metric's margin delta and the bound R of its differences):

- bapp's own differences, centred to mean 0 and resampled with replacement: Fig. 3 rows at 300
  trials (robots lost random - SIG at lambda 0.9 and random - Std-ITP at 0.7, entropy AUC TID -
  Std-ITP and SIG - Std-ITP at 0.7) and one atlas cell (per-path failures, gamma 0.03, density
  0.3, prior = density, lambda 0.9; both metrics); the same AUC pools shifted to +-delta;
- shifted gamma (skewness 2), the discrete -1 (0.8) / +4 (0.2), a two-point +-R null (the widest
  the range allows), all zeros (zero variance); robots lost 0 (0.8) / 5 (0.2) (mean = delta = 1)
  and its mirror at -delta;
- claims of three comparisons under the global null (SIG against each rival on robots lost,
  resampled jointly by trial; three independent two-point nulls): false "holds" and false
  "does not hold" (Holm); a claim of five advantages each exactly at delta: false "no
  difference larger than delta" (Bonferroni over the advantages).

Across cells: e-BH as bapp-decide runs it on the atlas (a decided cell runs on until e-BH keeps
its verdict), on families of 24 cells of the claim "A better than B on entropy AUC" whose truths
are known (every cell at 0; a mix of 0, +-delta and +-2 delta): the false discovery rate among
the verdicts kept, against q. e-BH's bound is a theorem; this shows the procedure as run keeps
it, and how many cells it keeps. It is not a mutation check: e-BH is conservative enough that a
rule made wrong by a factor of two would still pass here.

Rules: the report's fixed 25 trials, bapp-decide's looks (25 ... 400) and an extended run
(25 ... 800: a run finished at 400 and continued). A row passes when its count of false verdicts
is at most the pass threshold, set with scipy.stats.binom so that a true rate of 1.5 x nominal
fails with probability >= 0.95 and a rate at nominal passes with probability >= 0.95. Mutations
(twice alpha, t-tests at every look without correction, no Holm, no Bonferroni over a claim's
advantages, the plain t-test at 25 trials) must fail (tests/model/test_calibration.py).

    python -m benchmarks.calibration            # -> outputs/calibration/verdicts.json and the table
    python -m benchmarks.calibration --synthetic-only
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from bapp import verdicts as v

FORMAT = 2
NOMINAL = {"better": v.ALPHA / 2, "worse": v.ALPHA / 2, "within δ": v.ALPHA, "holds": v.ALPHA / 2,
           "does not hold": v.ALPHA / 2, "no difference": v.ALPHA}
RULES = {"fixed 25": (25,), "bapp-decide 25-400": v.default_looks(400), "extended 25-800": v.default_looks(800)}
#: the trials of each configuration whose paired differences make bapp's own null pools
POOL_TRIALS = 300
FIG3_ARGS = ["experiment=fig3", f"trials={POOL_TRIALS}"]
ATLAS_ARGS = ["experiment=atlas", "world.failure_model=per_path", "robots.explorer_malfunction=0.03",
              "world.density=0.3", "belief.prior=density", "lethality=0.9", f"trials={POOL_TRIALS}"]


# ---------------------------------------------------------------------- how many repetitions
def design(p0: float, factor: float = 1.5, power: float = 0.95) -> tuple[int, int]:
    """(repetitions, pass threshold): the fewest repetitions N with a threshold c such that
    P(count <= c | rate = factor x p0) <= 1 - power (a bad rule fails) and P(count <= c | rate =
    p0) >= power (a rule exactly at nominal passes)."""
    from scipy.stats import binom

    for n in range(100, 100000, 10):
        c = int(binom.ppf(1 - power, n, factor * p0))
        while c >= 0 and binom.cdf(c, n, factor * p0) > 1 - power:
            c -= 1
        if c >= 0 and binom.cdf(c, n, p0) >= power:
            return n, c
    raise ValueError(f"p0={p0}: no design below 100000 repetitions")


def threshold(n: int, p0: float, factor: float = 1.5, power: float = 0.95) -> int:
    from scipy.stats import binom

    c = int(binom.ppf(1 - power, n, factor * p0))
    while c >= 0 and binom.cdf(c, n, factor * p0) > 1 - power:
        c -= 1
    return c


# ---------------------------------------------------------------------- families
@dataclass
class Family:
    name: str
    draw: Callable  # (rng, reps, n) -> (reps, n) differences; or (reps, k, n) for a claim family
    bound: float
    margin: float
    truth: str  # "0", "+delta", "-delta" (comparisons) or "claim0" / "claim_delta" (claims of k comparisons, each at 0 / at δ)
    source: str = "synthetic"


def _resample(pool: np.ndarray, shift: float = 0.0) -> Callable:
    pool = np.asarray(pool, float)
    centred = pool - pool.mean(axis=-1, keepdims=True) + shift

    def draw(rng, reps, n):
        idx = rng.integers(0, centred.shape[-1], size=(reps, n))
        return centred[idx] if centred.ndim == 1 else np.moveaxis(centred[:, idx], 0, 1)

    return draw


def _two_point(lo, hi, p_hi):
    def draw(rng, reps, n):
        return np.where(rng.random((reps, n)) < p_hi, hi, lo).astype(float)
    return draw


def _gamma(rng, reps, n):
    g = np.minimum(rng.gamma(1.0, 1.0, (reps, n)), 11.0)  # skewness 2; capped so the range is known
    return g - (1.0 - np.exp(-11.0))  # E[min(G, 11)] = 1 - e^-11: mean exactly 0


def synthetic_families() -> list[Family]:
    return [
        Family("shifted gamma (skew 2)", _gamma, 11.0, 0.5, "0"),
        Family("discrete -1 (0.8) / +4 (0.2)", _two_point(-1.0, 4.0, 0.2), 4.0, 0.5, "0"),
        Family("two-point ±1 (the range's ends)", _two_point(-1.0, 1.0, 0.5), 1.0, 0.05, "0"),
        Family("zero variance (all 0)", lambda rng, reps, n: np.zeros((reps, n)), 1.0, 0.01, "0"),
        Family("robots lost 0 (0.8) / 5 (0.2), mean = δ = 1", _two_point(0.0, 5.0, 0.2), 5.0, 1.0, "+delta"),
        Family("robots lost 0 (0.8) / -5 (0.2), mean = -δ", _two_point(0.0, -5.0, 0.2), 5.0, 1.0, "-delta"),
        Family("claim of 3: two-point ±1 nulls", lambda rng, reps, n: np.where(
            rng.random((reps, 3, n)) < 0.5, 1.0, -1.0), 1.0, 0.05, "claim0"),
        # every advantage exactly at the margin: "no difference larger than δ" (one advantage
        # within δ) is false for each requirement
        Family("claim of 5: each advantage at δ (0.05 ± 0.3)", lambda rng, reps, n: 0.05 + np.where(
            rng.random((reps, 5, n)) < 0.5, 0.3, -0.3), 1.0, 0.05, "claim_delta"),
    ]


def _per_trial(results_dir: Path, planner: str, lam: float):
    from bapp.figures.data import load, per_trial

    df = load(results_dir, planner=planner, lethality=lam)
    df = df[df["trial"] < POOL_TRIALS] if not df.empty else df  # a folder may hold more (bapp-decide's)
    if df.empty:
        raise FileNotFoundError(f"{results_dir}: no rows of planner={planner} lethality={lam}")
    return per_trial(df, "calibration").set_index("trial").sort_index()


def paired(results_dir: Path, a: str, b: str, lam: float, metric: str) -> np.ndarray:
    """Per-trial advantage of ``a`` over ``b`` (lower metric is better: b - a), in trial order."""
    x, y = _per_trial(results_dir, a, lam), _per_trial(results_dir, b, lam)
    t = sorted(set(x.index) & set(y.index))
    return y.loc[t, metric].to_numpy(float) - x.loc[t, metric].to_numpy(float)


def ensure_rows(out: Path, args: list, name: str) -> Path:
    """The rows of ``args`` under ``out/name`` (bapp-run, resumable: finished trials are kept)."""
    d = (out / name).resolve()
    cmd = [sys.executable, "-m", "bapp.cli", "-m", *args, f"results_dir={d}"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return d


def bapp_families(fig3: Path, atlas: Optional[Path]) -> list[Family]:
    m_auc, m_rob = v.DEFAULT_MARGINS["auc_entropy"], v.DEFAULT_MARGINS["robots_lost"]
    fams = []
    for a, b, lam, metric in (("random", "sig", 0.9, "robots_lost"), ("random", "std_itp", 0.7, "robots_lost"),
                              ("tid", "std_itp", 0.7, "auc_entropy"), ("sig", "std_itp", 0.7, "auc_entropy")):
        d = paired(fig3, a, b, lam, metric)
        bound, margin = (100.0, m_rob) if metric == "robots_lost" else (1.0, m_auc)
        label = f"fig3 {metric} {a} − {b}, λ {lam:g}, centred"
        fams.append(Family(label, _resample(d), bound, margin, "0", "bapp"))
        if metric == "auc_entropy":
            fams.append(Family(f"fig3 {metric} {a} − {b}, λ {lam:g}, at +δ", _resample(d, margin), bound, margin,
                               "+delta", "bapp"))
            fams.append(Family(f"fig3 {metric} {a} − {b}, λ {lam:g}, at −δ", _resample(d, -margin), bound, margin,
                               "-delta", "bapp"))
    joint = np.stack([paired(fig3, "sig", b, 0.9, "robots_lost") for b in ("random", "std_itp", "tid")])
    fams.append(Family("claim of 3: SIG safest at λ 0.9, robots lost, centred", _resample(joint), 100.0, m_rob,
                       "claim0", "bapp"))
    if atlas is not None:
        for a, b, metric in (("sig", "random", "robots_lost"), ("tid", "std_itp", "auc_entropy")):
            d = paired(atlas, a, b, 0.9, metric)
            bound, margin = (100.0, m_rob) if metric == "robots_lost" else (1.0, m_auc)
            fams.append(Family(f"atlas cell {metric} {a} − {b}, centred", _resample(d), bound, margin, "0", "bapp"))
    return fams


# ---------------------------------------------------------------------- rules (and mutations)
def engine_outcomes(x, margin, bound, looks, alpha=v.ALPHA):
    """(outcome at the stop, trials at the stop) per row of ``x`` under the engine's rule."""
    p = v.p_paths(x, margin, bound, alpha=alpha)
    idx = np.asarray(looks) - 1
    out = v.read_outcome({k: a[:, idx] for k, a in p.items()}, alpha)
    s = v.stop_index(out)
    rows = np.arange(x.shape[0])
    return out[rows, s], np.asarray(looks)[s]


def ttest_outcomes(x, margin, bound, looks, alpha=v.ALPHA):
    """A mutation: the plain t-test / TOST read at every look at the fixed-sample levels (no
    spending, no anytime correction): the rule bapp used before, without its spending."""
    from scipy import stats

    outs = []
    for n in looks:
        d = x[:, :n]
        mean, sd = d.mean(1), d.std(1, ddof=1)
        se = np.where(sd > 0, sd / np.sqrt(n), np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            pb = np.where(sd > 0, stats.t.sf(mean / se, n - 1), (mean <= 0).astype(float))
            pw = np.where(sd > 0, stats.t.sf(-mean / se, n - 1), (mean >= 0).astype(float))
            pe = np.where(sd > 0, np.maximum(stats.t.sf((mean + margin) / se, n - 1),
                                             stats.t.sf((margin - mean) / se, n - 1)),
                          (np.abs(mean) >= margin).astype(float))
        outs.append(np.where(pb <= alpha / 2, v.BETTER, np.where(pw <= alpha / 2, v.WORSE,
                                                                  np.where(pe <= alpha, v.EQUIVALENT, v.UNDECIDED))))
    out = np.stack(outs, 1)
    s = v.stop_index(out)
    return out[np.arange(x.shape[0]), s], np.asarray(looks)[s]


def claim_verdicts(x3, margin, bound, looks, alpha=v.ALPHA, holm=True, rule="engine", bonferroni=True):
    """Verdicts of claims "A better than each of k rivals" (x3: reps x k x n): each comparison
    stops at its own first decided look; the claim is read when all have stopped (or at the
    last look), with the engine's claim rule (``holm=False``: the mutation)."""
    reps, k, n = x3.shape
    fn = engine_outcomes if rule == "engine" else ttest_outcomes
    stops = [fn(x3[:, j], margin, bound, looks, alpha)[1] for j in range(k)]
    rows = np.arange(reps)
    ps, es = [], []
    for j in range(k):
        lw = v.statement_wealth(x3[:, j], margin, bound, alpha)
        at = stops[j] - 1
        ps.append({t: v._pmax(a)[rows, at] for t, a in lw.items()})
        es.append({t: np.exp(a[rows, at]) for t, a in lw.items()})
    verdicts = []
    for i in range(reps):
        comps = []
        for j in range(k):
            p, e = ps[j], es[j]
            comps.append(v.Comparison(f"c{j}", "", int(stops[j][i]), 0.0, 0.0, margin, float(p["better"][i]),
                                      float(p["worse"][i]), float(max(p["below"][i], p["above"][i])), alpha, bound,
                                      float(p["more"][i]), float(p["more_worse"][i]), float(p["below"][i]),
                                      float(p["above"][i]), (np.nan, np.nan),
                                      tuple(float(e[t][i]) for t in ("better", "worse", "below", "above"))))
        verdicts.append(v.decide([v.Requirement(c.key, (c,)) for c in comps], alpha, holm=holm,
                                 bonferroni=bonferroni).verdict)
    return np.array(verdicts), np.max(np.stack(stops), 0)


# ---------------------------------------------------------------------- scoring
def false_counts(fam: Family, outcomes: np.ndarray) -> dict:
    """{error: count} of the family's false verdicts."""
    if fam.truth == "0":
        return {"better": int(np.char.startswith(outcomes.astype(str), v.BETTER).sum()),
                "worse": int(np.char.startswith(outcomes.astype(str), v.WORSE).sum())}
    if fam.truth in ("+delta", "-delta"):
        within = np.array([v.within(o) for o in outcomes])
        wrong_side = np.char.startswith(outcomes.astype(str), v.WORSE if fam.truth == "+delta" else v.BETTER)
        return {"within δ": int(within.sum()), ("worse" if fam.truth == "+delta" else "better"): int(wrong_side.sum())}
    word = np.array([v.verdict_word(o) for o in outcomes])
    if fam.truth == "claim_delta":
        return {"no difference": int((word == v.NO_DIFFERENCE).sum())}
    return {"holds": int((word == v.HOLDS).sum()), "does not hold": int((word == v.FAILS).sum())}


def score(families: list[Family], reps: int, seed: int = 0, rules: dict = RULES, alpha: float = v.ALPHA,
          mutation: Optional[str] = None, log: Callable = lambda s: None) -> dict:
    """Every family under every rule: rows with count, rate, Clopper-Pearson interval, threshold,
    pass, and the mean trials at the stop. ``mutation``: "alpha x2", "t-test at every look",
    "no Holm", "no Bonferroni" (the rule made wrong on purpose; the calibration must then fail)."""
    rows = []
    t0 = time.time()
    a = alpha * 2 if mutation == "alpha x2" else alpha
    for fi, fam in enumerate(families):
        nmax = max(max(lk) for lk in rules.values())
        x = fam.draw(np.random.default_rng([seed, fi]), reps, nmax)
        for rule, looks in rules.items():
            if fam.truth in ("claim0", "claim_delta"):
                out, stop = claim_verdicts(x, fam.margin, fam.bound, looks, a, holm=mutation != "no Holm",
                                           rule="ttest" if mutation == "t-test at every look" else "engine",
                                           bonferroni=mutation != "no Bonferroni")
            elif mutation == "t-test at every look":
                out, stop = ttest_outcomes(x, fam.margin, fam.bound, looks, a)
            else:
                out, stop = engine_outcomes(x, fam.margin, fam.bound, looks, a)
            for err, k in false_counts(fam, out).items():
                p0 = NOMINAL[err]
                c = threshold(reps, p0)
                lo, hi = v.clopper_pearson(k, reps)
                rows.append({"family": fam.name, "source": fam.source, "rule": rule, "error": f"false {err}",
                             "count": k, "reps": reps, "rate": k / reps, "low": lo, "high": hi, "nominal": p0,
                             "threshold": c, "passed": k <= c, "mean_trials": float(np.mean(stop))})
        log(f"{fam.name}: {time.time() - t0:.0f} s")
    return {"format": FORMAT, "reps": reps, "mutation": mutation, "rows": rows,
            "passed": all(r["passed"] for r in rows), "seconds": round(time.time() - t0, 1)}


# ---------------------------------------------------------------------- power and one truth, one verdict
def power(fig3: Path, reps: int = 2000, seed: int = 1) -> list[dict]:
    """The issue's power targets on differences resampled from Fig. 3 rows (not centred)."""
    targets = [("TID − Std-ITP entropy AUC lead, λ 0.7: better within 400", ("tid", "std_itp", 0.7, "auc_entropy"),
                0, 400, "better", 0.85),
               ("TID − SIG robots-lost lead, λ 0.9: better within 400", ("tid", "sig", 0.9, "robots_lost"), 0, 400,
                "better", 0.85),
               ("SIG − Std-ITP entropy AUC, λ 0.7, centred: equivalent within 800",
                ("sig", "std_itp", 0.7, "auc_entropy"), 1, 800, "equivalent", 0.75)]
    out = []
    for i, (label, (a, b, lam, metric), centre, nmax, want, target) in enumerate(targets):
        d = paired(fig3, a, b, lam, metric)
        bound, margin = (100.0, v.DEFAULT_MARGINS["robots_lost"]) if metric == "robots_lost" else \
            (1.0, v.DEFAULT_MARGINS["auc_entropy"])
        pool = d - d.mean() if centre else d
        x = pool[np.random.default_rng([seed, i]).integers(0, pool.size, (reps, nmax))]
        o, stop = engine_outcomes(x, margin, bound, v.default_looks(nmax))
        hit = np.char.startswith(o.astype(str), want)
        out.append({"target": label, "mean": float(d.mean()), "sd": float(d.std(ddof=1)), "n_pool": int(d.size),
                    "share": float(hit.mean()), "goal": target, "met": bool(hit.mean() >= target),
                    "mean_trials": float(np.mean(stop)), "reps": reps})
    return out


def noise_pool(fig3: Optional[Path], seed: int = 2) -> np.ndarray:
    """The one-truth table's noise: Fig. 3's TID − Std-ITP entropy-AUC differences at lambda 0.7,
    or 300 normal draws (sd 0.07) without rows; centred either way, because the pool's own mean
    is the true mean of a resample from it (300 normal draws have a mean of about ±0.4 δ)."""
    if fig3 is not None:
        d = paired(fig3, "tid", "std_itp", 0.7, "auc_entropy")
    else:
        d = np.random.default_rng(seed).normal(0.0, 0.07, 300)
    return d - d.mean()


def one_truth(fig3: Optional[Path], reps: int = 2000, seed: int = 2) -> list[dict]:
    """Distribution of decided outcomes at true effects 0, 0.3, 0.7, 1.0, 1.5 delta (entropy AUC
    noise: Fig. 3's TID − Std-ITP at lambda 0.7 centred, or normal sd 0.07 without rows)."""
    margin = v.DEFAULT_MARGINS["auc_entropy"]
    noise = noise_pool(fig3, seed)
    out = []
    for rule in ("bapp-decide 25-400", "extended 25-800"):
        looks = RULES[rule]
        for i, f in enumerate((0.0, 0.3, 0.7, 1.0, 1.5)):
            x = noise[np.random.default_rng([seed, i]).integers(0, noise.size, (reps, looks[-1]))] + f * margin
            o, stop = engine_outcomes(x, margin, 1.0, looks)
            kinds, counts = np.unique(o, return_counts=True)
            out.append({"rule": rule, "effect": f, "mean_trials": float(np.mean(stop)),
                        "outcomes": {str(k): int(c) for k, c in zip(kinds, counts)}, "reps": reps})
    return out


# ---------------------------------------------------------------------- across cells (e-BH)
#: the truths of the across-cell families, in margins delta of entropy AUC: one cell per value.
#: At 0 "holds" and "does not hold" are false; at +delta "does not hold" and "no difference";
#: at -delta "holds" and "no difference"; at +-2 delta one side and "no difference"
FDR_FAMILIES = {"every cell at 0": (0.0,) * 24,
                "mixed: 0, +-delta, +-2 delta": (0.0,) * 8 + (1.0, -1.0) * 4 + (2.0, -2.0) * 4}


def _wrong(verdict: str, mu: float, margin: float) -> bool:
    """Is a decided claim verdict false for "A better than B" at true mean advantage ``mu``?"""
    w = v.verdict_word(verdict)
    if w == v.HOLDS:
        return mu <= 0
    if w == v.FAILS:
        return mu >= 0
    return w == v.NO_DIFFERENCE and abs(mu) >= margin


def across_cells(fig3: Optional[Path], reps: int = 200, seed: int = 3, looks: tuple = RULES["bapp-decide 25-400"],
                 q: float = v.FDR_Q) -> list[dict]:
    """The false discovery rate of e-BH across cells as bapp-decide runs it on the atlas: each
    cell is the claim "A better than B on entropy AUC" on resampled AUC noise (:func:`noise_pool`)
    shifted to its truth, read at every look; a decided cell runs on until e-BH keeps it
    (:func:`bapp.figures.decide.keep`), and the verdicts kept at the last look are scored. Cells
    of one family share their trial draws' indices (one draw of the pool per trial and cell)."""
    from types import SimpleNamespace

    from bapp.figures import decide as D

    margin = v.DEFAULT_MARGINS["auc_entropy"]
    noise = noise_pool(fig3, seed)
    out = []
    for fi, (name, truths) in enumerate(FDR_FAMILIES.items()):
        rng = np.random.default_rng([seed, fi])
        mus = np.asarray(truths) * margin
        fdp, kept_share = np.empty(reps), np.empty(reps)
        for r in range(reps):
            x = noise[rng.integers(0, noise.size, (mus.size, looks[-1]))] + mus[:, None]
            cells = [D.ClaimCell("a_beats_b", {"cell": j}, None, None, ebh=True) for j in range(mus.size)]
            for n in looks:
                for j, cell in enumerate(cells):
                    if cell.kept:
                        continue
                    c = v.compare(x[j, :n], margin, key="auc_entropy:b-a", bound=1.0, with_cs=False)
                    D.update(cell, SimpleNamespace(requirements=[v.Requirement(c.key, (c,))]))
                D.keep(cells)
            res = D.across_cells(cells)
            shown = [(vd, mu) for vd, mu in zip(res.verdicts, mus) if v.is_decided(vd)]
            fdp[r] = sum(_wrong(vd, mu, margin) for vd, mu in shown) / max(1, len(shown))
            kept_share[r] = len(shown) / mus.size
        fdr, se = float(fdp.mean()), float(fdp.std(ddof=1) / np.sqrt(reps))
        out.append({"family": name, "cells": int(mus.size), "reps": reps, "q": q, "fdr": fdr, "se": se,
                    "high": fdr + 2.58 * se, "kept_share": float(kept_share.mean()),
                    # at or below q within Monte Carlo error: not above it at 99.5 % one-sided
                    "passed": bool(fdr - 2.58 * se <= q)})
    return out


# ---------------------------------------------------------------------- output
def table(res: dict) -> list[str]:
    lines = [f"{'family':<58} {'rule':<19} {'false verdict':<19} {'count':>11} {'rate [95 % CI]':>22} "
             f"{'nominal':>7} {'max':>4} {'trials':>6}"]
    for r in res["rows"]:
        lines.append(f"{r['family'][:58]:<58} {r['rule']:<19} {r['error']:<19} {r['count']:>5} / {r['reps']:<4} "
                     f"{100 * r['rate']:>6.2f} % [{100 * r['low']:.2f}, {100 * r['high']:.2f}] "
                     f"{100 * r['nominal']:>6.1f}% {r['threshold']:>4} {r['mean_trials']:>6.0f} "
                     + ("pass" if r["passed"] else "FAIL"))
    return lines


def bench_calibration(out="outputs/calibration", reps: Optional[int] = None, synthetic_only: bool = False,
                      log: Callable = print, fig3_dir=None, atlas_dir=None) -> dict:
    """Rows (bapp-run, resumable, under ``out`` unless ``fig3_dir`` / ``atlas_dir`` name folders
    that hold them), the scores, power and one-truth tables; written to ``out/verdicts.json``."""
    out = Path(out)
    n, c = design(v.ALPHA / 2)
    reps = reps or n
    log(f"repetitions per family and rule: {reps} (the fewest for which a true rate of 1.5 x 2.5 % fails with "
        f"probability >= 0.95 while 2.5 % passes with probability >= 0.95: pass if at most {threshold(reps, 0.025)} "
        f"false at 2.5 %, {threshold(reps, 0.05)} at 5 %; scipy.stats.binom)")
    fams = synthetic_families()
    fig3 = atlas = None
    if not synthetic_only:
        log("rows: fig3 at 300 trials and one atlas cell (bapp-run, resumable) ...")
        fig3 = ensure_rows(Path(fig3_dir or out / "fig3-300").parent, FIG3_ARGS, Path(fig3_dir or out / "fig3-300").name)
        atlas = ensure_rows(Path(atlas_dir or out / "atlas-cell-300").parent, ATLAS_ARGS,
                            Path(atlas_dir or out / "atlas-cell-300").name)
        fams = bapp_families(fig3, atlas) + fams
    res = score(fams, reps, log=log)
    from bapp.figures.decide import engine_id

    res["engine"] = engine_id()  # the engine measured: the reports show this table beside its verdicts only
    res["design"] = {"reps": reps, "threshold_2.5%": threshold(reps, 0.025), "threshold_5%": threshold(reps, 0.05)}
    if fig3 is not None:
        res["power"] = power(fig3)
    res["one_truth"] = one_truth(fig3)
    res["across_cells"] = across_cells(fig3)
    res["passed"] = res["passed"] and all(r["passed"] for r in res["across_cells"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "verdicts.json").write_text(json.dumps(res, indent=2) + "\n")
    return res


def calibration_rows(res: dict) -> list[tuple]:
    """(measure, value, target) rows of benchmarks/run.py's table."""
    return [(f"false {r['error'][6:]}: {r['family']}, {r['rule']}",
             f"{100 * r['rate']:.2f} % [{100 * r['low']:.2f}, {100 * r['high']:.2f}]", f"<= {100 * r['nominal']:g} %")
            for r in res["rows"]]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=None, help="repetitions per family and rule (default: the design's)")
    ap.add_argument("--out", default="outputs/calibration")
    ap.add_argument("--synthetic-only", action="store_true", help="skip the families drawn from bapp's rows")
    ap.add_argument("--fig3", default=None, help="results folder of experiment=fig3 trials=300 (default: under --out)")
    ap.add_argument("--atlas", default=None, help="results folder of the atlas cell at 300 trials (default: under --out)")
    a = ap.parse_args(argv)
    res = bench_calibration(a.out, a.reps, a.synthetic_only, fig3_dir=a.fig3, atlas_dir=a.atlas)
    print("\n".join(table(res)))
    for p in res.get("power", []):
        print(f"power: {p['target']}: {100 * p['share']:.1f} % (goal {100 * p['goal']:.0f} %; mean difference "
              f"{p['mean']:.4g}, sd {p['sd']:.3g}; mean trials at the stop {p['mean_trials']:.0f})")
    for t in res["one_truth"]:
        print(f"one truth ({t['rule']}), effect {t['effect']:g} δ: " + ", ".join(
            f"{k} {100 * c / t['reps']:.1f} %" for k, c in sorted(t["outcomes"].items(), key=lambda kv: -kv[1]))
            + f"; mean trials {t['mean_trials']:.0f}")
    for f in res["across_cells"]:
        print(f"across cells (e-BH, q = {f['q']:g}), {f['cells']} cells, {f['family']}: false discovery rate "
              f"{100 * f['fdr']:.2f} % (+- {100 * f['se']:.2f}), {100 * f['kept_share']:.0f} % of cells kept; "
              + ("pass" if f["passed"] else "FAIL"))
    print(f"overall: {'pass' if res['passed'] else 'FAIL'}; written {Path(a.out) / 'verdicts.json'} "
          f"({res['seconds']:.0f} s of scoring)")
    return 0 if res["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
