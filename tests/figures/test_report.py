"""REPORT.md verdicts on synthetic data whose answer is known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bapp.figures import context, fig4, report, report_md, stats
from figures_helpers import fig3_frame as _fig3_frame, fig5_frame, make_rows, reference_gain

BASE_RATES = {"random": 0.01, "std_itp": 0.02, "sig": 0.03, "tid": 0.06}
BASE_LOSS = {"random": 0.8, "std_itp": 0.6, "sig": 0.2, "tid": 0.5}
#: paired trials per configuration: a test by betting on a bounded metric needs a few dozen to
#: reach its 2.5 % level even for a large difference (6 never can: the wealth grows at most by a
#: bounded factor per trial)
TRIALS = 60


def fig3_frame(rates=None, losses=None, trials=TRIALS, **kw):
    return _fig3_frame(rates, losses, trials=trials, **kw)


def test_tid_clearly_fastest_holds():
    c = report.claim_tid_fastest(fig3_frame(BASE_RATES, BASE_LOSS))
    assert c.verdict == report.HOLDS


def test_tid_clearly_slower_does_not_hold():
    rates = dict(BASE_RATES, tid=0.015)  # slower than std_itp and sig
    c = report.claim_tid_fastest(fig3_frame(rates, BASE_LOSS))
    assert c.verdict == report.FAILS


def _tid_copies_sig():
    """Fig. 3 rows whose TID entropy curves are copies of SIG's: every paired difference is 0."""
    df = fig3_frame(BASE_RATES, BASE_LOSS)
    for lam in (0.7, 0.9):
        sig = df[(df.planner == "sig") & (df.lethality == lam)].set_index(["trial", "round"])["entropy"]
        m = (df.planner == "tid") & (df.lethality == lam)
        df.loc[m, "entropy"] = [sig[(t, r)] for t, r in zip(df.loc[m, "trial"], df.loc[m, "round"])]
    return df


def test_tid_tied_with_sig_reads_no_difference_larger_than_the_margin():
    # every TID-vs-SIG difference is 0: equivalent within δ, so "TID fastest" is refuted as stated
    # (a margin of 0.2: zero differences show "within 0.01" only after some 330 trials)
    c = report.claim_tid_fastest(_tid_copies_sig(), margins={"auc_entropy": 0.2})
    # better than two rivals, the same as the third: the advantage over SIG is within δ
    assert c.verdict == report.NO_DIFFERENCE + ", in one of the advantages it needs"
    assert c.decision.settled["λ=0.9:auc_entropy:sig-tid"] == "equivalent within δ"
    assert c.decision.settled["λ=0.9:auc_entropy:random-tid"].startswith("better")


def test_tid_tied_with_every_rival_reads_no_difference_larger_than_the_margin():
    df = fig3_frame(dict.fromkeys(BASE_RATES, 0.03), BASE_LOSS)
    for p in ("random", "std_itp", "tid"):  # every planner's curves copy SIG's
        for lam in (0.7, 0.9):
            sig = df[(df.planner == "sig") & (df.lethality == lam)].set_index(["trial", "round"])["entropy"]
            m = (df.planner == p) & (df.lethality == lam)
            df.loc[m, "entropy"] = [sig[(t, r)] for t, r in zip(df.loc[m, "trial"], df.loc[m, "round"])]
    c = report.claim_tid_fastest(df, margins={"auc_entropy": 0.2})
    assert c.verdict == report.NO_DIFFERENCE


def test_a_tie_of_tid_and_sig_on_a_margin_far_below_the_noise_is_undecided():
    # SIG and TID draw from the same rate (independent noise): no difference, but 60 trials
    # cannot show equivalence within a margin far below the noise
    same = fig3_frame(dict(BASE_RATES, tid=BASE_RATES["sig"]), BASE_LOSS)
    c = report.claim_tid_fastest(same, margins={"auc_entropy": 1e-6})
    assert c.verdict == report.INCONCLUSIVE
    assert c.decision.undecided


