"""The verdict engine (SPEC section 13): paired comparisons -> four outcomes, claims -> four
verdicts, with each false verdict's rate controlled.

Pure functions over per-trial paired differences: no I/O, no figures, no pandas. The report
(:mod:`bapp.figures.report`), the atlas and ``bapp-decide`` (:mod:`bapp.figures.decide`) call it.

Conventions
-----------
A **comparison** of A against B is given the per-trial paired differences oriented so that a
*positive* value is in A's favour (for a lower-is-better metric pass ``B - A``). With the
practical margin ``delta`` of its metric it reads (``alpha`` = 0.05):

- *better* / *worse*: the one-sided t-test for that side rejects at ``alpha / 2``, i.e. the
  two-sided ``1 - alpha`` interval excludes 0 on that side;
- *equivalent within delta*: the two one-sided tests (TOST, ``statsmodels``) reject at
  ``alpha``, i.e. the ``1 - 2 alpha`` interval lies inside ``(-delta, delta)``;
- *undecided* otherwise (better/worse take precedence over equivalent, as in SPEC 13).

A **claim** is a list of :class:`Requirement` s (e.g. "TID beats Std-ITP on entropy AUC"; a
requirement of mode ``any`` is met by being better on at least one of its comparisons, as in
"BAPP beats a baseline on entropy AUC or robots lost"). With p-values ``p_better``,
``p_worse``, ``p_equiv`` per comparison:

- **holds** (intersection-union test): every requirement is better at ``alpha / 2`` (an
  ``any`` requirement of m comparisons: its smallest ``p_better`` times m, Bonferroni);
- **does not hold**: Holm over all the claim's comparisons' ``p_worse`` rejects one at
  ``alpha / 2``;
- **no difference larger than delta**: a requirement that is not better has every one of its
  comparisons equivalent after Holm over all the claim's ``p_equiv`` at ``alpha``;
- **undecided** otherwise.

When nothing differs, false "holds" <= alpha/2 and false "does not hold" <= alpha/2, so the two
together stay <= alpha = 5 %. Across the cells of the atlas :func:`fdr_verdicts` applies
Benjamini-Hochberg (q = 0.05) to the decided verdicts.

Sequential looks (``bapp-decide``) use a group-sequential design with Bonferroni-split alpha
spending over a schedule of looks fixed in advance (:class:`Schedule`): look k may spend the
share ``s_k`` of alpha (``sum s_k = 1``), and a hypothesis' sequential p-value is
``min_k p_k / s_k``. By the union bound ``P(min_k p_k / s_k <= a) <= sum_k a s_k = a`` whatever
the dependence between looks, so the claim rules above apply unchanged to sequential p-values.
The shares follow the O'Brien-Fleming-shaped spending function of Lan and DeMets by default
(little spent early, most at the last look) or are equal (Pocock-like). This is conservative
next to exact group-sequential boundaries (which need the joint law of the looks); chosen
because it is valid with no distributional assumption across looks and is simple to check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

ALPHA = 0.05  # each claim's false-verdict budget when nothing differs (SPEC 13)
FDR_Q = 0.05  # Benjamini-Hochberg level across the atlas's cells (SPEC 13)
#: a comparison with fewer paired trials is never decided (a t-test on 2-4 values says little
#: and its normal approximation is poor)
MIN_TRIALS = 5

BETTER, WORSE, EQUIVALENT, UNDECIDED = "better", "worse", "equivalent within δ", "undecided"
OUTCOMES = (BETTER, WORSE, EQUIVALENT, UNDECIDED)
HOLDS, FAILS, NO_DIFFERENCE, UNDECIDED_CLAIM = "holds", "does not hold", "no difference larger than δ", "undecided"
VERDICTS = (HOLDS, FAILS, NO_DIFFERENCE, UNDECIDED_CLAIM)

#: practical margins delta per metric, and why (the config's report.margins repeats them;
#: docs/model.md "Practical margins"). rounds_to_half is a share of the rounds run.
DEFAULT_MARGINS = {
    "auc_entropy": 0.01,  # 1 % of the initial entropy, averaged over the mission
    "final_entropy": 0.01,  # 1 % of the initial entropy left at the end
    "robots_lost": 1.0,  # one robot per trial
    "rounds_to_half": 0.05,  # 5 % of the rounds run (scaled by rounds in margin_for)
}
RELATIVE_MARGINS = ("rounds_to_half",)

_Z975, _Z80 = 1.959963984540054, 0.8416212335729143


def margin_for(metric: str, margins: Optional[dict] = None, rounds: Optional[float] = None) -> float:
    """The absolute margin of ``metric``: from ``margins`` (default :data:`DEFAULT_MARGINS`),
    times the rounds run for the metrics in :data:`RELATIVE_MARGINS`."""
    m = dict(DEFAULT_MARGINS, **(margins or {}))
    if metric not in m:
        raise ValueError(f"report.margins.{metric}: no margin for this metric; allowed: {', '.join(sorted(m))}")
    d = float(m[metric])
    if metric in RELATIVE_MARGINS:
        if rounds is None or not math.isfinite(rounds):
            raise ValueError(f"report.margins.{metric}: a share of the rounds needs the rounds run")
        d *= float(rounds)
    return d


def check_margins(margins: dict) -> dict:
    """``margins`` as floats; ValueError naming the key, the value and what is allowed."""
    out = {}
    for k, v in dict(margins).items():
        if k not in DEFAULT_MARGINS:
            raise ValueError(f"report.margins.{k}={v!r}: unknown metric; allowed: {', '.join(DEFAULT_MARGINS)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < math.inf):
            raise ValueError(f"report.margins.{k}={v!r}: must be a finite number > 0")
        out[k] = float(v)
    return out


# ---------------------------------------------------------------------- one comparison
@dataclass(frozen=True)
class Comparison:
    """One paired comparison "A against B on a metric": the estimate of A's advantage (mean
    per-trial difference), its intervals, its margin and its three one-sided p-values."""

    key: str  # identifies the comparison within its claim (stable across looks)
    metric: str
    n: int
    mean: float
    sd: float
    margin: float
    p_better: float
    p_worse: float
    p_equiv: float  # TOST: the larger of the two one-sided p-values
    alpha: float = ALPHA

    def interval(self, level: float) -> tuple[float, float]:
        """The two-sided Student-t interval of the mean advantage at ``level``."""
        if self.n < 2 or not math.isfinite(self.sd):
            return math.nan, math.nan
        from scipy import stats

        half = float(stats.t.ppf(0.5 + level / 2, self.n - 1)) * self.sd / math.sqrt(self.n)
        return self.mean - half, self.mean + half

    @property
    def ci(self) -> tuple[float, float]:
        """The 1 - alpha interval (better / worse)."""
        return self.interval(1 - self.alpha)

    @property
    def tost_ci(self) -> tuple[float, float]:
        """The 1 - 2 alpha interval (equivalence)."""
        return self.interval(1 - 2 * self.alpha)

    @property
    def half_width(self) -> float:
        lo, hi = self.ci
        return 0.5 * (hi - lo)

    @property
    def mde80(self) -> float:
        """Smallest true difference a two-sided 5 % test finds with 80 % power at this n
        (normal approximation)."""
        if self.n < 2 or not math.isfinite(self.sd):
            return math.nan
        return (_Z975 + _Z80) * self.sd / math.sqrt(self.n)

    @property
    def outcome(self) -> str:
        """The comparison on its own (no adjustment within a claim)."""
        if self.n < MIN_TRIALS:
            return UNDECIDED
        if self.p_better <= self.alpha / 2:
            return BETTER
        if self.p_worse <= self.alpha / 2:
            return WORSE
        if self.p_equiv <= self.alpha:
            return EQUIVALENT
        return UNDECIDED


def compare(diff, margin: float, key: str = "", metric: str = "", alpha: float = ALPHA) -> Comparison:
    """The comparison of the paired differences ``diff`` (positive = in A's favour; NaN pairs
    dropped) with practical margin ``margin`` > 0."""
    d = np.asarray(diff, dtype=float)
    d = d[np.isfinite(d)]
    n = int(d.size)
    if not (margin > 0 and math.isfinite(margin)):
        raise ValueError(f"margin={margin!r}: must be a finite number > 0")
    if n < 2:
        mean = float(d[0]) if n else math.nan
        return Comparison(key, metric, n, mean, math.nan, margin, 1.0, 1.0, 1.0, alpha)
    mean, sd = float(d.mean()), float(d.std(ddof=1))
    if sd == 0.0:
        # every pair differs by the same amount: the t statistics are infinite; the sign of
        # the mean (and whether it lies inside the margin) is then all the data say
        return Comparison(key, metric, n, mean, 0.0, margin, float(not mean > 0), float(not mean < 0),
                          float(not abs(mean) < margin), alpha)
    from scipy import stats

    # The three one-sided t-tests in one scipy call. statsmodels' ttost_paired / ttest_1samp
    # give the same p-values (tests/model/test_verdicts.py checks) but cost ~1.8 ms per
    # comparison against ~0.1 ms here, which the A/A calibration (tens of thousands of
    # comparisons) feels.
    se = sd / math.sqrt(n)
    t = np.array([mean / se, -mean / se, (mean + margin) / se, (margin - mean) / se])
    p_better, p_worse, p_low, p_up = (float(x) for x in stats.t.sf(t, n - 1))
    p_equiv = max(p_low, p_up)
    return Comparison(key, metric, n, mean, sd, margin, p_better, p_worse, p_equiv, alpha)


# ---------------------------------------------------------------------- claims
@dataclass(frozen=True)
class Requirement:
    """What a claim needs of one pair: mode ``all`` = better on each comparison (give one
    comparison per requirement to keep the test simple), ``any`` = better on at least one."""

    label: str
    comparisons: tuple
    mode: str = "all"


@dataclass(frozen=True)
class Decision:
    """A claim's verdict, the p-value behind each possible verdict, and, per comparison key,
    what the claim-level tests make of it (better / worse / equivalent / undecided)."""

    verdict: str
    p_holds: float  # IUT: compare with alpha/2
    p_fails: float  # Holm's smallest adjusted p_worse: compare with alpha/2
    p_nodiff: float  # smallest over unmet requirements of the adjusted p_equiv: compare with alpha
    settled: dict = field(default_factory=dict)  # comparison key -> claim-level outcome
    alpha: float = ALPHA

    @property
    def p_directional(self) -> float:
        """One p-value for "holds or does not hold" (Bonferroni over the two sides, on the
        alpha scale): the cell's p-value for Benjamini-Hochberg."""
        return min(1.0, 2.0 * min(self.p_holds, self.p_fails))

    @property
    def undecided(self) -> list:
        return [k for k, v in self.settled.items() if v == UNDECIDED]


