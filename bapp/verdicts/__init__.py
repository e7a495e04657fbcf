"""The verdict engine: paired comparisons -> outcomes, claims -> verdicts, with each false
verdict's rate bounded at every number of trials, however often the results are looked at.

Pure functions over per-trial paired differences: no I/O, no figures, no pandas. The report
(:mod:`bapp.figures.report`), the atlas and ``bapp-decide`` (:mod:`bapp.figures.decide`) call it.

Comparisons: tests by betting
-----------------------------
A **comparison** of A against B is given the per-trial paired differences in trial order,
oriented so that a *positive* value is in A's favour (for a lower-is-better metric pass
``B - A``), and the known bound ``R`` of those differences (every difference lies in
``[-R, R]``: 1 for entropy AUC and final entropy, the robots a mission can lose for robots
lost, the rounds run for rounds to 50 % entropy). Each statement about the true mean
difference ``mu`` is a one-sided sequential test *by betting* (Waudby-Smith and Ramdas 2023,
"Estimating means of bounded random variables by betting", JRSSB): to test ``mu <= m`` a
gambler starts with wealth 1 and stakes, before trial ``i``, a fraction ``lam_i >= 0`` chosen
from trials ``1..i-1`` only, so her wealth is ``K_n = prod_i (1 + lam_i (x_i - m))``. With
``lam_i <= c / (m + R)`` (``c < 1``) the wealth stays positive, and if ``mu <= m`` it is a
nonnegative supermartingale, so by Ville's inequality ``P(sup_n K_n >= 1/a) <= a``: the
probability that the wealth *ever* reaches ``1/a`` is at most ``a``, whatever the distribution
of the differences in ``[-R, R]`` (skewed, tied, discrete, constant), at any trial count and
however many looks. The stakes are their *predictable plug-in*, tuned to a horizon of
``H_i = max(HORIZON, i)`` trials (:data:`HORIZON` = 400): ``lam_i = sqrt(2 log(1 / level) /
(v_i H_i))`` on a running, shrunk estimate ``v_i`` of the variance, within the cap
``c / (m + R)``. That is the stake whose wealth grows fastest at trial ``H`` for an effect just
large enough to be found there, so the test adapts to the spread of the data rather than to the
width of their range; past trial 400 the stakes shrink as the trials grow, so that a smaller
effect, found only on a longer run, still makes the wealth grow. ``H_i`` depends on the trial's
index only, never on the run's last look (``decide.max_trials``), so a run extended later is
read by the same test (any predictable stakes keep Ville's bound; the choice only moves power).
The anytime-valid p-value of the statement is ``1 / max_{n' <= n} K_n'``.

The statements and their levels (``alpha`` = 0.05):

- *better*: ``mu <= 0`` rejected at ``alpha / 2``; *worse*: ``mu >= 0`` rejected at ``alpha / 2``;
- *by more than delta*: ``mu <= delta`` (or ``mu >= -delta``) rejected at ``alpha / 2``;
- *within delta*: ``mu >= delta`` and ``mu <= -delta`` each rejected at ``alpha`` (the two
  one-sided tests of equivalence, as TOST, with betting tests in place of t-tests).

The **outcome** of a comparison is read from the statements established so far:

- ``better by more than δ``; ``better by less than δ`` (better and ``mu < delta``); ``better``
  (magnitude against delta unresolved); the same three for ``worse``;
- ``equivalent within δ`` (``-delta < mu < delta``, sign unresolved); ``undecided`` otherwise.

Each outcome string starts with better, worse, equivalent or undecided. ``bapp-decide`` stops a
comparison at the first look where it is not undecided, so a given true effect leads to one
verdict run after run: the first statement a test can establish is the one whose margin the
truth clears most widely (0 for a true effect beyond about ``delta / 2``, ``delta`` for a
smaller one), and the finer wording says which side of delta the truth lies when the data
also show it. False rates when the truth is at the boundary of the statement: *better* or
*worse* <= ``alpha / 2`` each at ``mu = 0``; *equivalent* (or *by less than δ*) <= ``alpha``
at ``mu = ±delta``.

Claims
------
A **claim** is a list of :class:`Requirement` s (e.g. "TID beats Std-ITP on entropy AUC"; a
requirement of mode ``any`` is met by being better on at least one of its comparisons, as in
"BAPP beats a baseline on entropy AUC or robots lost"):

- **holds** (intersection-union, no adjustment): every requirement is met (an ``any``
  requirement of m comparisons: its smallest ``p_better`` times m);
- **does not hold**: Holm over all the claim's comparisons' ``p_worse`` rejects one at
  ``alpha / 2``;
- **no difference larger than δ**: some requirement is within delta on every comparison it is
  judged on (intersection-union within the requirement, Bonferroni over the k requirements:
  ``k * min_r max_c p_equiv <= alpha``), so an advantage the claim needs is smaller than delta
  and the claim as stated is refuted at the margin; the wording adds ", in one of the
  advantages it needs" unless every comparison of the claim is within delta;
- **missing data**: a comparison of the claim has no paired trial at all;
- **undecided** otherwise.

Because every p-value here is anytime-valid, these rules keep their rates at every trial
count, under any looks and under a later extension of the run.

Across cells
------------
Each test's wealth, frozen when its comparison is decided (a stopping time), is an e-value
(``E[K_tau] <= 1`` under its null). A claim's e-value for "holds" is the smallest of its
requirements' (an ``any`` requirement: the mean of its comparisons'), for "does not hold" the
mean of its comparisons' ``worse`` e-values, for "no difference" the mean over its
requirements of each one's smallest equivalence e-value (each the smaller of the two sides).
:func:`ebh_verdicts` runs e-BH (Wang and Ramdas 2022) over all three statements of every cell
as one family, each statement's e-value counted only when it is its cell's verdict
(:func:`verdict_e`): the expected share of wrong verdicts among those kept is at most ``q``,
whatever the dependence between cells (shared seeds, shared comparisons). e-BH's threshold
counts the statements that can be false at once, not all of them: for a claim whose
requirements each have one comparison or mode ``any`` (every claim bapp states), one of its three
statements is true whatever the truth (:func:`true_nulls`), so ``C`` cells add at most ``2 C``
false statements to the ``3 C``.

A test's wealth is an e-value at *any* stopping time of the trials, not only where its own
comparison was decided. ``bapp-decide`` uses that on the atlas: a cell decided alone but not yet
kept by e-BH runs on (its wealth keeps growing when its verdict is right) and stops at the look
where e-BH keeps it, its e-values frozen there. With ``C`` cells and ``k`` kept, e-BH needs
``e >= 2 C / (q k)``: 40 when every cell is decided, a comparison's own level (1 / 0.025), and
more when fewer are.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

ALPHA = 0.05  # each claim's false-verdict budget when nothing differs
FDR_Q = 0.05  # e-BH level across the atlas's cells
#: the cap ``c`` of the stakes: ``lam <= c / (m + R)`` keeps every factor ``1 + lam (x - m)``
#: at least ``1 - c`` > 0 (Waudby-Smith and Ramdas use 1/2 or 3/4; 0.9 bets harder near the cap,
#: which binds on low-variance metrics such as entropy AUC)
CAP = 0.9
#: weight (in trials) of the prior guesses of the running mean (the null value) and the running
#: variance (a quarter of the squared half-range, the largest a variable in the range can have)
PRIOR_WEIGHT = 0.05
#: the shortest horizon H (trials) the stakes are tuned to: bapp-decide's default last look
#: (``decide.max_trials``). The stake before trial i is tuned to ``max(HORIZON, i)``: the same
#: up to trial 400, then the stake for an effect just large enough to be found at the trials
#: seen so far, so that a lead far below its noise still makes the wealth grow on a long run
#: (a stake tuned to 400 over-bets it and the wealth stalls). It depends on i only, never on
#: ``decide.max_trials``, so extending a run never changes a stake already made (docs/verdicts.md)
HORIZON = 400

BETTER, WORSE, EQUIVALENT, UNDECIDED = "better", "worse", "equivalent within δ", "undecided"
MORE, LESS = " by more than δ", " by less than δ"
OUTCOMES = (BETTER + MORE, BETTER + LESS, BETTER, WORSE + MORE, WORSE + LESS, WORSE, EQUIVALENT, UNDECIDED)
HOLDS, FAILS, NO_DIFFERENCE, UNDECIDED_CLAIM = "holds", "does not hold", "no difference larger than δ", "undecided"
MISSING = "missing data"
#: the finer wording of NO_DIFFERENCE when one requirement is within delta but not every comparison
SHORT = ", in one of the advantages it needs"
VERDICTS = (HOLDS, FAILS, NO_DIFFERENCE, UNDECIDED_CLAIM, MISSING)

#: practical margins delta per metric, and why (the config's report.margins repeats them and is
#: the one source the report, the atlas and bapp-decide read). rounds_to_half is a share of the
#: rounds run.
DEFAULT_MARGINS = {
    "auc_entropy": 0.01,  # 1 % of the initial entropy, averaged over the mission
    "final_entropy": 0.01,  # 1 % of the initial entropy left at the end
    "robots_lost": 1.0,  # one robot per trial
    "rounds_to_half": 0.05,  # 5 % of the rounds run (scaled by rounds in margin_for)
}
RELATIVE_MARGINS = ("rounds_to_half",)

#: the guarantee of a verdict, in one sentence (shown beside the verdicts)
GUARANTEE = ("each verdict is wrong with probability at most 2.5 % when the claimed difference is absent "
             "(5 % for \"equivalent within δ\" when the true difference is δ), at any number of trials "
             "and however often the trials are looked at or extended")


def is_better(outcome: str) -> bool:
    return outcome.startswith(BETTER)


def is_worse(outcome: str) -> bool:
    return outcome.startswith(WORSE)


def within(outcome: str) -> bool:
    """The outcome says the true difference lies within (-delta, delta)."""
    return outcome == EQUIVALENT or outcome.endswith(LESS)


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


def bound_for(metric: str, *, rounds: float, robots: float = 1.0) -> float:
    """The bound ``R`` of a paired difference of ``metric`` (every difference in [-R, R]):
    1 for the normalised entropies, the robots a mission can lose (``robots`` deployed per round
    times the rounds run) for robots lost, the rounds run for rounds to 50 % entropy (restricted
    to the rounds run)."""
    if metric in ("auc_entropy", "final_entropy"):
        return 1.0
    if metric == "robots_lost":
        return float(robots) * float(rounds)
    if metric == "rounds_to_half":
        return float(rounds)
    raise ValueError(f"metric={metric!r}: no known range; allowed: auc_entropy, final_entropy, robots_lost, rounds_to_half")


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


# ---------------------------------------------------------------------- the betting tests
def log_wealth(x, m: float, bound: float, side: int, cap: float = CAP, level: float = ALPHA / 2) -> np.ndarray:
    """Log-wealth paths of the betting test against ``mu <= m`` (``side`` = +1) or ``mu >= m``
    (``side`` = -1) on differences ``x`` in ``[-bound, bound]`` (last axis: trials in order;
    leading axes: independent series, computed at once).

    The stake before trial i uses trials before i only (predictable): on the unit scale,
    ``lam_i = sqrt(2 log(1 / level) / (v_i H))`` with ``v_i`` the running variance of the
    trials before i about their running mean, both shrunk towards a prior of weight
    :data:`PRIOR_WEIGHT`, ``H = max(HORIZON, i)`` (:data:`HORIZON`), clipped to ``cap / m`` on
    that scale (``cap / (m + bound)`` on the differences' own scale, side +1; ``cap / (bound - m)``, side
    -1). ``level`` is the level the test is read at; it tunes the stakes only, and the wealth
    is a test supermartingale under the null at every level. Values outside the bound are
    refused."""
    x = np.asarray(x, dtype=float)
    if not (bound > 0 and math.isfinite(bound)):
        raise ValueError(f"bound={bound!r}: must be a finite number > 0")
    if not (0 < level < 1):
        raise ValueError(f"level={level!r}: must be in (0, 1)")
    if x.size and (np.nanmax(np.abs(x)) > bound * (1 + 1e-12)):
        raise ValueError(f"paired differences outside [-{bound:g}, {bound:g}] (largest {np.nanmax(np.abs(x)):g}): "
                         "the bound must hold for every difference")
    if not -bound < m < bound:
        return np.zeros(x.shape)  # nothing to bet on: the null covers (or excludes) the whole range
    # on the unit scale, oriented so that the bet is always "mean above m"
    y = (x + bound) / (2 * bound)
    mm = (m + bound) / (2 * bound)
    if side < 0:
        y, mm = 1.0 - y, 1.0 - mm
    n = y.shape[-1]
    zero = np.zeros(y.shape[:-1] + (1,))
    k = np.arange(n, dtype=float)  # trials seen before trial i
    w = PRIOR_WEIGHT
    mu = (w * mm + np.concatenate([zero, np.cumsum(y, -1)[..., :-1]], -1)) / (w + k)
    # the variance of trial i's deviation from the mean predicted before it
    dev = (y - mu) ** 2
    var = (w * 0.25 + np.concatenate([zero, np.cumsum(dev, -1)[..., :-1]], -1)) / (w + k)
    horizon = np.maximum(float(HORIZON), k + 1.0)  # trial i = k + 1
    lam = np.minimum(np.sqrt(2.0 * math.log(1.0 / level) / (var * horizon)), cap / mm)  # var > 0: its prior
    return np.cumsum(np.log1p(lam * (y - mm)), -1)


def _pmax(lw: np.ndarray) -> np.ndarray:
    """Anytime-valid p-values ``min(1, 1 / max_{n' <= n} K_n')`` along the last axis."""
    return np.minimum(1.0, np.exp(-np.maximum.accumulate(lw, -1)))


#: the six statements: name -> (null value as a multiple of delta: 0, +1, -1; side)
TESTS = {"better": (0, +1), "worse": (0, -1), "more": (+1, +1), "more_worse": (-1, -1),
         "below": (+1, -1), "above": (-1, +1)}
#: the level of each statement as a share of alpha (see read_outcome): the signs at alpha / 2,
#: the two sides of "within delta" at alpha each
SHARE = {"better": 0.5, "worse": 0.5, "more": 0.5, "more_worse": 0.5, "below": 1.0, "above": 1.0}


def statement_wealth(x, margin: float, bound: float, alpha: float = ALPHA, cap: float = CAP) -> dict:
    """{statement: log-wealth path} of the six tests (:data:`TESTS`) on ``x``, each with its
    stakes tuned to its level (:data:`SHARE` of ``alpha``)."""
    return {k: log_wealth(x, s * margin, bound, side, cap, SHARE[k] * alpha) for k, (s, side) in TESTS.items()}


def p_paths(x, margin: float, bound: float, cap: float = CAP, alpha: float = ALPHA) -> dict:
    """{statement: anytime p-value path} of the six tests (:data:`TESTS`) on ``x``."""
    return {k: _pmax(lw) for k, lw in statement_wealth(x, margin, bound, alpha, cap).items()}


def read_outcome(p: dict, alpha: float = ALPHA):
    """Outcomes from p-values of the six statements (scalars or arrays of equal shape)."""
    a2 = alpha / 2
    better, worse = p["better"] <= a2, p["worse"] <= a2
    below, above = p["below"] <= alpha, p["above"] <= alpha
    out = np.where(better, np.where(p["more"] <= a2, BETTER + MORE, np.where(below, BETTER + LESS, BETTER)),
          np.where(worse, np.where(p["more_worse"] <= a2, WORSE + MORE, np.where(above, WORSE + LESS, WORSE)),
          np.where(below & above, EQUIVALENT, UNDECIDED)))
    return out if out.ndim else str(out)


# ---------------------------------------------------------------------- one comparison
@dataclass(frozen=True)
class Comparison:
    """One paired comparison "A against B on a metric": the estimate of A's advantage (mean
    per-trial difference), its margin and bound, and the anytime-valid p-values of its
    statements (see the module docstring)."""

    key: str  # identifies the comparison within its claim (stable across looks)
    metric: str
    n: int
    mean: float
    sd: float
    margin: float
    p_better: float
    p_worse: float
    p_equiv: float  # the larger of the two one-sided p-values of "within delta"
    alpha: float = ALPHA
    bound: float = math.nan
    p_more: float = 1.0  # better by more than delta
    p_more_worse: float = 1.0  # worse by more than delta
    p_below: float = 1.0  # mu < delta
    p_above: float = 1.0  # mu > -delta
    cs: tuple = (math.nan, math.nan)  # the 1 - alpha confidence sequence at n (running intersection)
    #: the wealth at n of the tests of better, worse and the two sides of within delta: e-values
    #: when n is a stopping time (a fixed count, or the look where bapp-decide stopped)
    e: tuple = (1.0, 1.0, 1.0, 1.0)

    @property
    def ps(self) -> dict:
        return {"better": self.p_better, "worse": self.p_worse, "more": self.p_more,
                "more_worse": self.p_more_worse, "below": self.p_below, "above": self.p_above}

    @property
    def outcome(self) -> str:
        """The comparison on its own (no adjustment within a claim)."""
        return read_outcome(self.ps, self.alpha)

    @property
    def e_better(self) -> float:
        return self.e[0]

    @property
    def e_worse(self) -> float:
        return self.e[1]

    @property
    def e_equiv(self) -> float:
        return min(self.e[2], self.e[3])

    @property
    def ci(self) -> tuple:
        """The 1 - alpha confidence sequence of the mean advantage at n (valid at every n)."""
        return self.cs

    @property
    def half_width(self) -> float:
        lo, hi = self.cs
        return 0.5 * (hi - lo)


def confidence_sequence(x, bound: float, alpha: float = ALPHA, cap: float = CAP, tol: float = 1e-6) -> tuple:
    """The hull of the ``1 - alpha`` betting confidence sequence of the mean of ``x`` at its last
    trial (running intersection over the trials): the means ``m`` whose one-sided tests, each at
    ``alpha / 2``, have not rejected by then. Found by bisection on each side."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return (-bound, bound)
    thr = math.log(2 / alpha)

    def rejected(m, side):
        return float(np.max(log_wealth(x, m, bound, side, cap, alpha / 2))) >= thr

    centre = float(np.clip(x.mean(), -bound, bound))
    ends = []
    for side, far in ((+1, -bound), (-1, bound)):
        a, b = far, centre  # rejected at `far` (or the range's end), kept at the centre
        if not rejected(a + (tol if side > 0 else -tol) * bound, side):
            ends.append(far)
            continue
        while abs(b - a) > tol * bound:
            mid = 0.5 * (a + b)
            if rejected(mid, side):
                a = mid
            else:
                b = mid
        ends.append(0.5 * (a + b))
    return (ends[0], ends[1])