def test_sig_fewest_robots_lost():
    assert report.claim_sig_safest(fig3_frame(BASE_RATES, BASE_LOSS)).verdict == report.HOLDS
    worse = dict(BASE_LOSS, sig=0.9)
    assert report.claim_sig_safest(fig3_frame(BASE_RATES, worse)).verdict == report.FAILS


def test_bapp_beats_baselines():
    assert report.claim_bapp_beats_baselines(fig3_frame(BASE_RATES, BASE_LOSS)).verdict == report.HOLDS
    # SIG slower than Std-ITP and losing more robots: significantly worse on both
    bad_rates, bad_loss = dict(BASE_RATES, sig=0.012), dict(BASE_LOSS, sig=0.95)
    assert report.claim_bapp_beats_baselines(fig3_frame(bad_rates, bad_loss)).verdict == report.FAILS


@pytest.mark.parametrize(
    "rate15, verdict",
    [(0.03 / 0.32, report.HOLDS),  # R15/R3 = 0.32 -> 68 % speed-up
     (0.03 / 0.8, report.FAILS)],  # 20 % speed-up
)
def test_scaling_speedup_verdict(rate15, verdict):
    df = fig5_frame(trials=40, rounds=60, rates_a={3: 0.03, 5: 0.05, 7: 0.07, 15: rate15})
    c = report.claim_scaling(df)
    assert c.verdict == verdict, "\n".join(c.body)


def test_budget_verdicts():
    assert report.claim_budget(fig5_frame(trials=60, rounds=20)).verdict == report.HOLDS
    worse = {15: 0.04, 7: 0.08, 5: 0.06, 3: 0.05}
    assert report.claim_budget(fig5_frame(trials=60, rounds=20, rates_b=worse)).verdict == report.FAILS


def test_theory_claim_from_the_grid():
    g = fig4.theory_grid(gain=reference_gain, curve_points=9, map_points=9, map_alphas=8, box_points=3)
    c = report.claim_theory(g)
    assert c.verdict == report.HOLDS
    g.positive_share[:] = 0.0
    assert report.claim_theory(g).verdict == report.FAILS


def test_report_renders_every_claim_and_missing_data(tmp_path):
    g = fig4.theory_grid(gain=reference_gain, curve_points=9, map_points=5, map_alphas=4, box_points=2)
    df = fig3_frame(trials=3, rounds=10)
    claims = report_md.paper_claims(df, g, df)
    text = report_md.write_report(tmp_path / "REPORT.md", claims)
    assert text == (tmp_path / "REPORT.md").read_text()
    assert text.count("## ") >= 7
    assert "![fig3.png](fig3.png)" in text and "config_hash" in text
    assert "not measured" in text and "fig5a" in text  # the Fig. 5 claims name the missing cell
    again = report_md.render(report_md.paper_claims(df, g, df))
    assert again == text  # fixed bootstrap seed: the same report twice


def test_stats_helpers():
    assert stats.t975(1) == pytest.approx(12.7062)
    assert stats.t975(60) == pytest.approx(2.0003, abs=1e-3)
    e = stats.t_interval([1.0, 2.0, 3.0])
    assert e.mean == 2.0 and e.low == pytest.approx(2 - 4.3027 / np.sqrt(3), abs=1e-4)
    a = stats.bootstrap_mean([0.1, 0.2, 0.3, 0.5])
    assert a == stats.bootstrap_mean([0.1, 0.2, 0.3, 0.5])
    assert stats.first_crossing([0, 1, 2], [1.0, 0.6, 0.4], 0.5) == pytest.approx(1.5)
    assert np.isnan(stats.first_crossing([0, 1], [1.0, 0.9], 0.5))