def _holm(p: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values.

    Written out (six lines) instead of ``statsmodels.stats.multitest.multipletests(method=
    "holm")``, which gives the same values (tests/model/test_verdicts.py checks) but runs a full
    ``gc.collect()`` on every call: 0.26 s per call measured here, against microseconds; the
    A/A calibration adjusts tens of thousands of claims."""
    p = np.clip(np.asarray(p, dtype=float), 0.0, 1.0)
    m = p.size
    if m == 0:
        return p
    order = np.argsort(p, kind="stable")
    adj = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adj
    return out


def _req_better(r: Requirement) -> float:
    ps = [c.p_better if c.n >= MIN_TRIALS else 1.0 for c in r.comparisons]
    if r.mode == "any":
        return min(1.0, len(ps) * min(ps))
    return max(ps)


def decide(requirements: Sequence[Requirement], alpha: float = ALPHA) -> Decision:
    """The claim's verdict from its requirements (see the module docstring)."""
    comps = [c for r in requirements for c in r.comparisons]
    if not comps:
        return Decision(UNDECIDED_CLAIM, 1.0, 1.0, 1.0, {}, alpha)
    ok = np.array([c.n >= MIN_TRIALS for c in comps])
    worse = np.where(ok, _holm([c.p_worse for c in comps]), 1.0)
    equiv = np.where(ok, _holm([c.p_equiv for c in comps]), 1.0)
    adj_w = {c.key: float(w) for c, w in zip(comps, worse)}
    adj_e = {c.key: float(e) for c, e in zip(comps, equiv)}
    p_fails = float(worse.min())
    p_holds = max(_req_better(r) for r in requirements)
    p_nodiff = 1.0
    for r in requirements:
        if _req_better(r) > alpha / 2:
            p_nodiff = min(p_nodiff, max(adj_e[c.key] for c in r.comparisons))
    settled = {}
    for r in requirements:
        m = len(r.comparisons) if r.mode == "any" else 1
        for c in r.comparisons:
            if c.n >= MIN_TRIALS and c.p_better <= alpha / 2 / m:
                settled[c.key] = BETTER
            elif adj_w[c.key] <= alpha / 2:
                settled[c.key] = WORSE
            elif adj_e[c.key] <= alpha:
                settled[c.key] = EQUIVALENT
            else:
                settled[c.key] = UNDECIDED
    if p_fails <= alpha / 2:
        verdict = FAILS
    elif p_holds <= alpha / 2:
        verdict = HOLDS
    elif p_nodiff <= alpha:
        verdict = NO_DIFFERENCE
    else:
        verdict = UNDECIDED_CLAIM
    return Decision(verdict, p_holds, p_fails, p_nodiff, settled, alpha)


def claim_p(decision: Decision) -> float:
    """The p-value (alpha scale) behind a decided verdict (1 for undecided)."""
    if decision.verdict in (HOLDS, FAILS):
        return decision.p_directional
    if decision.verdict == NO_DIFFERENCE:
        return decision.p_nodiff
    return 1.0


# ---------------------------------------------------------------------- across cells
@dataclass(frozen=True)
class FdrResult:
    verdicts: list  # adjusted verdict per cell (demoted cells read undecided)
    decided: int  # decided cells after the adjustment
    expected_wrong: float  # q x decided: Benjamini-Hochberg's bound on the expected false decisions


def fdr_verdicts(decisions: Sequence[Decision], q: float = FDR_Q) -> FdrResult:
    """Benjamini-Hochberg at ``q`` across cells, in two families: the directional verdicts
    (holds / does not hold, p = :attr:`Decision.p_directional` of every cell) and the
    equivalence verdicts (no difference, p = ``p_nodiff`` of every cell). A decided cell keeps
    its verdict if its family's BH rejects it; otherwise it reads undecided. Each family's
    false discovery rate is <= q, so the decided cells hold about q x decided wrong ones at most."""
    if not decisions:
        return FdrResult([], 0, 0.0)
    from scipy.stats import false_discovery_control

    dir_ok = false_discovery_control([d.p_directional for d in decisions], method="bh") <= q
    eq_ok = false_discovery_control([min(1.0, d.p_nodiff) for d in decisions], method="bh") <= q
    out = []
    for d, a, b in zip(decisions, dir_ok, eq_ok):
        if d.verdict in (HOLDS, FAILS) and a:
            out.append(d.verdict)
        elif d.verdict == NO_DIFFERENCE and b:
            out.append(d.verdict)
        else:
            out.append(UNDECIDED_CLAIM)
    decided = sum(v != UNDECIDED_CLAIM for v in out)
    return FdrResult(out, decided, q * decided)


# ---------------------------------------------------------------------- sequential looks
SPENDINGS = ("obf", "pocock")


@dataclass(frozen=True)
class Schedule:
    """Looks after ``looks[k]`` trials (increasing, fixed in advance); look k spends the share
    ``shares[k]`` of alpha (they sum to 1)."""

    looks: tuple
    spending: str = "obf"

    @classmethod
    def doubling(cls, first: int, max_trials: int, spending: str = "obf") -> "Schedule":
        """Looks at first, 2 first, 4 first, ... and max_trials last."""
        if not (isinstance(first, int) and first >= MIN_TRIALS):
            raise ValueError(f"decide.first_trials={first!r}: must be an integer >= {MIN_TRIALS}")
        if not (isinstance(max_trials, int) and max_trials >= first):
            raise ValueError(f"decide.max_trials={max_trials!r}: must be an integer >= the first look ({first})")
        looks, n = [], first
        while n < max_trials:
            looks.append(n)
            n *= 2
        looks.append(max_trials)
        return cls(tuple(looks), spending)

    def __post_init__(self):
        if self.spending not in SPENDINGS:
            raise ValueError(f"decide.spending={self.spending!r}: allowed: {', '.join(SPENDINGS)}")
        if not self.looks or any(b <= a for a, b in zip(self.looks, self.looks[1:])):
            raise ValueError(f"looks={self.looks!r}: must be increasing")

    @property
    def shares(self) -> tuple:
        k = len(self.looks)
        if self.spending == "pocock":
            return tuple([1.0 / k] * k)
        from scipy.stats import norm

        # Lan-DeMets O'Brien-Fleming-shaped spending f(t) = 2 - 2 Phi(z_{1-alpha/2} / sqrt(t))
        # at the information fractions t = n_k / n_K, as shares of f(1) = alpha
        z = norm.isf(ALPHA / 2)
        t = np.asarray(self.looks, dtype=float) / self.looks[-1]
        f = 2.0 * norm.sf(z / np.sqrt(t)) / ALPHA
        f[-1] = 1.0
        return tuple(np.diff(np.concatenate([[0.0], f])).tolist())

    def look_of(self, n: int) -> Optional[int]:
        """Index of the look at ``n`` trials (None if none is scheduled there)."""
        return self.looks.index(n) if n in self.looks else None


def sequential(c: Comparison, share: float, previous: Optional[Comparison] = None) -> Comparison:
    """Comparison ``c`` of look k with its p-values turned into sequential ones:
    ``min(previous sequential p, p_k / share_k)`` (capped at 1)."""
    def p(name):
        now = min(1.0, getattr(c, name) / share) if share > 0 else 1.0
        return min(now, getattr(previous, name)) if previous is not None else now

    return replace(c, p_better=p("p_better"), p_worse=p("p_worse"), p_equiv=p("p_equiv"))


# ---------------------------------------------------------------------- calibration
def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial interval of k successes in n (statsmodels)."""
    from statsmodels.stats.proportion import proportion_confint

    lo, hi = proportion_confint(k, n, alpha=1 - level, method="beta")
    return float(lo), float(hi)