def check_margin(margin) -> float:
    """``margin`` as a float, finite and > 0; ValueError naming it otherwise."""
    if isinstance(margin, bool) or not isinstance(margin, numbers.Real) or not (0 < margin < math.inf):
        raise ValueError(f"margin={margin!r}: must be a finite number > 0")
    return float(margin)


def check_alpha(alpha) -> float:
    """``alpha`` as a float in (0, 1); ValueError naming it otherwise."""
    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real) or not (0 < alpha < 1):
        raise ValueError(f"alpha={alpha!r}: must be a number in (0, 1)")
    return float(alpha)


def _look(k) -> int:
    if isinstance(k, bool) or not isinstance(k, numbers.Integral):
        raise ValueError(f"looks: {k!r} is not an integer; looks are increasing trial counts >= 1")
    return int(k)


def compare(diff, margin: float, key: str = "", metric: str = "", alpha: float = ALPHA, *,
            bound: float, with_cs: bool = True) -> Comparison:
    """The comparison of the paired differences ``diff`` (trial order; positive = in A's
    favour; NaN pairs dropped) with practical margin ``margin`` > 0 and bound ``bound``
    (every difference in ``[-bound, bound]``)."""
    check_alpha(alpha)
    check_margin(margin)
    d = np.asarray(diff, dtype=float)
    d = d[np.isfinite(d)]
    n = int(d.size)
    if n == 0:
        return Comparison(key, metric, 0, math.nan, math.nan, margin, 1.0, 1.0, 1.0, alpha, bound)
    lw = statement_wealth(d, margin, bound, alpha)
    p = {k: float(_pmax(v)[-1]) for k, v in lw.items()}
    e = tuple(float(np.exp(lw[k][-1])) for k in ("better", "worse", "below", "above"))
    sd = float(d.std(ddof=1)) if n > 1 else math.nan
    cs = confidence_sequence(d, bound, alpha) if with_cs else (math.nan, math.nan)
    return Comparison(key, metric, n, float(d.mean()), sd, margin, p["better"], p["worse"],
                      max(p["below"], p["above"]), alpha, bound, p["more"], p["more_worse"], p["below"],
                      p["above"], cs, e)


