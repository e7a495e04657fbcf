"""REPORT.md: the paper's claims (docs/model.md §8) checked against the measured results.

Everything in the report is computed from the result rows (and the Fig. 4 theory grid);
nothing is typed by hand. Each claim gets its numbers with 95 % intervals, a verdict from a
stated rule, the figure it belongs to and the configurations (config hashes) behind it.

Intervals: per-planner means use the Student-t interval over trials; the paired comparisons
(same trial index = same seed = same hazard map) are decided by the engine of
:mod:`bapp.verdicts` (docs/model.md §13: better / worse / equivalent within the metric's margin δ /
undecided per comparison; holds / does not hold / no difference larger than δ / undecided per
claim, each false verdict controlled). Ratios (the Fig. 5a speed-up) use a percentile bootstrap
with ``stats.BOOTSTRAP_RESAMPLES`` resamples drawn from ``numpy.random.default_rng(BOOTSTRAP_SEED)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from bapp import verdicts
from bapp.figures import style
from bapp.figures.data import MissingDataError, cell_config, curve_matrix, per_trial, select_cell
from bapp.figures.stats import (
    MIN_SIGNIFICANT_N,
    Estimate,
    crossing_speedup,
    paired_difference,
    t_interval,
)

#: the claim verdicts (docs/model.md §13); INCONCLUSIVE is the engine's "undecided"
HOLDS, FAILS, INCONCLUSIVE = verdicts.HOLDS, verdicts.FAILS, verdicts.UNDECIDED_CLAIM
NO_DIFFERENCE = verdicts.NO_DIFFERENCE  # refuted as stated: the comparisons it needs are equivalent within δ
UNDECIDED = INCONCLUSIVE
CONFIG_KEYS = (
    "experiment", "planner", "lethality", "rows", "cols", "path_length", "n_robots",
    "density", "explorer_malfunction", "hifi_pool", "alpha_schedule", "trigger",
    "budget_energy", "team_relocate", "belief_model", "seed",
)
#: tolerance of the "about 68 %" claim: the measured speed-up must be within 10 points
SPEEDUP_PAPER, SPEEDUP_TOL = 0.68, 0.10
#: theory claim: I_B > I_BGS on at least this share of the alpha < 1 grid (p = 1/2 excluded)
THEORY_SHARE = 0.95
THEORY_TOL = 1e-9


#: the title of each claim, written once; the fields in braces come from the data (a claim
#: whose data are missing shows its title with "?" for them)
TITLES = {
    "tid_fastest": "BAPP-TID reduces entropy fastest",
    "sig_safest": "BAPP-SIG loses the fewest robots",
    "bapp_beats_baselines": "BAPP-SIG and BAPP-TID both beat Std-ITP and the random walk",
    "theory": "I_B > I_BGS for α < 1 (Theorem 1 / Fig. 4)",
    "scaling": "{large} robots reach 50 % entropy about {pct} % sooner than {small}",
    "scaling_long": "{large} robots reach 50 % entropy about {pct} % sooner than {small}, run up to {rounds} rounds",
    "budget": "{best} x {T} is best under the fixed energy budget n·T = {energy}",
    "learned_beats": "The learned planner beats BAPP-TID, BAPP-SIG and Std-ITP on entropy AUC and on robots lost",
}


@dataclass
class Claim:
    title: str
    verdict: str
    rule: str
    body: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    configs: list[dict] = field(default_factory=list)
    key: str = ""  # the claim's key in TITLES (set by report_md.paper_claims)
    measured: bool = True  # False: its data are missing (see bapp.figures.report_md.safe_claim)
    requirements: list = field(default_factory=list)  # the engine's requirements (bapp.verdicts)
    decision: Optional[verdicts.Decision] = None  # the engine's decision (None: not a paired claim)


def combine(signs: list[int]) -> str:
    """Verdict of the old sign rule (+1 significantly for, -1 against, 0 undecided), kept for
    callers that combine already-decided signs; the paper claims use :func:`decide_claim`."""
    if not signs:
        return INCONCLUSIVE
    if any(s < 0 for s in signs):
        return FAILS
    if all(s > 0 for s in signs):
        return HOLDS
    return INCONCLUSIVE


def _sign(diff: Estimate, lower_is_better: bool) -> int:
    """+1 if A is significantly better than B given diff = B - A (lower metric better)."""
    s = diff.excludes_zero
    return s if lower_is_better else -s


def _summaries(df, what, cells: dict) -> tuple[dict, dict]:
    """{key: per-trial summary frame}, {key: config dict} of the named cells."""
    out, cfg = {}, {}
    for key, values in cells.items():
        cell = select_cell(df, what, **values)
        out[key] = per_trial(cell, what).set_index("trial")
        if "n_robots" in cell.columns:  # robots deployed per round: the range of robots lost
            out[key]["n_robots"] = int(cell["n_robots"].max())
        cfg[key] = cell_config(cell, CONFIG_KEYS)
        cfg[key]["rounds"] = int(out[key]["rounds"].max())
    return out, cfg


METRICS = {
    "final_entropy": "final entropy",
    "auc_entropy": "mean entropy over rounds (AUC)",
    "rounds_to_half": "rounds to 50 % entropy",
    "robots_lost": "robots lost",
}


def _table(rows: list[list[str]], header: list[str]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _summary_table(summ: dict, label: Callable[[object], str]) -> list[str]:
    rows = []
    for key, s in summ.items():
        reached = int(np.isfinite(s["rounds_to_half"]).sum())
        rows.append(
            [label(key)]
            + [t_interval(s[m]).fmt() for m in ("final_entropy", "auc_entropy", "robots_lost")]
            + [f"{t_interval(s['rounds_to_half']).fmt()} ({reached}/{len(s)} reached)"]
        )
    return _table(rows, ["", "final entropy", "entropy AUC", "robots lost", "rounds to 50 % entropy"])


def _paired(summ, a, b, metric) -> Estimate:
    """Bootstrap interval of metric[b] - metric[a] over shared trials (a's advantage if > 0)."""
    return paired_difference(summ[b][metric].to_dict(), summ[a][metric].to_dict())


def _rounds(summ: dict) -> float:
    return float(max(s["rounds"].max() for s in summ.values()))


def _restricted(frame, metric: str, rounds: float):
    """The metric per trial, rounds to 50 % entropy restricted to the rounds run: a trial that
    never reaches 50 % counts the rounds run (censored there, never dropped), so the paired
    difference compares restricted mean times to the event at that horizon."""
    x = frame[metric]
    if metric == "rounds_to_half":
        x = x.fillna(float(rounds)).clip(upper=float(rounds))
    return x


def advantage(summ, a, b, metric, lower_is_better: bool = True) -> np.ndarray:
    """Per-trial paired advantage of ``a`` over ``b`` on ``metric`` (trials both have, in trial
    order): ``b - a`` for a lower-is-better metric. Rounds to 50 % entropy are restricted to the
    rounds run (:func:`_restricted`); when no trial of either reaches 50 %, there is nothing to
    compare (no pairs: the comparison reads missing data, and bapp-decide marks it not measurable)."""
    rounds = _rounds(summ)
    if metric == "rounds_to_half" and not (np.isfinite(summ[a][metric]).any() or np.isfinite(summ[b][metric]).any()):
        return np.zeros(0)  # no trial of either reaches the event: the horizon is too short to compare them
    x, y = _restricted(summ[a], metric, rounds), _restricted(summ[b], metric, rounds)
    trials = sorted(set(x.index) & set(y.index))
    d = y.loc[trials].to_numpy(float) - x.loc[trials].to_numpy(float)
    return d if lower_is_better else -d


def _robots(summ) -> float:
    return float(max(s["n_robots"].max() if "n_robots" in s.columns else 1 for s in summ.values()))


def comparison(summ, a, b, metric, *, key: str, margins=None, lower_is_better: bool = True) -> verdicts.Comparison:
    """The engine's comparison of ``a`` against ``b`` on ``metric`` with the metric's margin
    and range (robots lost: at most the robots deployed per round times the rounds run)."""
    rounds = _rounds(summ)
    delta = verdicts.margin_for(metric, margins, rounds)
    bound = verdicts.bound_for(metric, rounds=rounds, robots=_robots(summ))
    return verdicts.compare(advantage(summ, a, b, metric, lower_is_better), delta, key=key, metric=metric,
                            bound=bound)


def decide_claim(requirements) -> verdicts.Decision:
    """The claim's verdict by the engine's rule (intersection-union for holds, Holm for does
    not hold and for no difference; docs/model.md §13)."""
    return verdicts.decide(requirements)


def _g(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else "n/a"


def comparison_cells(c: verdicts.Comparison, outcome: str) -> list[str]:
    """Table cells of one comparison: estimate [95 % confidence sequence] (n), margin and
    range, outcome (as the claim reads it)."""
    lo, hi = c.ci
    est = f"{_g(c.mean)} [{_g(lo)}, {_g(hi)}] (n={c.n})" if c.n else "n/a"
    if c.n == 0:
        outcome = verdicts.MISSING
    return [est, f"±{_g(c.margin)} (range ±{_g(c.bound)})", outcome]


def _side(outcome: str, a_label: str) -> str:
    for word in (verdicts.BETTER, verdicts.WORSE):
        if outcome.startswith(word):
            return f"{a_label} {outcome}"
    return outcome


@dataclass(frozen=True)
class Dominance:
    """The claim shape "``winner`` is better than each rival on each metric".

    Build one with :func:`dominance`; :meth:`requirements` gives one engine requirement per
    (metric, rival); :meth:`compare` the table rows once the claim is decided.
    """

    winner: object
    rivals: tuple
    metrics: tuple
    lower_is_better: bool = True

    def requirements(self, summ: dict, margins=None, prefix: str = "") -> list:
        out = []
        for metric in self.metrics:
            for b in self.rivals:
                key = f"{prefix}{metric}:{b}-{self.winner}"
                c = comparison(summ, self.winner, b, metric, key=key, margins=margins,
                               lower_is_better=self.lower_is_better)
                out.append(verdicts.Requirement(key, (c,)))
        return out

    def rows(self, reqs, decision: verdicts.Decision, label: Callable[[object], str]) -> list[list[str]]:
        """One row per requirement of :meth:`requirements` (same order: metric, then rival)."""
        rows = []
        pairs = [(m, b) for m in self.metrics for b in self.rivals]
        for (metric, rival), r in zip(pairs, reqs):
            c = r.comparisons[0]
            rows.append([f"{label(rival)} − {label(self.winner)}", METRICS.get(metric, metric),
                         *comparison_cells(c, _side(decision.settled[c.key], label(self.winner)))])
        return rows


def dominance(winner, rivals, metric, lower_is_better: bool = True) -> Dominance:
    """``winner`` beats every one of ``rivals`` on ``metric`` (a name or a tuple of names)."""
    metrics = (metric,) if isinstance(metric, str) else tuple(metric)
    return Dominance(winner, tuple(rivals), metrics, lower_is_better)


def beats(summ, a, b, metrics) -> tuple[int, list[str]]:
    """Does ``a`` beat ``b``: +1 significantly better on at least one metric and worse on none,
    -1 the reverse, 0 mixed or undecided; and the formatted differences (b - a), per metric."""
    per, cells = [], []
    for metric in metrics:
        d = _paired(summ, a, b, metric)
        per.append(_sign(d, True))
        cells.append(f"{d.fmt()}; {resolution(d)}" + ("" if per[-1] else f"; {undecided(d)}"))
    if any(s > 0 for s in per) and not any(s < 0 for s in per):
        return 1, cells
    if any(s < 0 for s in per) and not any(s > 0 for s in per):
        return -1, cells
    return 0, cells


def resolution(d: Estimate) -> str:
    """The smallest difference a comparison could resolve: the half-width of its 95 % interval
    and the minimal detectable effect at 80 % power (see :attr:`Estimate.mde80`)."""
    if d.n == 0 or not math.isfinite(d.half_width):
        return "n/a"
    return f"±{d.half_width:.3g} / {d.mde80:.3g}"


def undecided(d: Estimate) -> str:
    """The outcome of a comparison that found nothing, with what it rules out."""
    if d.n < MIN_SIGNIFICANT_N or not math.isfinite(d.bound):
        return f"too few paired trials to tell (n = {d.n})"
    return f"no difference larger than {d.bound:.3g}"


DIFF_HEADER = ["paired difference (per trial)", "metric", "mean [95 % confidence sequence]", "margin δ (range)",
               "outcome"]


# ---------------------------------------------------------------------- Fig. 3 claims
def _fig3(df, lethalities, experiment):
    summ_by_lam, cfgs = {}, []
    for lam in lethalities:
        cells = {p: dict(experiment=experiment, planner=p, lethality=lam) for p in style.planners_in(df, experiment)}
        summ, cfg = _summaries(df, "Fig. 3 report", cells)
        summ_by_lam[lam] = summ
        cfgs += list(cfg.values())
    return summ_by_lam, cfgs


def _planner_label(p):
    return style.planner_label(p)


#: the fig3 claims' shape: claim key -> (winner, metric) of its dominance (the third is `beats`)
FIG3_DOMINANCE = {"tid_fastest": ("tid", "auc_entropy"), "sig_safest": ("sig", "robots_lost")}


def fig3_requirements(claim: str, summ_by_lam: dict, margins=None) -> list:
    """The engine requirements of a fig3 claim from per-trial summaries {λ: {planner: frame}}:
    the claim functions and the A/A calibration (benchmarks/calibration.py) share this."""
    if claim == "bapp_beats_baselines":
        return _beats_requirements(summ_by_lam, margins)[0]
    winner, metric = FIG3_DOMINANCE[claim]
    reqs = []
    for lam, summ in summ_by_lam.items():
        reqs += dominance(winner, [p for p in summ if p != winner], metric).requirements(summ, margins,
                                                                                         prefix=f"λ={lam:g}:")
    return reqs


def _fig3_dominance(df, winner, metric, lethalities, experiment, *, means: bool, margins=None):
    """Body, requirements, decision and configs of "``winner`` beats every other planner of the
    data on ``metric`` at each lethality"; ``means`` adds the per-planner table under each lethality."""
    summ_by_lam, cfgs = _fig3(df, lethalities, experiment)
    claim = next(k for k, v in FIG3_DOMINANCE.items() if v == (winner, metric))
    reqs = fig3_requirements(claim, summ_by_lam, margins)
    decision = decide_claim(reqs)
    body, i = [], 0
    for lam, summ in summ_by_lam.items():
        dom = dominance(winner, [p for p in summ if p != winner], metric)
        r = reqs[i:i + len(dom.rivals)]
        i += len(dom.rivals)
        body += [f"**λ = {lam:g}**" + (" (mean [95 % t CI] over trials)" if means else ""), ""]
        if means:
            body += _summary_table(summ, _planner_label) + [""]
        body += _table(dom.rows(r, decision, _planner_label), DIFF_HEADER) + [""]
    return body, reqs, decision, cfgs


def _measured_claim(title, decision, rule, body, figures, configs, reqs) -> "Claim":
    return Claim(title, decision.verdict, rule, body, figures, configs, requirements=reqs, decision=decision)


def claim_tid_fastest(df, lethalities=(0.7, 0.9), experiment="fig3", margins=None) -> Claim:
    body, reqs, decision, cfgs = _fig3_dominance(df, "tid", "auc_entropy", lethalities, experiment, means=True,
                                                 margins=margins)
    return _measured_claim(
        TITLES["tid_fastest"],
        decision,
        "speed = mean normalised entropy over rounds 0..R (area under the curve, lower = faster); "
        "holds if TID's AUC is lower than each other planner's at both lethalities; " + RULE_TAIL,
        body,
        ["fig3.png"],
        cfgs,
        reqs,
    )


def claim_sig_safest(df, lethalities=(0.7, 0.9), experiment="fig3", margins=None) -> Claim:
    body, reqs, decision, cfgs = _fig3_dominance(df, "sig", "robots_lost", lethalities, experiment, means=False,
                                                 margins=margins)
    return _measured_claim(
        TITLES["sig_safest"],
        decision,
        "robots lost after the last deployment; holds if SIG loses fewer than each other planner at "
        "both lethalities (per-planner numbers in the table of the first claim); " + RULE_TAIL,
        body,
        ["fig3.png"],
        cfgs,
        reqs,
    )


#: the BAPP planners and the baselines the third claim names, in the order of its table
BAPP, BASELINES = ("sig", "tid"), ("std_itp", "random")
BEATS_METRICS = ("auc_entropy", "robots_lost")


def _beats_requirements(summ_by_lam: dict, margins=None) -> tuple[list, list]:
    reqs, where = [], []
    for lam, summ in summ_by_lam.items():
        for a in BAPP:
            for b in BASELINES:
                comps = tuple(comparison(summ, a, b, m, key=f"λ={lam:g}:{m}:{b}-{a}", margins=margins)
                              for m in BEATS_METRICS)
                reqs.append(verdicts.Requirement(f"λ={lam:g}:{b}-{a}", comps, mode="any"))
                where.append((lam, a, b))
    return reqs, where


def claim_bapp_beats_baselines(df, lethalities=(0.7, 0.9), experiment="fig3", margins=None) -> Claim:
    summ_by_lam, cfgs = _fig3(df, lethalities, experiment)
    reqs, where = _beats_requirements(summ_by_lam, margins)
    decision = decide_claim(reqs)
    rows = []
    for (lam, a, b), r in zip(where, reqs):
        for c in r.comparisons:
            rows.append([f"{lam:g}", f"{_planner_label(b)} − {_planner_label(a)}", METRICS[c.metric],
                         *comparison_cells(c, _side(decision.settled[c.key], _planner_label(a)))])
    body = _table(rows, ["λ", "paired difference (baseline − BAPP)", *DIFF_HEADER[1:]])
    n = len(BAPP) * len(BASELINES) * len(lethalities)
    return _measured_claim(
        TITLES["bapp_beats_baselines"],
        decision,
        "a BAPP planner beats a baseline when it is better on at least one of (entropy AUC, robots "
        "lost) (Bonferroni over the two) and worse on neither. The claim holds if all "
        f"{n} pairs ({len(BAPP)} planners x {len(BASELINES)} baselines x {len(lethalities)} λ) are "
        "beaten; " + RULE_TAIL,
        [""] + body,
        ["fig3.png"],
        cfgs,
        reqs,
    )


#: the learned planner (bapp.env, planner=learned) and the planners its claim measures it against
LEARNED, LEARNED_RIVALS = "learned", ("tid", "sig", "std_itp")


def claim_learned_beats(df, lethalities=(0.7, 0.9), experiment="fig3", margins=None) -> Claim:
    """Not a claim of the paper: does the shipped learned planner beat TID, SIG and Std-ITP on
    both metrics at each lethality (``bapp-decide experiment=fig3 planner=random,std_itp,sig,tid,learned``)?"""
    summ_by_lam, cfgs = _fig3(df, lethalities, experiment)
    if any(LEARNED not in summ for summ in summ_by_lam.values()):
        raise MissingDataError(f"no rows of planner={LEARNED} in experiment={experiment}; run them with "
                               f"bapp-decide experiment={experiment} planner=random,std_itp,sig,tid,{LEARNED}")
    dom = dominance(LEARNED, LEARNED_RIVALS, BEATS_METRICS)
    reqs, body = [], []
    for lam, summ in summ_by_lam.items():
        reqs += dom.requirements(summ, margins, prefix=f"λ={lam:g}:")
    decision = decide_claim(reqs)
    per = len(dom.metrics) * len(dom.rivals)
    for i, lam in enumerate(summ_by_lam):
        body += [f"**λ = {lam:g}**", ""]
        body += _table(dom.rows(reqs[i * per:(i + 1) * per], decision, _planner_label), DIFF_HEADER) + [""]
    return _measured_claim(
        TITLES["learned_beats"],
        decision,
        "not a claim of the paper: the policy of planner=learned (trained on held-out trials, seed 1000) "
        "against each hand-made planner on the paper's trials; holds if it is better than each of them on "
        "entropy AUC and on robots lost at both lethalities; " + RULE_TAIL,
        body,
        ["fig3.png"],
        cfgs,
        reqs,
    )


#: the part of every measured claim's rule that the engine (bapp.verdicts) fixes
RULE_TAIL = ("does not hold if any comparison is worse after Holm over the claim's comparisons; "
             "no difference larger than δ if, with none worse, one advantage it needs is within δ on every "
             "metric it is judged on (Bonferroni over the claim's advantages; \"in one of the advantages it "
             "needs\" unless every comparison is within δ); "
             "undecided otherwise; missing data if a comparison has no paired trial.")


# ---------------------------------------------------------------------- Fig. 4 claim
def _z(x: float) -> float:
    """Round values within THEORY_TOL of 0 to 0 (no '-0.0000' in the report)."""
    return 0.0 if abs(x) < THEORY_TOL else float(x)


def _theory_exceptions(grid, low, off_half) -> str:
    """Where the point-wise gain is not positive for alpha < 1 (the counterexamples)."""
    worst = grid.worst[np.ix_(low, off_half)]
    bad = worst <= THEORY_TOL
    if not bad.any():
        return "- no (λ, γ, p, α < 1) grid point has I_B ≤ I_BGS"
    ps = grid.map_p[off_half]
    al = grid.map_alpha[low]
    i, j = np.unravel_index(np.argmin(worst), worst.shape)
    lam, gam = grid.worst_at[np.ix_(low, off_half)][i, j]
    cols = np.nonzero(bad.any(axis=0))[0]
    rows = np.nonzero(bad.any(axis=1))[0]
    return (
        f"- counterexamples (I_B ≤ I_BGS point-wise) occur for p ∈ [{ps[cols].min():.3g}, {ps[cols].max():.3g}], "
        f"α ∈ [{al[rows].min():.3g}, {al[rows].max():.3g}]; the worst is {worst[i, j]:+.4f} nats at "
        f"p = {ps[j]:.3g}, α = {al[i]:.3g}, λ = {lam:.3g}, γ = {gam:.3g}"
    )


def claim_theory(grid) -> Claim:
    if grid is None:
        raise MissingDataError("Fig. 4 report: no theory grid")
    low = grid.map_alpha < 1.0 - 1e-12
    high = grid.map_alpha > 1.0 + 1e-12
    off_half = np.abs(grid.map_p - 0.5) > 1e-12
    m = grid.gain_map[np.ix_(low, off_half)]
    share_avg = float((m > THEORY_TOL).mean())
    share_pt = float(grid.positive_share[np.ix_(low, off_half)].mean())
    share_high = float((grid.gain_map[np.ix_(high, off_half)] > THEORY_TOL).mean())
    ci = np.array(grid.curve_alphas)
    body = [
        f"- averaged over the (λ, γ) box: I_B − I_BGS > 0 on **{share_avg:.1%}** of the "
        f"{m.size} (p, α < 1) grid points (p = 1/2 excluded, where w(p) = p and the gain is 0)",
        f"- point-wise over every (λ, γ, p, α < 1) grid point: positive on **{share_pt:.1%}**",
        _theory_exceptions(grid, low, off_half),
        f"- for α > 1 (averaged): positive on {share_high:.1%}",
        "- panel (a), λ = 0.9, γ = 0.1: " + "; ".join(
            f"α = {a:g}: min {_z(c.min()):+.4f}, max {_z(c.max()):+.4f} nats" for a, c in zip(ci, grid.curves)
        ),
        f"- grid: p = {grid.map_p.size} interior points, α ∈ [{grid.map_alpha.min():g}, "
        f"{grid.map_alpha.max():g}] ({grid.map_alpha.size} values), λ ∈ {np.round(grid.lambdas, 3).tolist()}, "
        f"γ ∈ {np.round(grid.gammas, 3).tolist()}; objective `be_prior` minus `shannon` of "
        "`bapp.information.path_gain` on a one-cell path.",
    ]
    if share_pt >= THEORY_SHARE:
        verdict = HOLDS
    elif share_pt <= 0.5:
        verdict = FAILS
    else:
        verdict = INCONCLUSIVE
    return Claim(
        TITLES["theory"],
        verdict,
        f"holds if the gain is positive on at least {THEORY_SHARE:.0%} of the point-wise "
        "(λ, γ, p, α < 1) grid, does not hold at 50 % or less, inconclusive between.",
        body,
        ["fig4.png"],
        [],
    )


# ---------------------------------------------------------------------- Fig. 5 claims
def _r(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else "never (within the rounds run)"


def claim_scaling(df, experiment="fig5a", small=3, large=15, sizes=(3, 5, 7, 15), title="scaling",
                  margins=None) -> Claim:
    cells = {n: dict(experiment=experiment, n_robots=n) for n in sizes}
    summ, cfg = _summaries(df, "Fig. 5a report", cells)
    rounds = max(c["rounds"] for c in cfg.values())
    label = lambda n: f"n = {n}"  # noqa: E731
    body = _summary_table(summ, label) + [""]
    r_small, r_large = summ[small]["rounds_to_half"], summ[large]["rounds_to_half"]
    never = {n: int((~np.isfinite(summ[n]["rounds_to_half"])).sum()) for n in (small, large)}
    curves = {
        n: curve_matrix(select_cell(df, "Fig. 5a report", **cells[n]), "entropy", "Fig. 5a report", 1.0)
        for n in (small, large)
    }
    sp, rf, rs, dropped = crossing_speedup(
        curves[large][0], curves[large][1], curves[small][0], curves[small][1], 0.5
    )
    d = paired_difference(r_small.to_dict(), r_large.to_dict())
    body += [
        f"- rounds at which the **mean** entropy curve reaches 50 %: n = {large}: {_r(rf)}, "
        f"n = {small}: {_r(rs)}",
        f"- relative speed-up 1 − R({large}) / R({small}): **{sp.fmt(pct=True)}** "
        f"(95 % percentile bootstrap, trials of each team resampled independently"
        + (f"; {dropped:.0%} of resamples never reached 50 % and were dropped" if dropped and dropped > 0 else "")
        + f"); paper: {SPEEDUP_PAPER:.0%}; resolution: CI half-width "
        + (f"{100 * sp.half_width:.3g} points" if math.isfinite(sp.half_width) else "n/a"),
        f"- per trial: rounds to 50 % entropy n = {large}: {t_interval(r_large).fmt()}, "
        f"n = {small}: {t_interval(r_small).fmt()}; paired difference ({small}) − ({large}): {d.fmt()}, resolution {resolution(d)} "
        f"(trials that never reached 50 % are left out of these means: n = {large}: {never[large]}, n = {small}: {never[small]}; "
        "the paired comparison below counts them at the rounds run)",
    ]
    if not (math.isfinite(rs) and math.isfinite(rf)):
        finals = [float(np.nanmean(curves[n][1], axis=0)[-1]) for n in (small, large)]
        level = round((1.0 + max(finals)) / 2, 4)
        if level < 1.0:
            sp2, rf2, rs2, _ = crossing_speedup(
                curves[large][0], curves[large][1], curves[small][0], curves[small][1], level
            )
            body.append(
                f"- secondary (not the paper's metric): at entropy {level:.3g} (half of the drop the "
                f"slower team reaches), rounds n = {large}: {_r(rf2)}, n = {small}: {_r(rs2)}; "
                f"speed-up {sp2.fmt(pct=True)}"
            )
    if not (math.isfinite(rs) or math.isfinite(rf)):
        body.append(
            f"- 50 % is not reached within {rounds} rounds: neither the mean curve of n = {small} nor that "
            f"of n = {large} gets there, so the speed-up cannot be measured on this run"
        )
    if not math.isfinite(rs) and math.isfinite(rf):
        R = float(curves[small][0][-1])
        body.append(
            f"- the mean curve of n = {small} does not reach 50 % within {R:g} rounds, so the "
            f"speed-up is at least 1 − {rf:.3g}/{R:g} = {1 - rf / R:.0%} (a bound, not an estimate)"
        )
    # the paired rounds to 50 % (small - large: positive = the large team is faster), the
    # comparison bapp-decide runs trials for; equivalent within δ refutes the claim as stated
    key = f"rounds_to_half:{small}-{large}"
    comp = comparison(summ, large, small, "rounds_to_half", key=key, margins=margins)
    reqs = [verdicts.Requirement(key, (comp,))]
    decision = decide_claim(reqs)
    body.append(f"- paired rounds to 50 % entropy, ({small}) − ({large}): "
                + " | ".join(comparison_cells(comp, _side(decision.settled[key], f"n = {large}")))
                + " (estimate [95 % confidence sequence] | margin (range) | outcome; a trial that never reaches "
                "50 % counts the rounds run: restricted mean time to 50 % at that horizon)")
    if sp.n == 0 or not math.isfinite(sp.low):
        verdict = INCONCLUSIVE
    elif sp.high < SPEEDUP_PAPER - SPEEDUP_TOL or sp.low > SPEEDUP_PAPER + SPEEDUP_TOL or sp.high <= 0:
        verdict = FAILS
    elif sp.low > 0 and abs(sp.mean - SPEEDUP_PAPER) <= SPEEDUP_TOL:
        verdict = HOLDS
    else:
        verdict = INCONCLUSIVE
    if decision.verdict == FAILS:  # the large team is slower
        verdict = FAILS
    elif verdicts.verdict_word(decision.verdict) == NO_DIFFERENCE and verdict != FAILS:
        verdict = decision.verdict
    return Claim(
        TITLES[title].format(large=large, small=small, pct=round(100 * SPEEDUP_PAPER), rounds=rounds),
        verdict,
        "speed-up measured on the mean-over-trials entropy curves (rounds interpolated "
        "linearly between rounds); "
        f"holds if the speed-up's 95 % CI is above 0 and its estimate is within ±{SPEEDUP_TOL:.0%} "
        f"(absolute) of {SPEEDUP_PAPER:.0%}; does not hold if the CI lies entirely outside "
        f"[{SPEEDUP_PAPER - SPEEDUP_TOL:.0%}, {SPEEDUP_PAPER + SPEEDUP_TOL:.0%}] or at or below 0, or if the "
        f"paired rounds to 50 % show the {large}-robot team slower; no difference larger than δ if those "
        "paired rounds (restricted to the rounds run) are equivalent within δ; undecided otherwise.",
        body,
        ["fig5.png" if experiment == "fig5a" else f"{experiment.replace('fig5a', 'fig5')}.png"],
        list(cfg.values()),
        requirements=reqs,
        decision=verdicts.Decision(verdict, decision.p_holds, decision.p_fails, decision.p_nodiff,
                                   decision.settled),
    )


def claim_scaling_long(df, experiment="fig5a_long", **kw) -> Claim:
    """The scaling claim on the fig5a teams run long enough to reach 50 % (preset fig5a_long)."""
    return claim_scaling(df, experiment, title="scaling_long", **kw)


def claim_budget(df, experiment="fig5b", best=15, teams=(15, 7, 5, 3), margins=None) -> Claim:
    cells = {n: dict(experiment=experiment, n_robots=n) for n in teams}
    summ, cfg = _summaries(df, "Fig. 5b report", cells)
    from bapp.figures.fig5 import path_length_of

    T = {n: path_length_of(select_cell(df, "Fig. 5b report", **cells[n])) for n in teams}
    label = lambda n: f"{n} x {T[n]}"  # noqa: E731
    body = _summary_table(summ, label) + [""]
    dom = dominance(best, [n for n in teams if n != best], ("auc_entropy", "final_entropy"))
    reqs = dom.requirements(summ, margins)
    decision = decide_claim(reqs)
    body += _table(dom.rows(reqs, decision, label), DIFF_HEADER)
    return _measured_claim(
        TITLES["budget"].format(best=best, T=T[best], energy=best * T[best]),
        decision,
        f"holds if {best} x {T[best]} has a lower entropy AUC and final entropy than every other split; "
        + RULE_TAIL,
        [""] + body,
        ["fig5.png"],
        list(cfg.values()),
        reqs,
    )
