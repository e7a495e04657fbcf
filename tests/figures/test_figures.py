"""Figure functions on small synthetic results: panels, curves, errors, determinism."""

from __future__ import annotations

import matplotlib
import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_hex

from bapp.figures import ablation, fig1, fig3, fig4, fig5, sensitivity, style
from bapp.figures.data import MissingDataError, curve_matrix, per_trial
from bapp.figures.mission_view import Snapshot, draw_map
from figures_helpers import fake_state, fig3_frame, fig5_frame, make_rows, reference_gain


def _curves(ax):
    return [l for l in ax.get_lines() if l.get_label() and not l.get_label().startswith("_")]


def test_fig3_has_four_panels_with_one_banded_curve_per_planner():
    df = fig3_frame(trials=4, rounds=12)
    fig = fig3.build_fig3(df)
    axes = fig.axes
    assert len(axes) == 4
    for ax in axes:
        lines = _curves(ax)
        assert [l.get_label() for l in lines] == [style.planner_label(p) for p in style.PLANNERS]
        assert [to_hex(l.get_color()) for l in lines] == [style.PLANNER_COLORS[p] for p in style.PLANNERS]
        assert sum(isinstance(c, PolyCollection) for c in ax.collections) == 4  # one CI band each
        for l in lines:  # round 0 prepended: 12 rounds -> 13 points
            assert len(l.get_xdata()) == 13 and l.get_xdata()[0] == 0
    for ax in axes[:2]:  # entropy panels start at exactly 1
        assert all(l.get_ydata()[0] == 1.0 for l in _curves(ax))
    for ax in axes[2:]:  # robots lost start at 0 and never decrease
        for l in _curves(ax):
            y = np.asarray(l.get_ydata())
            assert y[0] == 0 and np.all(np.diff(y) >= 0)
    assert "0.7" in axes[0].get_title() and "0.9" in axes[1].get_title()
    assert axes[2].get_xlabel() == "deployment" and axes[0].get_ylabel() == "normalised map entropy"


def test_fig3_curve_is_the_mean_over_trials():
    df = fig3_frame(trials=5, rounds=10)
    fig = fig3.build_fig3(df)
    cell = df[(df.planner == "sig") & (df.lethality == 0.9)]
    _, m, _ = curve_matrix(cell, "entropy", "t", 1.0)
    line = [l for l in _curves(fig.axes[1]) if l.get_label() == "BAPP-SIG"][0]
    np.testing.assert_allclose(line.get_ydata(), m.mean(axis=0))


def test_missing_cell_is_named():
    df = fig3_frame(trials=3, rounds=5)
    df = df[~((df.planner == "tid") & (df.lethality == 0.9))]
    with pytest.raises(MissingDataError, match=r"Fig\. 3.*planner='tid'.*lethality=0\.9"):
        fig3.build_fig3(df)


def test_missing_column_is_named():
    df = fig3_frame(trials=3, rounds=5).drop(columns=["robots_lost"])
    with pytest.raises(MissingDataError, match="robots_lost"):
        fig3.build_fig3(df)


def test_two_configs_in_one_cell_are_an_error():
    df = fig3_frame(trials=2, rounds=5)
    other = df[(df.planner == "sig") & (df.lethality == 0.7)].copy()
    other["config_hash"] = "other"
    with pytest.raises(MissingDataError, match="matches 2 configurations"):
        fig3.build_fig3(pd.concat([df, other]))


def test_per_trial_summaries():
    rows = make_rows("x", trials=1, rounds=4, rate=0.0, loss_rate=0.0, planner="tid")
    df = pd.DataFrame(rows)
    df["entropy"] = df["round"].map({1: 0.8, 2: 0.6, 3: 0.4, 4: 0.3})
    s = per_trial(df, "t").iloc[0]
    assert s.final_entropy == pytest.approx(0.3)
    assert s.auc_entropy == pytest.approx((1 + 0.8 + 0.6 + 0.4 + 0.3) / 5)
    assert s.rounds_to_half == pytest.approx(2.5)  # 0.6 at round 2, 0.4 at round 3


def test_fig5_panels_label_team_sizes_and_budget_splits():
    fig = fig5.build_fig5(fig5_frame(trials=3, rounds=8))
    a, b = fig.axes
    assert [l.get_label() for l in _curves(a)] == ["n = 3", "n = 5", "n = 7", "n = 15"]
    assert [l.get_label() for l in _curves(b)] == ["15 x 7", "7 x 15", "5 x 21", "3 x 35"]
    assert sum(isinstance(c, PolyCollection) for c in a.collections) == 4
    # the 50 % line
    assert any(np.allclose(l.get_ydata(), 0.5) for l in a.get_lines())


def test_fig5_missing_team_is_named():
    df = fig5_frame(trials=2, rounds=5)
    df = df[~((df.experiment == "fig5b") & (df.n_robots == 5))]
    with pytest.raises(MissingDataError, match=r"experiment='fig5b'.*n_robots=5"):
        fig5.build_fig5(df)