# ---------------------------------------------------------------------- looks and replay
@dataclass(frozen=True)
class Schedule:
    """Looks after ``looks[k]`` trials (increasing). The tests are anytime-valid, so looks cost
    nothing in error rate; they only set when ``bapp-decide`` reads the results and may stop."""

    looks: tuple

    @classmethod
    def doubling(cls, first: int, max_trials: int) -> "Schedule":
        """Looks at first, 2 first, 4 first, ... and max_trials last."""
        if isinstance(first, bool) or not (isinstance(first, int) and first >= 1):
            raise ValueError(f"decide.first_trials={first!r}: must be null or an integer >= 1")
        if isinstance(max_trials, bool) or not (isinstance(max_trials, int) and max_trials >= first):
            raise ValueError(f"decide.max_trials={max_trials!r}: must be an integer >= the first look ({first})")
        looks, n = [], first
        while n < max_trials:
            looks.append(n)
            n *= 2
        looks.append(max_trials)
        return cls(tuple(looks))

    def __post_init__(self):
        if not self.looks or any(b <= a for a, b in zip(self.looks, self.looks[1:])) or self.looks[0] < 1:
            raise ValueError(f"looks={self.looks!r}: must be increasing positive integers")


#: bapp-decide's defaults (conf/config.yaml decide.*): the first look at the presets' 25 trials
DECIDE_FIRST, DECIDE_MAX = 25, 400


