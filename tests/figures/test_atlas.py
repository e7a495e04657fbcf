"""The claims atlas on synthetic rows: each cell gets the report's verdict of its own rows, and
its resolution (largest half-width of the paired intervals behind the claim)."""

from __future__ import annotations

import math

import matplotlib
import numpy as np
import pandas as pd
import pytest

from bapp.figures import atlas, report
from bapp.figures.data import MissingDataError, per_trial
from bapp.figures.registry import figures
from bapp.figures.stats import paired_difference
from figures_helpers import make_rows

matplotlib.use("Agg")

SLOW = {"random": 0.01, "std_itp": 0.02, "sig": 0.02, "tid": 0.01}
FAST_TID = {"random": 0.01, "std_itp": 0.02, "sig": 0.02, "tid": 0.08}
LOSS = {"random": 0.5, "std_itp": 0.5, "sig": 0.5, "tid": 0.5}


def atlas_frame(cells, trials=60, rounds=30):
    """Fig3-shaped atlas rows: ``cells`` maps a setting (failure_model, gamma, density, prior,
    lambda) to per-planner entropy rates."""
    rows = []
    for k, ((fm, g, d, prior, lam), rates) in enumerate(cells.items()):
        for i, (planner, rate) in enumerate(rates.items()):
            rows += make_rows("atlas", trials=trials, rounds=rounds, rate=rate, loss_rate=LOSS[planner],
                              seed=100 * k + i, planner=planner, lethality=lam, rows=10, cols=10,
                              path_length=15, failure_model=fm, explorer_malfunction=g, density=d, prior=prior)
    return pd.DataFrame(rows)


def test_tid_fastest_holds_in_one_cell_and_fails_in_the_other():
    df = atlas_frame({("per_step", 0.1, 0.2, 0.5, 0.9): FAST_TID, ("per_path", 0.1, 0.2, "density", 0.9): SLOW})
    verdicts = atlas.fig3_verdicts(df)
    tid = {v.setting["failure_model"]: v for v in verdicts if v.claim == "tid_fastest"}
    assert tid["per_step"].verdict == report.HOLDS
    assert tid["per_path"].verdict == report.FAILS
    assert tid["per_path"].setting["prior"] == "density" and tid["per_step"].setting["prior"] == "0.5"
    # the verdict is the report's claim function on that cell's rows alone
    cell = df[df["failure_model"] == "per_step"]
    assert report.claim_tid_fastest(cell, lethalities=(0.9,), experiment="atlas").verdict == report.HOLDS
    # every fig3 claim gets a verdict in every cell
    assert len(verdicts) == 2 * len(atlas.FIG3_CLAIMS)


def test_resolution_is_the_widest_paired_half_width():
    df = atlas_frame({("per_step", 0.1, 0.2, 0.5, 0.9): FAST_TID})
    v = next(v for v in atlas.fig3_verdicts(df) if v.claim == "tid_fastest")
    summ = {p: per_trial(g, "t").set_index("trial") for p, g in df.groupby("planner")}
    widths = [paired_difference(summ[b]["auc_entropy"].to_dict(), summ["tid"]["auc_entropy"].to_dict()).half_width
              for b in ("random", "std_itp", "sig")]
    assert v.resolution == pytest.approx(max(widths))
    assert v.trials == 60 and v.metric == "entropy AUC"


def test_fewer_trials_mean_coarser_resolution():
    few = atlas.fig3_verdicts(atlas_frame({("per_step", 0.1, 0.2, 0.5, 0.9): FAST_TID}, trials=4))
    many = atlas.fig3_verdicts(atlas_frame({("per_step", 0.1, 0.2, 0.5, 0.9): FAST_TID}, trials=40))
    r = {n: next(v.resolution for v in vs if v.claim == "tid_fastest") for n, vs in ((4, few), (40, many))}
    assert r[4] > r[40] > 0


def test_atlas_figure_colours_cells_by_verdict_and_report_lists_where_it_holds(tmp_path):
    # 100 trials: with only 2 cells (6 statements) e-BH keeps a verdict whose e-value is >= 60
    df = atlas_frame({("per_step", 0.1, 0.2, 0.5, 0.9): FAST_TID, ("per_path", 0.1, 0.2, "density", 0.9): SLOW},
                     trials=100)
    verdicts, decisive = atlas.draw_atlas(df, tmp_path / "atlas.png")
    assert decisive == []  # the synthetic rows carry no alpha_decisive
    assert (tmp_path / "atlas.png").exists() and (tmp_path / "atlas.pdf").exists()
    fig = atlas.build_atlas(verdicts)
    ax = fig.axes[0]  # tid_fastest
    colours = sorted(matplotlib.colors.to_hex(p.get_facecolor()) for p in ax.patches if p.get_gid() == "cell")
    assert colours == sorted([atlas.VERDICT_COLORS[report.HOLDS], atlas.VERDICT_COLORS[report.FAILS]])
    lines = atlas.report_section(verdicts)
    text = "\n".join(lines)
    assert "## Where the claims hold" in text
    tid_block = text.split("### " + report.TITLES["tid_fastest"])[1].split("###")[0]
    holds = next(line for line in tid_block.splitlines() if line.startswith("- **holds**"))
    fails = next(line for line in tid_block.splitlines() if line.startswith("- **does not hold**"))
    assert "per_step" in holds and "per_path" not in holds
    assert "per_path" in fails