def test_failure_context_measures_the_failure_share():
    df = fig3_frame(trials=2, rounds=4)  # 2 lethalities x 2 trials x 4 rounds
    df["failed"] = df["round"] <= 3  # 3 of 4 deployments fail
    text = "\n".join(context.failure_context(df))
    assert "| fig3 | BAPP-TID | 16 | 75.0% | 0.0% | 79.4% (γ = 0.1, T = 15) |" in text


def test_resolution_is_the_interval_half_width_and_the_mde_at_80_percent_power():
    d = [0.3, -0.1, 0.2, 0.0, 0.4, -0.2, 0.1]
    e = stats.bootstrap_mean(d)
    sd = np.std(d, ddof=1)
    assert e.sd == pytest.approx(sd, rel=1e-12)
    assert e.mde80 == pytest.approx((1.959963984540054 + 0.8416212335729143) * sd / np.sqrt(7), rel=1e-12)
    assert e.half_width == pytest.approx((e.high - e.low) / 2)
    assert report.resolution(e) == f"±{e.half_width:.3g} / {e.mde80:.3g}"
    # nothing significant: the outcome names the interval end farthest from 0
    assert e.low < 0 < e.high
    assert report.undecided(e) == f"no difference larger than {max(-e.low, e.high):.3g}"
    assert report.undecided(stats.bootstrap_mean([0.1, 0.2])).startswith("too few paired trials")


def test_comparison_rows_give_estimate_confidence_sequence_margin_range_and_outcome():
    c = report.claim_tid_fastest(_tid_copies_sig())
    body = "\n".join(c.body)
    # the TID-vs-SIG rows are tied exactly: the estimate is 0, its confidence sequence symmetric
    # around it, and a margin of 0.01 is far too narrow for 60 zeros on a range of ±1
    cs = next(x for r in c.requirements for x in r.comparisons if x.key == "λ=0.9:auc_entropy:sig-tid").ci
    assert cs[0] == pytest.approx(-cs[1]) and 0 < cs[1] < 1
    assert (f"| BAPP-SIG − BAPP-TID | mean entropy over rounds (AUC) | 0 [{cs[0]:.3g}, {cs[1]:.3g}] (n=60) "
            "| ±0.01 (range ±1) | undecided |") in body
    wide = report.claim_tid_fastest(_tid_copies_sig(), margins={"auc_entropy": 0.5})
    assert "| ±0.5 (range ±1) | equivalent within δ |" in "\n".join(wide.body)


def test_cluster_share_pools_the_trials_and_resamples_them_whole():
    e = stats.cluster_share([1, 3, 0, 2, 4], [10, 10, 5, 5, 10])
    assert e.mean == pytest.approx(10 / 40) and e.n == 5
    assert e.low < e.mean < e.high
    # every resample is a mean of whole trials: it cannot exceed the best trial's share (0.4)
    assert e.high <= 0.4 + 1e-12 and e.low >= 0.0
    assert stats.cluster_share([], []).n == 0


def test_modulation_context_counts_decisive_deployments_per_configuration():
    rows = make_rows("fig3", trials=4, rounds=5, rate=0.02, loss_rate=0.5, planner="tid", lethality=0.9)
    rows += make_rows("fig3", trials=4, rounds=5, rate=0.02, loss_rate=0.5, planner="std_itp", lethality=0.9)
    df = pd.DataFrame(rows)
    decisive = (df["trial"] + df["round"]) % 4 == 0  # 5 of the 20 TID deployments
    df["alpha_decisive"] = np.where(df["planner"] == "tid", decisive, None)
    lines = context.modulation_context(df)
    table = [line for line in lines if line.startswith("| `fig3`")]
    assert len(table) == 1 and "`tid`" in table[0]  # std_itp's null rows are not counted
    assert "| 20 | 4 | 25 % [" in table[0]
    assert context.modulation_context(df.drop(columns="alpha_decisive")) == []


def _long_frame(rates, rounds=60):
    rows = []
    for n, rate in rates.items():
        rows += make_rows("fig5a_long", trials=5, rounds=rounds, rate=rate, loss_rate=0.3, n_robots=n, seed=n,
                          planner="tid", lethality=0.9, rows=20, cols=20, path_length=15)
    return pd.DataFrame(rows)


