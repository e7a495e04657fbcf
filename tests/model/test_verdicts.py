"""The verdict engine (bapp.verdicts, SPEC 13) on synthetic paired differences whose truth is known."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from statsmodels.stats.weightstats import ttost_paired

from bapp import verdicts as v


def test_p_values_are_the_t_tests_and_statsmodels_tost():
    rng = np.random.default_rng(1)
    for n, mu, delta in ((8, 0.0, 0.5), (30, 0.3, 0.2), (200, -0.1, 0.05)):
        d = rng.normal(mu, 1.0, n)
        c = v.compare(d, delta)
        assert c.p_better == pytest.approx(stats.ttest_1samp(d, 0, alternative="greater").pvalue, rel=1e-9)
        assert c.p_worse == pytest.approx(stats.ttest_1samp(d, 0, alternative="less").pvalue, rel=1e-9)
        assert c.p_equiv == pytest.approx(ttost_paired(d, np.zeros(n), -delta, delta)[0], rel=1e-9)
        lo, hi = c.ci
        t = stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / np.sqrt(n)
        assert (lo, hi) == pytest.approx((d.mean() - t, d.mean() + t))


def test_holm_and_benjamini_hochberg_match_statsmodels():
    from statsmodels.stats.multitest import multipletests

    p = np.random.default_rng(0).random(17) ** 3
    assert v._holm(p) == pytest.approx(multipletests(p, method="holm")[1])
    d = [v.Decision(v.HOLDS, x / 2, 1.0, 1.0) for x in p]
    kept = [x != v.UNDECIDED_CLAIM for x in v.fdr_verdicts(d).verdicts]
    assert kept == list(multipletests(p, alpha=0.05, method="fdr_bh")[0])


def test_the_four_outcomes_on_known_distributions():
    rng = np.random.default_rng(2)
    assert v.compare(rng.normal(1.0, 1.0, 40), 0.1).outcome == v.BETTER
    assert v.compare(rng.normal(-1.0, 1.0, 40), 0.1).outcome == v.WORSE
    assert v.compare(rng.normal(0.0, 0.1, 400), 0.05).outcome == v.EQUIVALENT  # 90 % CI ±0.008
    assert v.compare(rng.normal(0.0, 1.0, 10), 0.05).outcome == v.UNDECIDED
    # too few pairs never decide, however clear
    assert v.compare([1.0, 1.1, 0.9, 1.2], 0.1).outcome == v.UNDECIDED
    # identical differences: the sign (and the margin) is all there is
    assert v.compare([0.0] * 6, 0.01).outcome == v.EQUIVALENT
    assert v.compare([0.5] * 6, 0.01).outcome == v.BETTER


def test_tost_interval_inside_the_margin_is_equivalence():
    d = np.random.default_rng(3).normal(0.0, 0.2, 100)
    c = v.compare(d, 0.1)
    lo, hi = c.tost_ci
    assert (c.p_equiv <= 0.05) == (-0.1 < lo and hi < 0.1)


def test_margins_default_scaled_and_refused():
    assert v.margin_for("auc_entropy") == 0.01
    assert v.margin_for("rounds_to_half", rounds=40) == pytest.approx(2.0)
    assert v.margin_for("robots_lost", {"robots_lost": 2}) == 2.0
    with pytest.raises(ValueError, match="report.margins.speed"):
        v.check_margins({"speed": 0.1})
    with pytest.raises(ValueError, match=r"report.margins.auc_entropy=-1: must be a finite number > 0"):
        v.check_margins({"auc_entropy": -1})


def _claim(diffs, margin=0.1, mode="all"):
    comps = [v.compare(d, margin, key=f"c{i}") for i, d in enumerate(diffs)]
    if mode == "any":
        return v.decide([v.Requirement("r", tuple(comps), mode="any")])
    return v.decide([v.Requirement(c.key, (c,)) for c in comps])


def test_claim_rules():
    rng = np.random.default_rng(4)
    good = [rng.normal(1.0, 1.0, 30) for _ in range(3)]
    assert _claim(good).verdict == v.HOLDS
    assert _claim(good[:2] + [rng.normal(-1.0, 1.0, 30)]).verdict == v.FAILS
    # better than two rivals, the same as the third: refuted as stated
    same = rng.normal(0.0, 0.05, 60)
    d = _claim(good[:2] + [same])
    assert d.verdict == v.NO_DIFFERENCE and d.settled["c2"] == v.EQUIVALENT
    assert _claim(good[:2] + [rng.normal(0.0, 1.0, 30)]).verdict == v.UNDECIDED
    # "any" requirement: better on one metric and not worse on the other
    assert _claim([good[0], rng.normal(0.0, 1.0, 30)], mode="any").verdict == v.HOLDS


def _null_rate(reps, k, n, rng, mode="all"):
    false = 0
    for _ in range(reps):
        d = _claim([rng.normal(0.0, 1.0, n) for _ in range(k)], margin=0.01, mode=mode)
        false += d.verdict in (v.HOLDS, v.FAILS)
    return false


@pytest.mark.parametrize("k, mode", [(1, "all"), (6, "all"), (4, "any")])
def test_null_false_verdicts_stay_within_five_percent(k, mode):
    # nothing differs: the share of holds + does not hold must not exceed alpha = 5 %; with
    # 1500 claims a true rate of 5 % lies below the 99.9 % Clopper-Pearson upper bound of
    # the measured share, so this fails only if the rate is above 5 %
    rng = np.random.default_rng(5 + k)
    reps = 1500
    false = _null_rate(reps, k, 25, rng, mode)
    lo, hi = v.clopper_pearson(false, reps, 0.998)
    assert lo <= 0.05, (false, lo, hi)


def test_the_old_rule_would_fail_this_null_check():
    # any single comparison at 2.5 % per side over 6 comparisons: about 1 - 0.95**6 = 26 %
    rng = np.random.default_rng(9)
    reps, hits = 600, 0
    for _ in range(reps):
        hits += any(v.compare(rng.normal(0, 1, 25), 0.01).outcome in (v.BETTER, v.WORSE) for _ in range(6))
    assert v.clopper_pearson(hits, reps, 0.998)[0] > 0.05


def test_a_known_effect_is_found():
    rng = np.random.default_rng(6)
    holds = sum(_claim([rng.normal(0.8, 1.0, 25) for _ in range(3)]).verdict == v.HOLDS for _ in range(200))
    assert holds / 200 > 0.8  # power at 0.8 sd, 25 pairs, 3 comparisons (IUT: no adjustment)


def test_spending_shares_sum_to_one_and_obf_spends_little_early():
    s = v.Schedule.doubling(25, 400)
    assert s.looks == (25, 50, 100, 200, 400)
    assert sum(s.shares) == pytest.approx(1.0)
    assert s.shares[0] < 1e-6 < s.shares[-1]
    assert v.Schedule.doubling(25, 400, "pocock").shares == pytest.approx([0.2] * 5)
    with pytest.raises(ValueError, match="decide.max_trials=10"):
        v.Schedule.doubling(25, 10)
    with pytest.raises(ValueError, match="decide.spending='x'"):
        v.Schedule((5, 10), "x")


def _sequential_null(reps, schedule, rng):
    """Share of null claims (3 comparisons) ending holds / does not hold, looking at every look
    and stopping once decided."""
    false = 0
    for _ in range(reps):
        data = [rng.normal(0.0, 1.0, schedule.looks[-1]) for _ in range(3)]
        prev = {}
        for n, share in zip(schedule.looks, schedule.shares):
            comps = [v.sequential(v.compare(d[:n], 0.01, key=f"c{i}"), share, prev.get(f"c{i}"))
                     for i, d in enumerate(data)]
            prev = {c.key: c for c in comps}
            dec = v.decide([v.Requirement(c.key, (c,)) for c in comps])
            if dec.verdict != v.UNDECIDED_CLAIM:
                break
        false += dec.verdict in (v.HOLDS, v.FAILS)
    return false


@pytest.mark.parametrize("spending", ["obf", "pocock"])
def test_repeated_looks_do_not_inflate_the_null_rate(spending):
    rng = np.random.default_rng(7)
    reps = 800
    false = _sequential_null(reps, v.Schedule.doubling(5, 80, spending), rng)
    assert v.clopper_pearson(false, reps, 0.998)[0] <= 0.05


def test_naive_repeated_looks_would_inflate_it():
    # the same looks at the fixed 2.5 % per side, no spending: the rate climbs above 5 %
    rng = np.random.default_rng(8)
    reps, false = 800, 0
    for _ in range(reps):
        d = rng.normal(0.0, 1.0, 320)
        for n in (5, 10, 20, 40, 80, 160, 320):
            if v.compare(d[:n], 0.001).outcome in (v.BETTER, v.WORSE):
                false += 1
                break
    assert v.clopper_pearson(false, reps, 0.998)[0] > 0.05


def test_benjamini_hochberg_across_cells():
    rng = np.random.default_rng(10)
    strong = [_claim([rng.normal(1.5, 1.0, 30)]) for _ in range(5)]
    weak = v.decide([v.Requirement("c", (v.Comparison("c", "m", 30, 0.4, 1.0, 0.1, 0.02, 0.98, 1.0),))])
    assert weak.verdict == v.HOLDS
    r = v.fdr_verdicts(strong + [weak] + [_claim([rng.normal(0, 1, 30)]) for _ in range(40)])
    # the strong cells survive; a cell at p = 0.04 (directional) among 46 does not
    assert r.verdicts[:5] == [v.HOLDS] * 5 and r.verdicts[5] == v.UNDECIDED_CLAIM
    assert r.expected_wrong == pytest.approx(0.05 * r.decided)


def test_config_margins_are_the_engine_defaults():
    from dataclasses import asdict
    from pathlib import Path

    import yaml

    from bapp.run.appconfig import MarginsConfig

    conf = yaml.safe_load((Path(__file__).parents[2] / "conf" / "config.yaml").read_text())
    assert conf["report"]["margins"] == v.DEFAULT_MARGINS == asdict(MarginsConfig())
