"""Ablation of BAPP's mechanisms (preset ``ablation``), drawn and reported like Fig. 3.

BAPP-TID = broad alpha sweep + entropy-triggered high-fidelity robots. A 2 x 2 factorial on
``planner=tid`` separates them: alphas = [1] (Shannon only) or the broad sweep, times
``team.hifi_pool`` = 0 (no high-fidelity robot) or 20. BAPP-SIG's alpha schedule:
``planner.alpha_schedule`` = loss (alpha-hat follows the losses, the paper) or fixed.
"""

from __future__ import annotations

from dataclasses import dataclass


from bapp.figures import style
from bapp.figures.data import cell_config, curve_matrix, per_trial, require_columns, select_cell
from bapp.figures.stats import paired_difference, t_interval
from bapp.figures.registry import Context, register_figure
from bapp.figures.report import resolution, undecided

WHAT = "ablation"
BROAD = "0.25,0.5,0.75,1,1.5,2,3"


@dataclass(frozen=True)
class Variant:
    key: str
    label: str
    where: tuple  # (column, value) pairs selecting the cell
    color: str
    linestyle: str = "-"


VARIANTS = (
    Variant("tid_full", "TID: α sweep + hifi pool (full)", (("planner", "tid"), ("alphas", BROAD), ("hifi_pool", 20)),
            style.planner_color("tid")),
    Variant("tid_sweep", "TID: α sweep only (hifi pool 0)", (("planner", "tid"), ("alphas", BROAD), ("hifi_pool", 0)),
            style.planner_color("tid"), "--"),
    Variant("tid_hifi", "TID: hifi pool only (α = 1)", (("planner", "tid"), ("alphas", "1"), ("hifi_pool", 20)),
            "#9467bd", "-"),
    Variant("tid_none", "TID: neither (α = 1, pool 0)", (("planner", "tid"), ("alphas", "1"), ("hifi_pool", 0)),
            "#9467bd", "--"),
    Variant("sig_loss", "SIG: loss-driven α̂ (paper)", (("planner", "sig"), ("alpha_schedule", "loss")),
            style.planner_color("sig")),
    Variant("sig_fixed", "SIG: fixed α̂ = α_min", (("planner", "sig"), ("alpha_schedule", "fixed")),
            style.planner_color("sig"), "--"),
)

#: (variant A, variant B, mechanism): A has the mechanism, B lacks it
CONTRASTS = (
    ("tid_full", "tid_sweep", "TID's high-fidelity trigger (with the α sweep)"),
    ("tid_hifi", "tid_none", "TID's high-fidelity trigger (without the α sweep)"),
    ("tid_full", "tid_hifi", "TID's α sweep (with the trigger)"),
    ("tid_sweep", "tid_none", "TID's α sweep (without the trigger)"),
    ("sig_loss", "sig_fixed", "SIG's loss-driven α schedule"),
)


def _cells(df, experiment, lethality):
    cells = {}
    for v in VARIANTS:
        require_columns(df, [c for c, _ in v.where], WHAT)
        cells[v.key] = select_cell(df, f"{WHAT} ({v.label})", experiment=experiment, lethality=lethality, **dict(v.where))
    return cells


def build_ablation(df, *, experiment: str = "ablation", lethality: float = 0.9):
    cells = _cells(df, experiment, lethality)
    fig, axes = style.new_figure(1, 2, (9.6, 4.4))
    for v in VARIANTS:
        x, m, _ = curve_matrix(cells[v.key], "entropy", WHAT, 1.0)
        style.band(axes[0, 0], x, m, color=v.color, label=v.label, linestyle=v.linestyle)
        x, m, _ = curve_matrix(cells[v.key], "robots_lost", WHAT, 0.0)
        style.band(axes[0, 1], x, m, color=v.color, label=v.label, linestyle=v.linestyle)
    axes[0, 0].set_title(f"(a) entropy reduction, $\\lambda$ = {lethality:g}")
    axes[0, 0].set_ylabel("normalised map entropy")
    axes[0, 1].set_title(f"(b) cumulative robots lost, $\\lambda$ = {lethality:g}")
    axes[0, 1].set_ylabel("robots lost")
    for ax in axes[0]:
        ax.set_xlabel("deployment")
        ax.set_ylim(bottom=0)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return fig


def draw_ablation(df, out_path, **kw):
    fig = build_ablation(df, **kw)
    style.save(fig, out_path)
    return fig


def report_section(df, *, experiment: str = "ablation", lethality: float = 0.9) -> list[str]:
    cells = _cells(df, experiment, lethality)
    summ = {k: per_trial(c, WHAT).set_index("trial") for k, c in cells.items()}
    lines = ["", f"## Ablation (λ = {lethality:g})", ""]
    lines += ["| variant | final entropy | entropy AUC | robots lost |", "|---|---|---|---|"]
    for v in VARIANTS:
        s = summ[v.key]
        lines.append(
            f"| {v.label} | {t_interval(s['final_entropy']).fmt()} | {t_interval(s['auc_entropy']).fmt()} "
            f"| {t_interval(s['robots_lost']).fmt()} |"
        )
    lines += [
        "",
        "Effect of each mechanism = paired difference (without − with) per trial, 95 % bootstrap CI; "
        "positive = the mechanism lowers the metric (helps).",
        "",
        "Resolution: the half-width of that interval / the minimal detectable effect at 80 % power "
        "(as in the claims above); a mechanism with no detectable effect has none larger than the "
        "end of its interval farthest from 0.",
        "",
        "| mechanism | entropy AUC: without − with | resolution | verdict | robots lost: without − with | resolution | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    word = {1: "helps", -1: "hurts"}
    for a, b, name in CONTRASTS:
        row = [name]
        for metric in ("auc_entropy", "robots_lost"):
            d = paired_difference(summ[b][metric].to_dict(), summ[a][metric].to_dict())
            row += [d.fmt(), resolution(d), word.get(d.excludes_zero) or f"no detectable effect: {undecided(d)}"]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "![ablation.png](ablation.png)", ""]
    lines += ["| variant | config_hash | trials |", "|---|---|---|"]
    for v in VARIANTS:
        c = cell_config(cells[v.key], ())
        lines.append(f"| {v.label} | `{c['config_hash']}` | {c['trials']} |")
    return lines


@register_figure("ablation", presets=("ablation_tid", "ablation_sig"), columns=("hifi_pool", "alpha_schedule", "alphas"),
                 section=lambda result, ctx: report_section(ctx.df))
def _figure(ctx: Context):
    return draw_ablation(ctx.df, ctx.out / "ablation.png")
