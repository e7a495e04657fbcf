"""The meanfield figure and its report section, on a small synthetic frame."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bapp.figures import meanfield, report

TRIALS, ROUNDS = 6, 4


def _frame(seed=0, mf_excess=0.05):
    """Rows shaped like the meanfield preset's: one robot, every tracked column per round.

    In mean-field missions the mean-field log loss exceeds the tracked joint's by about
    ``mf_excess`` (with noise); joint missions carry the same columns."""
    rng = np.random.default_rng(seed)
    rows, h = [], 0
    for planner in ("std_itp", "tid"):
        for lam in (0.7, 0.9):
            for model in ("mean_field", "joint"):
                h += 1
                for t in range(TRIALS):
                    for r in range(1, ROUNDS + 1):
                        ent = 1.0 - 0.02 * r + 0.005 * rng.standard_normal()
                        ll = 0.6 + 0.01 * rng.standard_normal()
                        rows.append(dict(
                            config_hash=f"h{h}", experiment="meanfield", planner=planner, lethality=lam,
                            belief_model=model, trial=t, round=r, robot=0, n_robots=1,
                            entropy=ent, entropy_joint=ent + 0.001 * rng.standard_normal(),
                            logloss=ll + (mf_excess if model == "mean_field" else 0.0) + 0.01 * rng.standard_normal(),
                            logloss_joint=ll, brier=0.2 + 0.01 * rng.random(), brier_joint=0.2,
                            mf_gap=0.001 * r * rng.random(), joint_stderr=1e-4, robots_lost=int(r * rng.random() * 1.5),
                        ))
    return pd.DataFrame(rows)


def test_trial_summary_is_the_last_round_and_the_auc():
    df = _frame()
    cell = df[df.config_hash == "h1"]
    s = meanfield.trial_summary(cell)
    t0 = cell[cell.trial == 0].sort_values("round")
    assert s.loc[0, "final_logloss"] == t0["logloss"].iloc[-1]
    assert s.loc[0, "max_mf_gap"] == t0["mf_gap"].max()
    assert s.loc[0, "auc_entropy"] == pytest.approx((1.0 + t0["entropy"].sum()) / (ROUNDS + 1), abs=1e-15)
    assert s.loc[0, "auc_entropy_joint"] == pytest.approx((1.0 + t0["entropy_joint"].sum()) / (ROUNDS + 1), abs=1e-15)


def _cell_rows(df, planner, lam, model):
    c = df[(df.planner == planner) & (df.lethality == lam) & (df.belief_model == model)]
    return c[c["round"] == ROUNDS].set_index("trial").sort_index()


def test_overconfidence_is_the_paired_difference_on_the_same_trajectory():
    df = _frame()
    data = meanfield.collect(df)
    rows, signs = meanfield.overconfidence(data)
    last = _cell_rows(df, "std_itp", 0.7, "mean_field")
    by_hand = float((last["logloss"] - last["logloss_joint"]).mean())
    row = next(r for r in rows if r[:4] == ["Std-ITP", "0.7", "mean-field − joint", "final logloss"])
    assert row[4].startswith(f"{by_hand:.4g} [")
    assert row[6] == "mean-field higher"
    # log loss and Brier of 2 planners x 2 lethalities count; the entropy rows do not
    assert len(signs) == 8 and len(rows) == 12
    assert report.combine(signs) == report.HOLDS


def test_no_excess_log_loss_is_not_a_yes():
    data = meanfield.collect(_frame(mf_excess=0.0))
    _, signs = meanfield.overconfidence(data)
    # the log-loss signs (every other one): no systematic excess to find, so not all significant
    assert any(s <= 0 for s in signs[::2])
    assert report.combine(signs) != report.HOLDS


def test_joint_planning_compares_the_exact_posterior_of_both_missions():
    df = _frame()
    data = meanfield.collect(df)
    rows, signs = meanfield.joint_planning(data)
    mf, jm = _cell_rows(df, "tid", 0.9, "mean_field"), _cell_rows(df, "tid", 0.9, "joint")
    by_hand = float((mf["entropy_joint"] - jm["entropy"]).mean())  # mean-field mission − joint mission
    row = next(r for r in rows if r[:2] == ["BAPP-TID", "0.9"] and r[3] == meanfield.EXACT_ENTROPY_FINAL)
    assert row[4].startswith(f"{by_hand:.4g} [")
    assert len(signs) == 4


def test_the_figure_has_the_four_panels_per_lethality_and_the_section(tmp_path):
    data = meanfield.draw_meanfield(_frame(), tmp_path / "meanfield.png")
    assert (tmp_path / "meanfield.png").exists() and (tmp_path / "meanfield.pdf").exists()
    fig = meanfield.build_meanfield(data)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[:4] == ["(a) entropy, $\\lambda$ = 0.7", "(b) logloss, $\\lambda$ = 0.7",
                          "(c) mf_gap, $\\lambda$ = 0.7", "(d) robots_lost, $\\lambda$ = 0.7"]
    assert len(titles) == 8
    text = "\n".join(meanfield.report_section(data))
    assert "## What the mean-field belief loses" in text
    assert text.count("### ") == 3
    assert ("### 1. Is the mean-field belief over-confident: worse log loss and Brier than the joint on the same "
            "trajectory? **yes**") in text


def test_missing_preset_rows_raise_missing_data():
    df = _frame()
    df["experiment"] = "fig3"
    with pytest.raises(report.MissingDataError):
        meanfield.collect(df)