def default_looks(n: int) -> tuple:
    """bapp-decide's looks for a run of ``n`` trials: 25, 50, 100, ... doubling, and ``n`` last."""
    if n < 1:
        return ()
    return Schedule.doubling(min(DECIDE_FIRST, n), n).looks


def stop_index(outcomes: np.ndarray) -> np.ndarray:
    """Index of the first look whose outcome is not undecided (the last look if none)."""
    decided = outcomes != UNDECIDED
    first = np.argmax(decided, axis=-1)
    return np.where(decided.any(-1), first, outcomes.shape[-1] - 1)


def replay(diffs, *, margin: float, looks: Optional[Sequence[int]] = None, alpha: float = ALPHA,
           bound: Optional[float] = None) -> list:
    """The comparison as ``bapp-decide`` reads it at each look.

    Parameters
    ----------
    diffs : array_like
        Paired differences in trial order (trial i of A minus trial i of B on the metric's
        favourable side: positive means in A's favour). NaN entries are dropped.
    margin : float
        The practical margin delta > 0: differences smaller than delta are "equivalent".
    looks : sequence of int, optional
        Trial counts at which the results are read. Default: ``bapp-decide``'s for
        ``len(diffs)`` (25, 50, 100, ... doubling, and ``len(diffs)`` last). ``(25,)`` is the
        report's fixed rule. Looks beyond the available trials are ignored.
    alpha : float, default 0.05
        The error budget: ``alpha / 2`` for a false "better" or "worse", ``alpha`` for a false
        "equivalent" at a true difference of delta.
    bound : float, optional
        Every difference lies in ``[-bound, bound]`` (the metric's range). Default: the largest
        absolute difference observed, which is only valid if the range is known to be no wider;
        pass the metric's real bound (:func:`bound_for`) for a guarantee.

    Returns
    -------
    list of (int, str)
        ``(n, outcome)`` per look; the outcome starts with ``better``, ``worse``,
        ``equivalent`` or ``undecided``. Once decided, a comparison stays as it was first
        decided (``bapp-decide`` stops it there).

    Examples
    --------
    >>> import numpy as np
    >>> d = np.random.default_rng(0).normal(0.04, 0.07, 400).clip(-1, 1)
    >>> replay(d, margin=0.01, bound=1.0)[-1][1].startswith("better")
    True
    """
    check_alpha(alpha)
    check_margin(margin)
    d = np.asarray(diffs, dtype=float)
    d = d[np.isfinite(d)]
    if looks is None:
        looks = default_looks(d.size)
    else:
        Schedule(tuple(_look(k) for k in looks))  # increasing positive integers, else ValueError
    looks = [int(k) for k in looks if int(k) <= d.size]
    if not looks:
        return []
    if bound is None:
        bound = float(np.max(np.abs(d))) or 1.0
    p = p_paths(d, margin, bound, alpha=alpha)
    idx = np.asarray(looks) - 1
    out = read_outcome({k: v[idx] for k, v in p.items()}, alpha)
    out = np.atleast_1d(out)
    s = int(stop_index(out))
    return [(n, str(out[min(i, s)])) for i, n in enumerate(looks)]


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
    what the claim-level tests make of it."""

    verdict: str
    p_holds: float  # intersection-union: compare with alpha/2
    p_fails: float  # Holm's smallest adjusted p_worse: compare with alpha/2
    p_nodiff: float  # intersection-union over every comparison's p_equiv: compare with alpha
    settled: dict = field(default_factory=dict)  # comparison key -> claim-level outcome
    alpha: float = ALPHA
    e_holds: float = 1.0  # e-values of the three statements (for e-BH across cells)
    e_fails: float = 1.0
    e_nodiff: float = 1.0
    #: the most of the three statements whose nulls can be true together, whatever the truth:
    #: 2 when every requirement has one comparison or mode ``any`` (see :func:`true_nulls`), else 3
    nulls: int = 3

    @property
    def undecided(self) -> list:
        return [k for k, v in self.settled.items() if v == UNDECIDED]


def _holm(p: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values (the same values as statsmodels' ``multipletests(
    method="holm")``, which runs a full garbage collection on every call)."""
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
    ps = [c.p_better for c in r.comparisons]
    if r.mode == "any":
        return min(1.0, len(ps) * min(ps))
    return max(ps)


