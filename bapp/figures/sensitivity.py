"""Sensitivity of the planner ranking to two choices the paper leaves open (preset ``sensitivity``).

The hazard density of the ground truth (unstated in the paper) and the explorers' per-step
malfunction rate gamma (the paper's 10 % makes a 15-step path fail 79 % of the time with no
hazard at all) are swept for the four Fig. 3 planners. For each (density, gamma) cell the
figure shows the planners ranked by (a) entropy AUC and (b) robots lost; the cell is coloured
by the winner and hatched when the winner is not significantly ahead of the runner-up
(paired bootstrap interval of the difference includes 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from bapp.figures import style
from bapp.figures.data import MissingDataError, cell_config, per_trial, require_columns, select_cell
from bapp.figures.stats import Estimate, paired_difference
from bapp.figures.registry import Context, register_figure
from bapp.figures.report import resolution

WHAT = "sensitivity figure"
METRICS = (("auc_entropy", "(a) entropy AUC (lower = faster)"), ("robots_lost", "(b) robots lost"))


@dataclass
class Ranking:
    density: float
    malfunction: float
    metric: str
    order: list  # planners, best first
    means: dict
    configs: list
    lead: Estimate  # paired difference runner-up - winner (the winner's lead)

    @property
    def decisive(self) -> bool:
        """The winner is significantly better than the runner-up."""
        return self.lead.excludes_zero > 0


def rankings(df, experiment: str = "sensitivity", planners=None) -> list[Ranking]:
    planners = style.planners_in(df, experiment) if planners is None else tuple(planners)
    require_columns(df, ["density", "explorer_malfunction"], WHAT)
    sub = df[df["experiment"] == experiment] if "experiment" in df.columns else df
    if sub.empty:
        raise MissingDataError(f"{WHAT}: no rows of experiment={experiment!r}")
    densities = sorted(pd.unique(sub["density"]).astype(float))
    gammas = sorted(pd.unique(sub["explorer_malfunction"]).astype(float))
    out = []
    for d in densities:
        for g in gammas:
            summ, cfgs = {}, []
            for p in planners:
                cell = select_cell(sub, WHAT, experiment=experiment, planner=p, density=d, explorer_malfunction=g)
                summ[p] = per_trial(cell, WHAT).set_index("trial")
                cfgs.append(cell_config(cell, ("planner", "lethality", "density", "explorer_malfunction")))
            for metric, _ in METRICS:
                means = {p: float(summ[p][metric].mean()) for p in planners}
                order = sorted(planners, key=lambda p: (means[p], planners.index(p)))
                diff = paired_difference(summ[order[1]][metric].to_dict(), summ[order[0]][metric].to_dict())
                out.append(Ranking(d, g, metric, order, means, cfgs, diff))
    return out


def build_sensitivity(df, experiment: str = "sensitivity"):
    ranks = rankings(df, experiment)
    densities = sorted({r.density for r in ranks})
    gammas = sorted({r.malfunction for r in ranks})
    fig, axes = style.new_figure(1, len(METRICS), (4.6 * len(METRICS), 0.9 * len(densities) + 2.2))
    for k, (metric, title) in enumerate(METRICS):
        ax = axes[0, k]
        for r in (r for r in ranks if r.metric == metric):
            i, j = densities.index(r.density), gammas.index(r.malfunction)
            ax.add_patch(
                __import__("matplotlib.patches", fromlist=["Rectangle"]).Rectangle(
                    (j - 0.5, i - 0.5), 1, 1, facecolor=style.planner_color(r.order[0]), alpha=0.45,
                    hatch=None if r.decisive else "//", edgecolor="white", gid="cell",
                )
            )
            ax.text(j, i, " > ".join(style.planner_abbrev(p) for p in r.order), ha="center", va="center", fontsize=8)
        ax.set_xlim(-0.5, len(gammas) - 0.5)
        ax.set_ylim(-0.5, len(densities) - 0.5)
        ax.set_xticks(range(len(gammas)), [f"{g:g}" for g in gammas])
        ax.set_yticks(range(len(densities)), [f"{d:g}" for d in densities])
        ax.set_xlabel("explorer malfunction $\\gamma$ per step")
        ax.set_ylabel("hazard density")
        ax.set_title(title)
        ax.grid(False)
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=style.planner_color(p), alpha=0.45, label=f"{style.planner_abbrev(p)} = {style.planner_label(p)} best")
               for p in _ranked(ranks)]
    handles.append(Patch(facecolor="white", hatch="//", edgecolor="k", label="winner not significant"))
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    return fig, ranks


def draw_sensitivity(df, out_path, **kw):
    fig, ranks = build_sensitivity(df, **kw)
    style.save(fig, out_path)
    return fig, ranks


def _ranked(ranks: list[Ranking]) -> list[str]:
    """The planners of the rankings, in the registry's order."""
    return list(style.ordered(p for r in ranks for p in r.order))


def report_section(ranks: list[Ranking]) -> list[str]:
    """Markdown for REPORT.md: the ranking per cell and where it changes."""
    planners = _ranked(ranks)
    lines = ["", "## Sensitivity: hazard density x explorer malfunction", ""]
    lines.append(
        "Planners ranked by the mean over trials (best first; "
        + ", ".join(f"{style.planner_abbrev(p)} {style.planner_label(p)}" for p in planners)
        + "); '(n.s.)' = the winner is not significantly ahead of the runner-up "
        "(paired bootstrap 95 % CI of the difference includes 0). *Lead*: runner-up − winner per "
        "trial, mean [95 % CI]; *resolution*: that interval's half-width / the minimal detectable "
        "effect at 80 % power, so an '(n.s.)' cell had no lead larger than the end of its interval."
    )
    for metric, title in METRICS:
        sub = [r for r in ranks if r.metric == metric]
        winners = {r.order[0] for r in sub if r.decisive}
        lines += ["", f"**{title}**", "", "| density | γ | ranking | means | lead of the winner | resolution |",
                  "|---|---|---|---|---|---|"]
        for r in sub:
            rk = " > ".join(style.planner_abbrev(p) for p in r.order) + ("" if r.decisive else " (n.s.)")
            means = ", ".join(f"{style.planner_abbrev(p)} {r.means[p]:.3g}" for p in r.order)
            lines.append(f"| {r.density:g} | {r.malfunction:g} | {rk} | {means} | {r.lead.fmt(3)} | {resolution(r.lead)} |")
        if len({r.order[0] for r in sub}) == 1:
            lines.append(f"\nThe winner is the same ({style.planner_label(sub[0].order[0])}) in every cell.")
        else:
            lines.append(
                "\nThe winner changes across the grid: "
                + ", ".join(
                    f"{style.planner_label(p)} in {sum(r.order[0] == p for r in sub)} cell(s)"
                    for p in planners if any(r.order[0] == p for r in sub)
                )
                + f"; significant winners: {', '.join(sorted(style.planner_label(w) for w in winners)) or 'none'}."
            )
    lines += ["", "![sensitivity.png](sensitivity.png)"]
    hashes = sorted({c["config_hash"] for r in ranks for c in r.configs})
    lines += ["", f"Configurations: {len(hashes)} config hashes: " + ", ".join(f"`{h}`" for h in hashes)]
    return lines


@register_figure("sensitivity", presets=("sensitivity",), columns=("density", "explorer_malfunction"),
                 section=lambda result, ctx: report_section(result[1]))
def _figure(ctx: Context):
    return draw_sensitivity(ctx.df, ctx.out / "sensitivity.png")