def test_fig4_theory_grid_and_panels():
    g = fig4.theory_grid(gain=reference_gain, curve_points=19, map_points=9, map_alphas=8, box_points=2)
    alphas = list(g.curve_alphas)
    np.testing.assert_allclose(g.curves[alphas.index(1.0)], 0.0, atol=1e-12)  # alpha = 1 is Shannon
    off = np.abs(g.curve_p - 0.5) > 1e-9
    assert np.all(g.curves[alphas.index(0.5)][off] > 0)  # I_B > I_BGS for alpha < 1 at lambda .9, gamma .1
    assert np.all(g.curves[alphas.index(2.0)][off] < 0)
    fig = fig4.build_fig4(g)
    ax_a, ax_b = fig.axes[0], fig.axes[1]
    assert len([l for l in ax_a.get_lines() if l.get_label().startswith("$\\alpha$")]) == len(alphas)
    contours = [c for c in ax_b.collections if isinstance(c, matplotlib.contour.ContourSet)]
    assert contours and list(contours[0].levels) == [0.0]
    assert contours[0].get_linestyles()[0][1] is not None  # dashed
    assert ax_b.get_xlabel().startswith("prior") and ax_b.get_ylabel() == "$\\alpha$"


def test_fig4_uses_bapp_information():
    pytest.importorskip("bapp.information")
    gain = fig4.default_gain()
    for p, lam, gam, a in [(0.2, 0.9, 0.1, 0.5), (0.7, 0.75, 0.25, 2.0), (0.5, 0.99, 0.01, 0.3)]:
        for obj in ("shannon", "be_prior"):
            assert gain(p, lam, gam, obj, a) == pytest.approx(reference_gain(p, lam, gam, obj, a), abs=1e-9)


def test_fig1_draws_paths_by_behaviour_mode():
    snap = Snapshot.of(fake_state())
    fig = fig1.build_fig1(snap)
    ax = fig.axes[0]
    paths = [l for l in ax.get_lines() if l.get_gid() == "path"]
    assert len(paths) == 3
    assert [to_hex(l.get_color()) for l in paths] == [
        style.MODE_COLORS["conservative"], style.MODE_COLORS["neutral"], style.MODE_COLORS["aggressive"]
    ]
    assert [l.get_linestyle() for l in paths] == ["-", "--", "-"]  # the second robot failed
    # paths start at the base
    assert (paths[0].get_xdata()[0], paths[0].get_ydata()[0]) == (snap.base[1], snap.base[0])
    hazards = [p for p in ax.patches if p.get_gid() == "hazard"]
    assert len(hazards) == int(snap.truth.sum())
    assert any(l.get_gid() == "sector" for l in ax.get_lines())
    assert len([l for l in ax.get_lines() if l.get_gid() == "base"]) == 1


def test_fig1_pick_round_prefers_mixed_behaviours():
    snaps = [Snapshot.of(fake_state(r)) for r in (1, 2, 3)]
    snaps[0].alphas = [1.0, 1.0, 1.0]
    snaps[2].alphas = [0.5, 0.5, 0.5]
    assert fig1.pick_round(snaps).round == 2


def test_snapshot_is_a_copy():
    s = fake_state()
    snap = Snapshot.of(s)
    s.belief[:] = 0.3
    assert not np.allclose(snap.belief, 0.3)


def _sens_frame():
    rows = []
    # at low malfunction TID is fastest, at high malfunction SIG is
    for d in (0.1, 0.3):
        for g in (0.01, 0.1):
            for i, p in enumerate(style.PLANNERS):
                fast = {"random": 0.01, "std_itp": 0.02, "sig": 0.03, "tid": 0.06}
                if g == 0.1:
                    fast = {"random": 0.01, "std_itp": 0.02, "sig": 0.06, "tid": 0.03}
                rows += make_rows("sensitivity", trials=5, rounds=10, rate=fast[p], loss_rate=0.3,
                                  seed=i, planner=p, lethality=0.9, density=d, explorer_malfunction=g)
    return pd.DataFrame(rows)


def test_sensitivity_ranks_and_draws_each_cell():
    fig, ranks = sensitivity.build_sensitivity(_sens_frame())
    auc = [r for r in ranks if r.metric == "auc_entropy"]
    assert len(auc) == 4
    for r in auc:
        assert r.order[0] == ("sig" if r.malfunction == 0.1 else "tid") and r.decisive
    cells = [p for p in fig.axes[0].patches if p.get_gid() == "cell"]
    assert len(cells) == 4
    text = "\n".join(sensitivity.report_section(ranks))
    assert "winner changes" in text
    for r in ranks:  # the lead: runner-up - winner per trial, positive in the mean by the ranking
        assert r.lead.mean >= 0 and r.lead.n == 5
        # paired over the same trials, the mean lead is the gap between the two planners' means
        assert r.lead.mean == pytest.approx(r.means[r.order[1]] - r.means[r.order[0]])
    row = [l for l in text.splitlines() if l.startswith(f"| {auc[0].density:g} | {auc[0].malfunction:g} |")][0]
    assert row.split("|")[5].strip() == auc[0].lead.fmt(3)
    assert row.split("|")[6].strip() == f"±{auc[0].lead.half_width:.3g} / {auc[0].lead.mde80:.3g}"


