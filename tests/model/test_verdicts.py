"""The verdict engine (bapp.verdicts) on paired differences whose truth is known: the betting
tests against a plain loop, their exact error rates by enumeration, the outcomes, the claims,
replay and e-BH."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from bapp import verdicts as v


def _loop_wealth(x, m, bound, side, cap=v.CAP, w=v.PRIOR_WEIGHT, level=v.ALPHA / 2, horizon=v.HORIZON,
                 follow=True):
    """The betting wealth with the predictable plug-in stake tuned to a horizon (Waudby-Smith
    and Ramdas 2023) of max(horizon, i) before trial i (counted from 1), or of ``horizon`` at
    every trial when not ``follow``, one trial at a time."""
    y = [(xi + bound) / (2 * bound) for xi in x]
    mm = (m + bound) / (2 * bound)
    if side < 0:
        y, mm = [1 - t for t in y], 1 - mm
    out, logk, s, sd = [], 0.0, 0.0, 0.0
    for i, yi in enumerate(y):
        mu = (w * mm + s) / (w + i)
        var = (w * 0.25 + sd) / (w + i)
        lam = min(math.sqrt(2 * math.log(1 / level) / (var * (max(horizon, i + 1) if follow else horizon))), cap / mm)
        logk += math.log1p(lam * (yi - mm))
        out.append(logk)
        s += yi
        sd += (yi - mu) ** 2
    return np.array(out)


def test_the_vectorised_wealth_is_the_loop():
    rng = np.random.default_rng(0)
    for bound, m, side in ((1.0, 0.0, 1), (1.0, 0.01, -1), (4.0, -1.0, 1), (100.0, 3.0, -1)):
        x = np.clip(rng.normal(m / 2, bound / 5, (3, 60)), -bound, bound)
        for level in (v.ALPHA / 2, v.ALPHA):
            got = v.log_wealth(x, m, bound, side, level=level)
            for row, g in zip(x, got):
                assert g == pytest.approx(_loop_wealth(row, m, bound, side, level=level), abs=1e-10)


def test_past_the_horizon_the_stakes_follow_the_trials_seen():
    # 1,200 trials: up to trial HORIZON the stakes are tuned to HORIZON, after it to the trial's
    # index, as the loop does; a stake tuned to HORIZON for ever would be another wealth
    rng = np.random.default_rng(1)
    x = np.clip(rng.normal(0.01, 0.15, 1200), -1.0, 1.0)
    got = v.log_wealth(x, 0.0, 1.0, 1)
    assert got == pytest.approx(_loop_wealth(x, 0.0, 1.0, 1), abs=1e-9)
    fixed = _loop_wealth(x, 0.0, 1.0, 1, follow=False)
    assert got[:v.HORIZON] == pytest.approx(fixed[:v.HORIZON], abs=1e-12)
    assert abs(got[-1] - fixed[-1]) > 1e-3


def test_stakes_are_predictable_and_keep_the_wealth_positive():
    # the first stake is made before any trial: with nothing seen the wealth after trial 1 is
    # what the prior bets; changing trial k never changes the wealth before k
    x = np.array([0.3, -0.2, 0.9, -1.0, 1.0, 0.0])
    base = v.log_wealth(x, 0.0, 1.0, 1)
    for k in range(len(x)):
        y = x.copy()
        y[k] = -y[k] if y[k] else 0.5
        assert v.log_wealth(y, 0.0, 1.0, 1)[:k] == pytest.approx(base[:k])
    # the worst case at the cap: every factor is at least 1 - CAP > 0
    worst = v.log_wealth(np.r_[np.ones(30), -np.ones(30)], 0.0, 1.0, 1)
    assert np.all(np.isfinite(worst))


def test_differences_outside_the_bound_are_refused():
    with pytest.raises(ValueError, match=r"outside \[-1, 1\]"):
        v.log_wealth([0.5, 1.5], 0.0, 1.0, 1)


def _exact_reject_prob(values, probs, n, m, bound, side, level):
    """P(the wealth ever reaches 1/level within n trials), by enumerating every sequence."""
    seqs = np.array(list(itertools.product(range(len(values)), repeat=n)))
    x = np.asarray(values)[seqs]
    prob = np.prod(np.asarray(probs)[seqs], axis=1)
    hit = np.max(v.log_wealth(x, m, bound, side), axis=1) >= math.log(1 / level)
    assert prob.sum() == pytest.approx(1.0)
    return float(prob[hit].sum())


@pytest.mark.parametrize("values, probs, bound", [
    ((-1.0, 4.0), (0.8, 0.2), 4.0),  # skewed, discrete: the issue's -1 / +4 null
    ((-1.0, 1.0), (0.5, 0.5), 1.0),  # the widest null the range allows
    ((-0.5, 0.0, 1.0), (0.4, 0.4, 0.2), 1.0),  # tied (40 % zeros), skewed
])
def test_ville_bound_holds_exactly_on_small_cases(values, probs, bound):
    # every sequence of 12 trials enumerated: the exact probability that the test of mu <= 0
    # (true mean exactly 0) ever rejects is at most its level, here a large level so that the
    # probability is not 0 and the bound is tested, not its trivial side
    mean = float(np.dot(values, probs))
    assert mean == pytest.approx(0.0)
    level = 0.4
    for side in (1, -1):
        p = _exact_reject_prob(values, probs, 12, 0.0, bound, side, level)
        assert 0.0 < p <= level, (side, p)


def test_ville_bound_at_a_margin_null_by_enumeration():
    # truth exactly at +delta: the test of mu >= delta (the upper half of "within delta")
    values, probs = (0.0, 5.0), (0.8, 0.2)  # robots lost 0 / 5: mean 1 = delta
    p = _exact_reject_prob(values, probs, 12, 1.0, 5.0, -1, 0.4)
    assert 0.0 < p <= 0.4


def test_outcomes_on_known_cases():
    rng = np.random.default_rng(2)
    big = v.compare(np.clip(rng.normal(0.3, 0.1, 200), -1, 1), 0.05, bound=1.0)
    assert big.outcome == v.BETTER + v.MORE
    small = v.compare(np.clip(rng.normal(0.02, 0.02, 1500), -1, 1), 0.05, bound=1.0)
    assert small.outcome == v.BETTER + v.LESS
    worse = v.compare(np.clip(rng.normal(-0.3, 0.1, 200), -1, 1), 0.05, bound=1.0)
    assert worse.outcome.startswith(v.WORSE)
    same = v.compare(np.clip(rng.normal(0.0, 0.02, 800), -1, 1), 0.01, bound=1.0)
    assert same.outcome == v.EQUIVALENT
    assert v.compare(rng.normal(0.0, 0.2, 10).clip(-1, 1), 0.01, bound=1.0).outcome == v.UNDECIDED
    # constant differences: zero is never "better"; a constant inside the margin is equivalent
    # only once enough trials say so; a constant at delta is never within delta
    assert v.compare(np.zeros(400), 0.01, bound=1.0).p_better == 1.0
    assert v.compare(np.zeros(25), 0.01, bound=1.0).outcome == v.UNDECIDED
    assert v.compare(np.zeros(400), 0.01, bound=1.0).outcome == v.EQUIVALENT
    assert v.compare(np.full(800, 0.01), 0.01, bound=1.0).p_below == 1.0
    assert v.compare([0.5] * 40, 0.01, bound=1.0).outcome.startswith(v.BETTER)
    assert v.compare([], 0.01, bound=1.0).n == 0


def test_the_confidence_sequence_agrees_with_the_tests():
    rng = np.random.default_rng(3)
    for mu in (0.0, 0.05, -0.08):
        c = v.compare(np.clip(rng.normal(mu, 0.1, 300), -1, 1), 0.02, bound=1.0)
        lo, hi = c.ci
        assert lo <= c.mean <= hi
        assert (lo > 0) == (c.p_better <= 0.025) and (hi < 0) == (c.p_worse <= 0.025)


def test_replay_reads_every_look_and_stays_once_decided():
    rng = np.random.default_rng(4)
    d = np.clip(rng.normal(0.04, 0.07, 400), -1, 1)
    out = v.replay(d, margin=0.01, bound=1.0)
    assert [n for n, _ in out] == [25, 50, 100, 200, 400]
    words = [o for _, o in out]
    first = next(i for i, o in enumerate(words) if o != v.UNDECIDED)
    assert all(o == words[first] for o in words[first:])
    assert words[-1].startswith("better")
    # the fixed rule is the same machinery read once, at 25 trials
    assert v.replay(d, margin=0.01, looks=(25,), bound=1.0) == [out[0]]
    assert v.replay(d[:30], margin=0.01, bound=1.0)[-1][0] == 30
    for _, o in out:
        assert o.split()[0] in ("better", "worse", "equivalent", "undecided")


def test_replay_outcomes_do_not_depend_on_later_trials():
    # what is read at look k uses trials 1..k only: the guarantee of a later extension
    rng = np.random.default_rng(5)
    d = np.clip(rng.normal(0.0, 0.05, 800), -1, 1)
    short = v.replay(d[:400], margin=0.01, bound=1.0)
    long = v.replay(d, margin=0.01, bound=1.0)
    assert long[:len(short)] == short


def _claim(diffs, margin=0.05, mode="all", bound=1.0):
    comps = [v.compare(np.clip(d, -bound, bound), margin, key=f"c{i}", bound=bound) for i, d in enumerate(diffs)]
    if mode == "any":
        return v.decide([v.Requirement("r", tuple(comps), mode="any")])
    return v.decide([v.Requirement(c.key, (c,)) for c in comps])


def test_claim_rules():
    rng = np.random.default_rng(6)
    good = [rng.normal(0.3, 0.1, 200) for _ in range(3)]
    assert _claim(good).verdict == v.HOLDS
    assert _claim(good[:2] + [rng.normal(-0.3, 0.1, 200)]).verdict == v.FAILS
    same = [rng.normal(0.0, 0.02, 600) for _ in range(3)]
    assert _claim(same).verdict == v.NO_DIFFERENCE
    # better than two rivals, the same as the third: one advantage the claim needs is within δ,
    # so the claim as stated is refuted at the margin (Bonferroni over its 3 requirements)
    assert _claim(good[:2] + [same[0]]).verdict == v.NO_DIFFERENCE + v.SHORT
    assert v.verdict_word(v.NO_DIFFERENCE + v.SHORT) == v.NO_DIFFERENCE
    assert _claim(good[:2] + [rng.normal(0.0, 0.3, 20)]).verdict == v.UNDECIDED_CLAIM
    assert _claim([good[0], rng.normal(0.0, 0.3, 20)], mode="any").verdict == v.HOLDS
    # a comparison with no paired trial: missing data, not undecided
    assert _claim(good[:2] + [np.array([])]).verdict == v.MISSING
    assert v.decide([]).verdict == v.MISSING


def test_holm_matches_statsmodels():
    from statsmodels.stats.multitest import multipletests

    p = np.random.default_rng(0).random(17) ** 3
    assert v._holm(p) == pytest.approx(multipletests(p, method="holm")[1])


def test_ebh_is_the_paper_procedure():
    # e-BH rejects the k largest e-values, k the largest with e_(k) >= m / (q k)
    e = np.array([400.0, 90.0, 1.0, 0.5, 35.0, 2.0, 70.0, 0.0])
    m, q = e.size, 0.05
    srt = np.sort(e)[::-1]
    k = max([i for i in range(1, m + 1) if srt[i - 1] >= m / (q * i)], default=0)
    kept = v.ebh(e, q)
    assert kept.sum() == k and set(np.nonzero(kept)[0]) == set(np.argsort(-e)[:k])
    assert not v.ebh(np.ones(10)).any()


def test_ebh_across_cells_keeps_strong_cells_and_says_its_bound():
    rng = np.random.default_rng(7)
    strong = [_claim([rng.normal(0.3, 0.1, 200)]) for _ in range(5)]
    null = [_claim([rng.normal(0.0, 0.3, 25)]) for _ in range(40)]
    r = v.ebh_verdicts(strong + null)
    assert r.verdicts[:5] == [v.HOLDS] * 5 and all(x == v.UNDECIDED_CLAIM for x in r.verdicts[5:])
    assert r.statements == 3 * 45 and "at most 0.05" in r.bound_text


def test_e_values_are_e_values_under_the_null():
    # the wealth at a fixed n has mean <= 1 when the null holds (here exactly at mu = 0)
    rng = np.random.default_rng(8)
    x = rng.choice([-1.0, 4.0], p=[0.8, 0.2], size=(20000, 25))
    k = np.exp(v.log_wealth(x, 0.0, 4.0, 1)[:, -1])
    assert k.mean() <= 1.0 + 4 * k.std() / math.sqrt(k.size)


def test_margins_default_scaled_and_refused():
    assert v.margin_for("auc_entropy") == 0.01
    assert v.margin_for("rounds_to_half", rounds=40) == pytest.approx(2.0)
    assert v.margin_for("robots_lost", {"robots_lost": 2}) == 2.0
    with pytest.raises(ValueError, match="report.margins.speed"):
        v.check_margins({"speed": 0.1})
    with pytest.raises(ValueError, match=r"report.margins.auc_entropy=-1: must be a finite number > 0"):
        v.check_margins({"auc_entropy": -1})
    assert v.bound_for("robots_lost", rounds=100, robots=1) == 100.0
    assert v.bound_for("rounds_to_half", rounds=40) == 40.0


def test_schedule():
    assert v.Schedule.doubling(25, 400).looks == (25, 50, 100, 200, 400)
    assert v.default_looks(800) == (25, 50, 100, 200, 400, 800)
    assert v.default_looks(10) == (10,)
    with pytest.raises(ValueError, match="decide.max_trials=10"):
        v.Schedule.doubling(25, 10)


def test_config_margins_are_the_engine_defaults():
    from dataclasses import asdict
    from pathlib import Path

    import yaml

    from bapp.run.appconfig import MarginsConfig

    conf = yaml.safe_load((Path(__file__).parents[2] / "conf" / "config.yaml").read_text())
    assert conf["report"]["margins"] == v.DEFAULT_MARGINS == asdict(MarginsConfig())


def test_ebh_across_cells_counts_a_statement_only_as_its_cells_verdict():
    """A large e-value of a statement that is not its cell's verdict must not lower the threshold
    of the others: e-BH then keeps a set that is not self-consistent. Two cells, six statements:
    cell 2 (holds, e = 61) passes 6 / (0.05 * 2) = 60 only if cell 1's e = 1e9 counts, but cell 1's
    verdict is undecided, so alone cell 2 needs 6 / 0.05 = 120."""
    undecided = v.Decision(v.UNDECIDED_CLAIM, 1.0, 1.0, 1.0, e_holds=1e9)
    holds = v.Decision(v.HOLDS, 1 / 61, 1.0, 1.0, e_holds=61.0)
    assert v.verdict_e(undecided) == (0.0, 0.0, 0.0) and v.verdict_e(holds) == (61.0, 0.0, 0.0)
    r = v.ebh_verdicts([undecided, holds])
    assert r.verdicts == [v.UNDECIDED_CLAIM, v.UNDECIDED_CLAIM] and r.decided == 0
    assert v.ebh_verdicts([undecided, v.Decision(v.HOLDS, 0.0, 1.0, 1.0, e_holds=120.0)]).decided == 1
    # e given explicitly (bapp-decide's running e-values) replaces the decision's own
    assert v.ebh_verdicts([holds], e=[(20.0, 0.0, 0.0)]).decided == 0


def _comp(key, p_equiv, e_equiv=1.0):
    return v.Comparison(key, "auc_entropy", 100, 0.0, 0.1, 0.01, 0.5, 0.5, p_equiv, p_below=p_equiv,
                        p_above=p_equiv, e=(1.0, 1.0, e_equiv, e_equiv))


def test_no_difference_in_one_requirement_is_bonferroni_over_the_requirements():
    """The requirement within δ is picked from the data, so its p-value is multiplied by the
    number of requirements k: with k = 4, p = 0.02 is not enough (0.08 > 0.05), 0.01 is."""
    far = [v.Requirement(f"r{i}", (_comp(f"c{i}", 0.9),)) for i in range(3)]
    assert v.decide([v.Requirement("t", (_comp("t", 0.02),)), *far]).verdict == v.UNDECIDED_CLAIM
    d = v.decide([v.Requirement("t", (_comp("t", 0.0125),)), *far])
    assert d.verdict == v.NO_DIFFERENCE + v.SHORT and d.p_nodiff == pytest.approx(0.05)
    # an "any" requirement is within δ only if all of its comparisons are (intersection-union)
    mixed = v.Requirement("m", (_comp("m1", 0.001), _comp("m2", 0.9)), mode="any")
    assert v.decide([mixed, *far]).verdict == v.UNDECIDED_CLAIM
    # every comparison within δ: the plain wording
    assert v.decide([v.Requirement(f"a{i}", (_comp(f"a{i}", 0.001),)) for i in range(4)]).verdict == v.NO_DIFFERENCE


def test_the_no_difference_e_value_is_the_mean_of_each_requirements_smallest():
    # under "no requirement within δ" each requirement has one true null; the smallest e of a
    # requirement is at most that one's, and a mean of e-values is an e-value
    reqs = [v.Requirement("a", (_comp("a1", 0.5, 30.0), _comp("a2", 0.5, 10.0)), mode="any"),
            v.Requirement("b", (_comp("b", 0.5, 50.0),))]
    assert v.decide(reqs).e_nodiff == pytest.approx((10.0 + 50.0) / 2)


@pytest.mark.parametrize("kw, match", [
    ({"margin": 0}, r"margin=0: must be a finite number > 0"),
    ({"margin": float("nan")}, r"margin=nan"),
    ({"margin": "a"}, r"margin='a'"),
    ({"margin": 0.1, "alpha": 0}, r"alpha=0: must be a number in \(0, 1\)"),
    ({"margin": 0.1, "alpha": "x"}, r"alpha='x'"),
    ({"margin": 0.1, "looks": (10, 5)}, r"looks=\(10, 5\): must be increasing positive integers"),
    ({"margin": 0.1, "looks": (0, 5)}, r"looks=\(0, 5\)"),
    ({"margin": 0.1, "looks": (2.5,)}, r"looks: 2.5 is not an integer"),
])
def test_replay_refuses_bad_arguments_with_the_name_and_value(kw, match):
    # a margin of 0 used to read "undecided" for ever, and looks out of order were read as given
    with pytest.raises(ValueError, match=match):
        v.replay(np.zeros(30), bound=1.0, **kw)


def test_the_stakes_never_depend_on_the_run_length_so_an_extension_rereads_the_same_wealth():
    # the horizon is a constant: the first 400 trials' wealth is the same whether the run stops
    # there or is extended to 1,600, so a verdict read at 400 is read the same way afterwards
    x = np.random.default_rng(3).normal(0.005, 0.07, 1600).clip(-1, 1)
    short, long_ = v.log_wealth(x[:400], 0.0, 1.0, 1), v.log_wealth(x, 0.0, 1.0, 1)
    assert np.array_equal(short, long_[:400])
    assert v.replay(x[:800], margin=0.01, bound=1.0) == v.replay(x, margin=0.01, bound=1.0)[:6]


def _nulls_true(shape, mu, delta):
    """The three statements' nulls for truth ``mu`` (one value per comparison, in the order of
    ``shape``: a list of (mode, number of comparisons) requirements), read off their definitions."""
    it = iter(mu)
    reqs = [(mode, [next(it) for _ in range(n)]) for mode, n in shape]
    met = [all(m > 0 for m in ms) if mode == "all" else any(m > 0 for m in ms) for mode, ms in reqs]
    holds_false = not all(met)
    fails_false = all(m >= 0 for m in mu)
    nodiff_false = all(any(abs(m) >= delta for m in ms) for _, ms in reqs)
    return holds_false, fails_false, nodiff_false


@pytest.mark.parametrize("shape", [
    [("all", 1)],
    [("all", 1), ("all", 1), ("all", 1)],  # a dominance claim (one comparison per requirement)
    [("any", 2), ("any", 2)],  # "beats the baselines": better on one of two metrics
    [("all", 1), ("any", 3)],
    [("all", 2)],  # needs two advantages at once: the argument breaks
    [("all", 1), ("all", 3)],
])
def test_how_many_statements_can_be_false_at_once_matches_brute_force(shape):
    """true_nulls says 2 exactly when no truth makes all three of a claim's statements false; over
    a grid of truths around 0 and ±delta (every comparison's value among 7), the brute force agrees."""
    delta, grid = 0.01, (-0.02, -0.01, -0.005, 0.0, 0.005, 0.01, 0.02)
    n = sum(k for _, k in shape)
    all_three = any(all(_nulls_true(shape, mu, delta)) for mu in itertools.product(grid, repeat=n))
    reqs = [v.Requirement(f"r{i}", tuple(_comp(f"r{i}c{j}", 0.5) for j in range(k)), mode)
            for i, (mode, k) in enumerate(shape)]
    assert v.true_nulls(reqs) == (3 if all_three else 2)
    assert v.decide(reqs).nulls == v.true_nulls(reqs)


def test_ebh_counts_the_nulls_that_can_be_true_at_once():
    """e-BH with an upper bound m0 on the true nulls: the threshold is m0 / (q k), not m / (q k)."""
    e = np.full(36, 0.0)
    e[:12] = 40.0  # 12 cells decided at a comparison's own level, 36 statements, at most 24 false
    assert v.ebh(e, 0.05, nulls=24).sum() == 12  # 24 / (0.05 * 12) = 40
    assert not v.ebh(e, 0.05).any()  # 36 / (0.05 * 12) = 60
    assert not v.ebh(e - 1e-9, 0.05, nulls=24).any()
    for bad in (0, -1, 37):
        with pytest.raises(ValueError, match=rf"nulls={bad}: must be in \(0, 36\]"):
            v.ebh(e, 0.05, nulls=bad)


def test_ebh_across_cells_threshold_is_two_statements_per_bapp_claim():
    rng = np.random.default_rng(11)
    cells = [_claim([rng.normal(0.3, 0.1, 200)]) for _ in range(12)]
    assert all(d.nulls == 2 for d in cells)
    at_40 = [replace(d, e_holds=40.0) for d in cells]
    r = v.ebh_verdicts(at_40)
    assert r.decided == 12 and r.statements == 36 and r.nulls == 24
    assert "at most 24 of the 36 can be false at once" in r.bound_text
    # the same e-values in cells whose claim needs two advantages at once: all three count
    r3 = v.ebh_verdicts([replace(d, nulls=3) for d in at_40])
    assert r3.decided == 0 and r3.nulls == 36 and "can be false at once" not in r3.bound_text