def _req_e(r: Requirement) -> float:
    es = [c.e_better for c in r.comparisons]
    return float(np.mean(es)) if r.mode == "any" else float(min(es))


def true_nulls(requirements: Sequence[Requirement]) -> int:
    """The most of a claim's three statements (holds, does not hold, no difference larger than δ)
    whose nulls can be true at once, over every possible truth: 2 when each requirement has one
    comparison or mode ``any``, else 3.

    The nulls, for true mean advantages ``mu_c`` and margins ``delta_c > 0``: *holds* is false,
    i.e. some requirement is not met (mode ``all``: some ``mu_c <= 0``; ``any``: every
    ``mu_c <= 0``); *does not hold* is false, i.e. every ``mu_c >= 0``; *no difference* is false,
    i.e. every requirement has a comparison with ``|mu_c| >= delta_c``. If the first two are true,
    the requirement that is not met has ``mu_c = 0`` on its one comparison (or on all of them, for
    ``any``), so it is within δ on every comparison it is judged on and the third null is false.
    A requirement of mode ``all`` with two comparisons breaks this: ``mu = (0, 2 delta)`` makes
    all three nulls true."""
    if not requirements:
        return 3
    return 2 if all(len(r.comparisons) == 1 or r.mode == "any" for r in requirements) else 3