def test_sensitivity_missing_cell_is_named():
    df = _sens_frame()
    df = df[~((df.planner == "std_itp") & (df.density == 0.3) & (df.explorer_malfunction == 0.01))]
    with pytest.raises(MissingDataError, match=r"planner='std_itp'.*density=0.3.*explorer_malfunction=0.01"):
        sensitivity.build_sensitivity(df)


def _abl_frame(trigger_helps=True):
    rows = []
    spec = {
        "tid_full": 0.06, "tid_sweep": 0.04 if trigger_helps else 0.06, "tid_hifi": 0.03, "tid_none": 0.02,
        "sig_loss": 0.03, "sig_fixed": 0.03,
    }
    for i, v in enumerate(ablation.VARIANTS):
        rows += make_rows("ablation", trials=5, rounds=10, rate=spec[v.key], loss_rate=0.3, seed=i,
                          lethality=0.9, **dict(v.where))
    return pd.DataFrame(rows)


def test_ablation_draws_every_variant_and_reports_the_contrasts():
    fig = ablation.build_ablation(_abl_frame())
    assert len(_curves(fig.axes[0])) == len(ablation.VARIANTS)
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [v.label for v in ablation.VARIANTS]
    text = "\n".join(ablation.report_section(_abl_frame()))
    row = [l for l in text.splitlines() if l.startswith("| TID's high-fidelity trigger (with the α sweep)")][0]
    cols = row.split("|")
    assert "helps" in cols[4]
    # the resolution column: the interval's half-width and the MDE at 80 % power, both positive
    half, mde = (float(x) for x in cols[3].strip().lstrip("±").split(" / "))
    assert 0 < half < mde
    text2 = "\n".join(ablation.report_section(_abl_frame(trigger_helps=False)))
    row2 = [l for l in text2.splitlines() if l.startswith("| TID's high-fidelity trigger (with the α sweep)")][0]
    assert "helps" not in row2.split("|")[4] and "no difference larger than" in row2.split("|")[4]


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_figures_are_byte_identical_when_drawn_twice(tmp_path):
    df = fig3_frame(trials=3, rounds=8)
    fig3.draw_fig3(df, tmp_path / "a" / "fig3.png")
    fig3.draw_fig3(df, tmp_path / "b" / "fig3.png")
    fig1.draw_fig1(Snapshot.of(fake_state()), tmp_path / "a" / "fig1.png")
    fig1.draw_fig1(Snapshot.of(fake_state()), tmp_path / "b" / "fig1.png")
    for name in ("fig3.png", "fig3.pdf", "fig1.png", "fig1.pdf"):
        a, b = (tmp_path / "a" / name).read_bytes(), (tmp_path / "b" / name).read_bytes()
        assert a == b, name
    assert b"CreationDate" not in (tmp_path / "a" / "fig3.pdf").read_bytes()


def test_a_large_map_is_drawn_downsampled():
    """A million-cell map: a few images of at most MAX_PIXELS a side, no per-cell artists."""
    import matplotlib.pyplot as plt

    from bapp.figures.mission_view import MAX_PIXELS, Snapshot, block_mean

    rng = np.random.default_rng(0)
    rows, cols = 1000, 999
    sectors = np.where(np.arange(cols)[None, :] < 400, 0, 1).repeat(rows, 0)
    sectors[500, 500] = -1
    snap = Snapshot(round=1, belief=rng.random((rows, cols)), truth=rng.random((rows, cols)) < 0.3, base=(500, 500),
                    sectors=sectors, paths=[np.array([[500, 501], [501, 502]])], failed=[False], kinds=["explorer"],
                    alphas=[0.5], entropy=0.9)
    fig, ax = plt.subplots()
    draw_map(ax, snap)
    images = ax.get_images()
    assert len(images) == 3 and not ax.patches  # belief, hazard tint, sector borders
    assert all(max(im.get_array().shape[:2]) <= MAX_PIXELS for im in images)
    assert [l for l in ax.get_lines() if l.get_gid() == "path"]
    plt.close(fig)
    # block means: exact on a small example, the ragged last block averages the cells it holds
    a = np.arange(15.0).reshape(3, 5)
    np.testing.assert_allclose(block_mean(a, 3), [[(0 + 1 + 5 + 6) / 4, (2 + 3 + 7 + 8) / 4, (4 + 9) / 2],
                                                  [(10 + 11) / 2, (12 + 13) / 2, 14.0]])
