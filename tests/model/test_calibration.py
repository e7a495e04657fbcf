"""The calibration of the verdicts (benchmarks/calibration.py) fails when the rule is wrong:
twice alpha, t-tests read at every look without correction, no Holm, the plain t-test at 25
trials on skewed data; and passes for the engine on the same families."""

from __future__ import annotations

from benchmarks import calibration as cal

FAMS = {f.name: f for f in cal.synthetic_families()}
DISCRETE, GAMMA = FAMS["discrete -1 (0.8) / +4 (0.2)"], FAMS["shifted gamma (skew 2)"]
MARGIN, CLAIM = FAMS["robots lost 0 (0.8) / 5 (0.2), mean = δ = 1"], FAMS["claim of 3: two-point ±1 nulls"]
AT_DELTA = FAMS["claim of 5: each advantage at δ (0.05 ± 0.3)"]
DECIDE = {"bapp-decide 25-400": cal.RULES["bapp-decide 25-400"]}
REPS = cal.design(0.025)[0]


def _failed(res):
    return {(r["family"], r["error"]) for r in res["rows"] if not r["passed"]}


def test_the_design_detects_one_and_a_half_times_nominal():
    from scipy.stats import binom

    n, c = cal.design(0.025)
    assert binom.cdf(c, n, 0.0375) <= 0.05 and binom.cdf(c, n, 0.025) >= 0.95
    # one fewer repetition-step has no such threshold
    assert all(binom.cdf(k, n - 10, 0.0375) > 0.05 or binom.cdf(k, n - 10, 0.025) < 0.95 for k in range(n))


def test_the_engine_passes_the_families_the_mutations_fail():
    res = cal.score([DISCRETE, GAMMA, MARGIN], REPS)
    assert res["passed"], cal.table(res)


def test_alpha_doubled_fails():
    # the skewed discrete null is where Ville's bound is tight enough for twice alpha to show
    # (about 3.2 % false worse); at the margin the test is conservative (2.0-2.4 % false
    # within delta of 5 %), so twice alpha stays under nominal there and is not asserted
    res = cal.score([DISCRETE], REPS, rules=DECIDE, mutation="alpha x2")
    assert not res["passed"] and (DISCRETE.name, "false worse") in _failed(res)


def test_no_anytime_correction_fails():
    # the t-test read at every look at its fixed-sample levels (no spending)
    res = cal.score([DISCRETE], REPS, rules=DECIDE, mutation="t-test at every look")
    assert (DISCRETE.name, "false worse") in _failed(res)


def test_the_plain_t_test_on_skewed_data_fails_at_25_trials():
    res = cal.score([GAMMA], REPS, rules={"fixed 25": (25,)}, mutation="t-test at every look")
    assert (GAMMA.name, "false worse") in _failed(res)


def test_no_holm_fails_and_holm_passes():
    assert cal.score([CLAIM], REPS, rules=DECIDE)["passed"]
    res = cal.score([CLAIM], REPS, rules=DECIDE, mutation="no Holm")
    assert (CLAIM.name, "false does not hold") in _failed(res)



def test_the_one_truth_table_resamples_a_pool_whose_mean_is_its_label():
    # "effect 0" must be a true mean of 0: 300 raw normal draws have a mean of -0.37 δ at this
    # seed, which read as 8.4 % false "worse" at 800 trials
    import numpy as np

    pool = cal.noise_pool(None)
    assert pool.size == 300 and abs(pool.mean()) < 1e-15 and 0.05 < pool.std() < 0.09
    raw = np.random.default_rng(2).normal(0.0, 0.07, 300)
    assert np.allclose(pool, raw - raw.mean())


def test_no_bonferroni_over_the_advantages_fails_and_the_rule_passes():
    # every advantage at exactly δ: "no difference larger than δ in one of them" is false; read
    # without the factor of 5 it is found more often than the 5 % nominal allows
    assert cal.score([AT_DELTA], REPS, rules=DECIDE)["passed"]
    res = cal.score([AT_DELTA], REPS, rules=DECIDE, mutation="no Bonferroni")
    assert (AT_DELTA.name, "false no difference") in _failed(res)


def test_a_kept_verdict_is_scored_false_exactly_where_its_statement_is():
    m = 0.01
    assert cal._wrong("holds", 0.0, m) and not cal._wrong("holds, by less than δ", 0.005, m)
    assert cal._wrong("does not hold", 0.0, m) and not cal._wrong("does not hold", -0.001, m)
    assert cal._wrong("no difference larger than δ", -0.01, m) and not cal._wrong("no difference larger than δ", 0.0099, m)
    assert not cal._wrong("undecided", 0.0, m)


def test_across_cells_runs_e_bh_as_bapp_decide_does_and_keeps_found_cells():
    out = {f["family"]: f for f in cal.across_cells(None, reps=3)}
    mixed = out["mixed: 0, +-delta, +-2 delta"]
    # the cells at +-2 delta (a third of the family) are found within 400 trials at sd 0.07
    assert mixed["kept_share"] > 0.2 and mixed["cells"] == 24
    assert all(0.0 <= f["fdr"] <= f["q"] and f["passed"] for f in out.values())