def test_scaling_claim_on_the_long_run_is_listed_only_with_its_rows():
    df5 = fig5_frame()
    titles = [c.title for c in report_md.paper_claims(None, None, df5)]
    assert not any("rounds" in t for t in titles)
    long = _long_frame({3: 0.004, 5: 0.01, 7: 0.02, 15: 0.05})  # n = 3 ends at about exp(-0.24)
    claims = report_md.paper_claims(None, None, df5, long)
    c = next(c for c in claims if c.title.endswith("run up to 60 rounds"))
    assert c.title == "15 robots reach 50 % entropy about 68 % sooner than 3, run up to 60 rounds"
    text = "\n".join(c.body)
    assert "the mean curve of n = 3 does not reach 50 % within 60 rounds" in text
    assert c.verdict == report.INCONCLUSIVE and c.figures == ["fig5_long.png"]
    slow = report.claim_scaling_long(_long_frame({3: 0.004, 5: 0.004, 7: 0.004, 15: 0.005}))
    assert "- 50 % is not reached within 60 rounds: neither the mean curve of n = 3 nor that of n = 15" in "\n".join(slow.body)


def test_the_long_run_figure_is_not_drawn_by_default():
    from bapp.figures.registry import figures

    specs = {f.name: f for f in figures()}
    assert specs["fig5_long"].presets == ("fig5a_long",) and specs["fig5_long"].on_demand
    assert not specs["meanfield"].on_demand and specs["meanfield"].presets == ("meanfield",)


def test_the_changes_section_compares_each_verdict_with_model_version_1():
    import pandas as pd

    df = fig3_frame(trials=25, rounds=100)  # the scale of model 1's verdicts
    claims = report_md.paper_claims(df, None, None)
    assert [c.key for c in claims] == ["tid_fastest", "sig_safest", "bapp_beats_baselines", "theory", "scaling", "budget"]
    text = "\n".join(context.changes_section(claims, df))
    prev = context.PREVIOUS_MODEL["verdicts"]
    measured = [c for c in claims if c.measured]
    assert [c.key for c in measured] == ["tid_fastest", "sig_safest", "bapp_beats_baselines"]
    for c in measured:
        row = [l for l in text.splitlines() if l.startswith(f"| {c.title} |")][0]
        assert row == f"| {c.title} | {prev[c.key]} | {c.verdict} | {'no' if prev[c.key] == c.verdict else '**yes**'} |"
    moved = sum(prev[c.key] != c.verdict for c in measured)
    assert (f"{moved} verdict(s) changed." if moved else "No verdict changed.") in text
    # the walk reading, measured: one deployment in four is short here
    walks = df[df.planner == "random"].copy()
    walks.loc[walks.index[::4], "path_len"] = 7
    df2 = pd.concat([df[df.planner != "random"], walks.assign(path_length=15)])
    line = [l for l in context.changes_section(claims, df2) if "shorter than T" in l][0]
    assert f"{(walks.path_len < 15).mean():.1%} of {len(walks)}" in line


def test_a_claim_without_data_is_not_counted_as_a_changed_verdict():
    claims = report_md.paper_claims(fig3_frame(trials=6, rounds=10), None, None)  # no Fig. 4 grid, no Fig. 5 rows
    missing = [c for c in claims if not c.measured]
    assert {c.key for c in missing} == {"theory", "scaling", "budget"}
    text = "\n".join(context.changes_section(claims, None))
    for c in missing:
        assert [l for l in text.splitlines() if l.startswith(f"| {c.title} |")][0].endswith("| not measured (data missing) | n/a |")