def decide(requirements: Sequence[Requirement], alpha: float = ALPHA, holm: bool = True,
           bonferroni: bool = True) -> Decision:
    """The claim's verdict from its requirements (see the module docstring). ``holm=False``
    drops the adjustment of "does not hold", ``bonferroni=False`` that of "no difference" over
    the requirements (mutations for the calibration, never the rule)."""
    comps = [c for r in requirements for c in r.comparisons]
    if not comps:
        return Decision(MISSING, 1.0, 1.0, 1.0, {}, alpha)
    pw = np.array([c.p_worse for c in comps])
    worse = _holm(pw) if holm else pw
    adj_w = {c.key: float(w) for c, w in zip(comps, worse)}
    p_fails = float(worse.min())
    p_holds = max(_req_better(r) for r in requirements)
    p_every = max(c.p_equiv for c in comps)  # every comparison within delta (intersection-union)
    # some requirement within delta on every comparison it is judged on (Bonferroni over the k
    # requirements: the requirement is chosen from the data)
    k = len(requirements) if bonferroni else 1
    p_nodiff = min(1.0, k * min(max(c.p_equiv for c in r.comparisons) for r in requirements))
    settled = {}
    for r in requirements:
        m = len(r.comparisons) if r.mode == "any" else 1
        for c in r.comparisons:
            own = c.outcome
            if is_better(own) and c.p_better <= alpha / 2 / m:
                settled[c.key] = own
            elif adj_w[c.key] <= alpha / 2:
                settled[c.key] = own if is_worse(own) else WORSE
            elif within(own) and not is_better(own) and not is_worse(own):
                settled[c.key] = own
            elif is_better(own) or is_worse(own):
                # better alone, but not after the claim's adjustment: the margin reading may remain
                settled[c.key] = EQUIVALENT if c.p_equiv <= alpha else UNDECIDED
            else:
                settled[c.key] = UNDECIDED
    e_holds = min(_req_e(r) for r in requirements)
    e_fails = float(np.mean([c.e_worse for c in comps]))
    # under "no requirement is within delta" each requirement has a comparison whose equivalence
    # null holds; the smallest of a requirement's e-values is at most that one's, and the mean
    # of such values over the requirements is an e-value
    e_nodiff = float(np.mean([min(c.e_equiv for c in r.comparisons) for r in requirements]))
    if any(c.n == 0 for c in comps):
        verdict = MISSING
    elif p_fails <= alpha / 2:
        verdict = FAILS
    elif p_holds <= alpha / 2:
        verdict = HOLDS + (", by less than δ" if p_every <= alpha else "")
    elif p_nodiff <= alpha:
        verdict = NO_DIFFERENCE + ("" if p_every <= alpha else SHORT)
    else:
        verdict = UNDECIDED_CLAIM
    return Decision(verdict, p_holds, p_fails, p_nodiff, settled, alpha, e_holds, e_fails, e_nodiff,
                    true_nulls(requirements))