def test_team_claims_per_failure_model_and_gamma():
    rows = []
    for fm, rates in (("per_step", {3: 0.03, 5: 0.05, 7: 0.07, 15: 0.3}), ("per_path", {3: 0.05, 5: 0.05, 7: 0.05, 15: 0.05})):
        for n, rate in rates.items():
            rows += make_rows("atlas_fig5a", trials=8, rounds=60, rate=rate, loss_rate=0.3, n_robots=n,
                              seed=n + (0 if fm == "per_step" else 50), planner="tid", lethality=0.9, rows=20,
                              cols=20, path_length=15, failure_model=fm, explorer_malfunction=0.1)
    verdicts = atlas.team_verdicts(pd.DataFrame(rows))
    assert {v.claim for v in verdicts} == {"scaling"}
    by = {v.setting["failure_model"]: v for v in verdicts}
    # same rates for n = 3 and 15: no speed-up, which the 68 % claim cannot be
    assert by["per_path"].verdict == report.FAILS
    assert by["per_path"].verdict == report.claim_scaling(
        pd.DataFrame(rows).query("failure_model == 'per_path'"), experiment="atlas_fig5a").verdict
    assert math.isfinite(by["per_step"].resolution)


def test_no_atlas_rows_is_missing_data():
    with pytest.raises(MissingDataError, match="make atlas"):
        atlas.fig3_verdicts(atlas_frame({("per_step", 0.1, 0.2, 0.5, 0.9): SLOW}).assign(experiment="fig3"))


def test_the_atlas_is_registered_on_demand_with_its_presets():
    spec = next(f for f in figures() if f.name == "atlas")
    assert spec.on_demand and spec.presets == ("atlas", "atlas_fig5a", "atlas_fig5b")
    assert {"failure_model", "prior"} <= set(spec.columns)
    assert [f.name for f in figures() if f.on_demand] == ["atlas", "fig5_long"]


def test_decisive_share_is_the_mean_of_per_trial_shares():
    df = atlas_frame({("per_step", 0.1, 0.2, 0.5, 0.9): FAST_TID}, trials=6, rounds=10)
    # trial t of SIG is decisive in its first t rounds; TID never
    df["alpha_decisive"] = (df["planner"] == "sig") & (df["round"] <= df["trial"])
    shares = {p: e for _, p, e in atlas.decisive_shares(df)}
    assert set(shares) == {"sig", "tid"}
    assert shares["sig"].mean == pytest.approx(np.mean([t / 10 for t in range(6)]))
    assert shares["tid"].mean == 0.0
    text = "\n".join(atlas.report_section(atlas.fig3_verdicts(df), atlas.decisive_shares(df)))
    assert "share decisive" in text and "BAPP-SIG" in text


def test_ebh_across_cells_demotes_weak_decided_cells_and_states_its_bound():
    from bapp import verdicts as engine

    def cell(i, e_holds):
        d = engine.Decision(engine.HOLDS if e_holds >= 40 else engine.UNDECIDED_CLAIM, 1 / e_holds, 1.0, 1.0,
                            e_holds=e_holds)
        return atlas.CellVerdict("tid_fastest", {"failure_model": "per_step", "explorer_malfunction": 0.1,
                                                 "density": 0.2, "prior": str(i), "lethality": 0.9},
                                 d.verdict, 0.01, "entropy AUC", 25, [f"h{i}"], d)

    cells = [cell(i, 1e6) for i in range(3)] + [cell(3, 50.0)] + [cell(4 + i, 1.0) for i in range(20)]
    r = atlas.adjust(cells)
    # 72 statements (3 per cell): the 3 strong cells pass m / (q k) = 72 / (0.05 * 3) = 480; the
    # 4th, at e = 50, would need 72 / (0.05 * 4) = 360
    assert [c.shown for c in cells[:3]] == [report.HOLDS] * 3
    assert cells[3].verdict == report.HOLDS and cells[3].shown == report.INCONCLUSIVE
    assert r.decided == 3 and r.statements == 72
    text = "\n".join(atlas.report_section(cells))
    assert "Decided cells: 4 of 24 before the adjustment, 3 after" in text
    assert "at most 0.05" in text and "decided before the adjustment, undecided after" in text


def test_the_atlas_reads_the_configured_margins():
    df = atlas_frame({("per_step", 0.1, 0.2, 0.5, 0.9): FAST_TID})
    conf = next(v for v in atlas.atlas_verdicts(df) if v.claim == "tid_fastest")
    wide = next(v for v in atlas.atlas_verdicts(df, margins={"auc_entropy": 0.9}) if v.claim == "tid_fastest")
    # conf/'s 0.01: TID's leads (0.37-0.48) exceed the margin; a margin of 0.9 is wider than them
    assert conf.verdict == report.HOLDS and wide.verdict == report.HOLDS + ", by less than δ"
    assert "mean entropy over rounds (AUC) 0.9" in "\n".join(atlas.report_section([wide], margins={"auc_entropy": 0.9}))