def test_the_atlas_rows_stay_out_of_the_pooled_context_tables():
    df = fig3_frame(trials=5, rounds=4)
    df["alpha_decisive"] = df["planner"].isin(["sig", "tid"]).where(df["planner"].isin(["sig", "tid"]))
    atlas = df.assign(experiment="atlas", config_hash=df["config_hash"] + "a", malfunction=0.01)
    both = pd.concat([df, atlas], ignore_index=True)
    assert context.failure_context(both) == context.failure_context(df)  # the atlas varies gamma: left out
    assert context.modulation_context(df) and context.failure_context(df)
    assert context.modulation_context(both) == context.modulation_context(df)  # it has its own per-cell table


def test_verdicts_at_another_scale_are_not_compared_with_model_1():
    # fig3_frame: 6 trials of 10 rounds, where model 1's verdicts rest on 25 trials of 100 rounds
    claims = report_md.paper_claims(fig3_frame(trials=6, rounds=10), None, None)
    text = "\n".join(context.changes_section(claims, None))
    for c in (c for c in claims if c.measured):
        row = [l for l in text.splitlines() if l.startswith(f"| {c.title} |")][0]
        assert row.endswith("| n/a (not comparable: 6 trials, model 1 had 25) |")
    assert "No verdict changed." in text


def test_paper_claims_take_the_configured_margins():
    df = fig3_frame(BASE_RATES, BASE_LOSS)
    claims = report_md.paper_claims(df, None, None, margins={"auc_entropy": 0.5})
    tid = next(c for c in claims if c.key == "tid_fastest")
    assert "| ±0.5 (range ±1) |" in "\n".join(tid.body)
    assert all(c.comparisons[0].margin == 0.5 for c in [r for r in tid.requirements])


def test_the_learned_planner_claim_holds_only_when_it_beats_each_hand_made_planner_on_both_metrics():
    rates, losses = dict(BASE_RATES, learned=0.12), dict(BASE_LOSS, learned=0.05)
    c = report.claim_learned_beats(fig3_frame(rates, losses))
    assert c.verdict == report.HOLDS
    keys = {x.key for r in c.requirements for x in r.comparisons}
    assert keys == {f"λ={lam}:{m}:{b}-learned" for lam in ("0.7", "0.9") for m in ("auc_entropy", "robots_lost")
                    for b in ("tid", "sig", "std_itp")}  # the random walk is not a rival of this claim
    # faster than all, but it loses more robots than SIG: the claim does not hold
    worse = report.claim_learned_beats(fig3_frame(rates, dict(losses, learned=0.6)))
    assert worse.verdict == report.FAILS
    # no rows of the learned planner: missing data, not a verdict
    assert report_md.safe_claim(report.claim_learned_beats, fig3_frame(BASE_RATES, BASE_LOSS),
                             title="t").verdict == report.verdicts.MISSING


def test_the_report_states_each_verdict_with_its_trials_margins_and_guarantee_in_one_sentence():
    c = report.claim_sig_safest(fig3_frame(BASE_RATES, BASE_LOSS))
    text = report_md.render([c])
    (line,) = [x for x in text.splitlines() if x.startswith(f"- {c.title}: **")]
    assert f"**{c.verdict}** at {TRIALS} paired trials per comparison" in line
    assert "δ = 1 on robots lost" in line and line.endswith(report.verdicts.GUARANTEE + ".")
    wide = report_md.render([report.claim_sig_safest(fig3_frame(BASE_RATES, BASE_LOSS), margins={"robots_lost": 2.5})])
    assert "δ = 2.5 on robots lost" in wide


def test_a_claim_no_trial_measures_is_not_stated_as_resting_on_zero_trials():
    import dataclasses

    c = report.claim_sig_safest(fig3_frame(BASE_RATES, BASE_LOSS))
    c.requirements = [dataclasses.replace(r, comparisons=tuple(dataclasses.replace(x, n=0) for x in r.comparisons))
                      for r in c.requirements]
    line = report_md.verdict_sentence(c)
    assert "no paired trial measures" in line and "at 0 paired trials" not in line