def is_decided(verdict: str) -> bool:
    """The claim verdict is one of holds, does not hold, no difference larger than δ (in any
    finer wording); not undecided or missing data."""
    return verdict_word(verdict) in (HOLDS, FAILS, NO_DIFFERENCE)


def verdict_word(verdict: str) -> str:
    """The verdict's kind: holds, does not hold, no difference larger than δ, undecided or
    missing data (a finer wording such as "holds, by less than δ" keeps its first words)."""
    if verdict.startswith(HOLDS):
        return HOLDS
    return NO_DIFFERENCE if verdict.startswith(NO_DIFFERENCE) else verdict


# ---------------------------------------------------------------------- across cells
@dataclass(frozen=True)
class FdrResult:
    verdicts: list  # verdict per cell after e-BH (a verdict not kept reads undecided)
    decided: int  # decided cells after the adjustment
    statements: int  # the family's size: three statements per cell
    q: float = FDR_Q
    nulls: Optional[int] = None  # the most statements whose nulls can be true at once (None: all)

    @property
    def bound_text(self) -> str:
        nulls = self.statements if self.nulls is None else self.nulls
        safe = self.statements - nulls  # cells one of whose three statements is always true
        which = "each cell's" if 3 * safe == self.statements else f"{safe} of the cells'"
        most = "" if safe <= 0 else (
            f"; whatever the truth, one of {which} three statements is true, so at most {nulls} of the "
            f"{self.statements} can be false at once, and e-BH's threshold counts {nulls}")
        return (f"e-BH at q = {self.q:g} over one family of {self.statements} statements (holds, does not hold, "
                f"no difference larger than δ, for each of {self.statements // 3} cells; a statement's "
                f"e-value counts only when it is its cell's verdict{most}): the expected share of "
                f"wrong verdicts among the {self.decided} kept is at most {self.q:g}, whatever the dependence "
                "between cells")


def ebh(e: Sequence[float], q: float = FDR_Q, nulls: Optional[float] = None) -> np.ndarray:
    """e-BH (Wang and Ramdas 2022): reject the k hypotheses with the largest e-values, k the
    largest with ``e_(k) >= m0 / (q k)``, where ``m0`` (``nulls``, default the number ``m`` of
    hypotheses) is an upper bound on how many of them can have a true null at once. FDR <= q
    under any dependence between the e-values.

    Why ``m0`` may replace ``m``: with R = k rejections, a rejected true null j has
    ``e_j >= m0 / (q R)``, so ``1{j rejected} / R <= q e_j / m0``; summing over the true nulls and
    taking expectations (``E[e_j] <= 1``), FDR <= q (number of true nulls) / m0 <= q."""
    e = np.asarray(e, dtype=float)
    m = e.size
    if m == 0:
        return np.zeros(0, bool)
    m0 = float(m) if nulls is None else float(nulls)
    if not (0 < m0 <= m):
        raise ValueError(f"nulls={nulls!r}: must be in (0, {m}], the number of hypotheses")
    order = np.argsort(-e, kind="stable")
    ok = e[order] >= m0 / (q * np.arange(1, m + 1))
    k = int(np.max(np.nonzero(ok)[0]) + 1) if ok.any() else 0
    out = np.zeros(m, bool)
    out[order[:k]] = True
    return out


def verdict_e(d: Decision, e: Optional[Sequence[float]] = None) -> tuple:
    """The cell's contribution to the across-cell family: the e-values of its three statements
    (holds, does not hold, no difference larger than δ; ``e`` if given, else the decision's own),
    each multiplied by 1 when the statement is the cell's verdict and 0 otherwise.

    ``e * 1{statement is the verdict}`` is at most ``e``, so it is still an e-value, and e-BH on
    these keeps a set of verdicts that is self-consistent on its own. Keeping e-BH's rejections
    and then dropping those that are not a cell's verdict would not be: the dropped rejections
    would have lowered the threshold for the rest."""
    h, f, nd = (d.e_holds, d.e_fails, d.e_nodiff) if e is None else e
    w = verdict_word(d.verdict)
    return (float(h) if w == HOLDS else 0.0, float(f) if w == FAILS else 0.0,
            float(nd) if w == NO_DIFFERENCE else 0.0)


def ebh_verdicts(decisions: Sequence[Decision], q: float = FDR_Q,
                 e: Optional[Sequence[Sequence[float]]] = None) -> FdrResult:
    """e-BH across cells: every cell contributes three statements to one family, with the
    e-values of :func:`verdict_e` (``e[i]``: cell i's three e-values, if not its decision's own);
    a decided cell keeps its verdict if e-BH keeps the statement of that verdict. The threshold
    counts each cell's :attr:`Decision.nulls` (2 for bapp's claims, see :func:`true_nulls`), the
    most of its statements that can be wrong at once, not all three."""
    if not decisions:
        return FdrResult([], 0, 0, q)
    vals = np.array([verdict_e(d, None if e is None else e[i]) for i, d in enumerate(decisions)]).ravel()
    nulls = sum(d.nulls for d in decisions)  # ebh refuses a total outside (0, 3 C]
    kept = ebh(vals, q, nulls).reshape(-1, 3)
    out = []
    for d, row in zip(decisions, kept):
        keep = bool(row.any()) or verdict_word(d.verdict) == MISSING
        out.append(d.verdict if keep else UNDECIDED_CLAIM)
    decided = sum(map(is_decided, out))
    return FdrResult(out, decided, 3 * len(decisions), q, nulls)


# ---------------------------------------------------------------------- calibration helpers
def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial interval of k successes in n (statsmodels)."""
    from statsmodels.stats.proportion import proportion_confint

    lo, hi = proportion_confint(k, n, alpha=1 - level, method="beta")
    return float(lo), float(hi)
