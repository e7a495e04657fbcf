"""What the mean-field belief loses (docs/model.md §11-12, preset ``meanfield``).

Std-ITP and BAPP-TID fly the Fig. 3 setting twice: planning on the mean-field belief of
docs/model.md §2 (``belief.model=mean_field``) and on the marginals of the exact joint posterior
(``belief.model=joint``). Both kinds of mission track the other belief beside theirs
(``belief.track_joint``), so every row carries both beliefs of one trajectory.

The figure, one row per lethality: (a) normalised entropy per deployment, (b) log loss against
the true map, (c) ``mf_gap`` = mean |B_mean_field - B_joint| with the Monte Carlo standard error
of the joint marginals (``joint_stderr``) as its noise floor, (d) cumulative robots lost.
Solid: a mean-field mission's own belief; dotted: the joint posterior tracked on that same
trajectory; dashed: a mission planned on the joint.

The report section answers three questions, always paired per trial (same trial = same map):
(1) on the same trajectory, does the mean-field belief score worse against the truth (log loss,
Brier) than the exact posterior; (2) does planning on the joint lower entropy or losses; (3) how
large does the gap grow over the deployments, next to the noise floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from bapp.figures import report, report_md, style
from bapp.figures.data import MissingDataError, cell_config, curve_matrix, require_columns, select_cell
from bapp.figures.registry import Context, register_figure
from bapp.figures.stats import paired_difference, t_interval

WHAT = "meanfield figure"
EXPERIMENT = "meanfield"
PLANNERS = ("std_itp", "tid")
LETHALITIES = (0.7, 0.9)
MODELS = ("mean_field", "joint")
TRACKED = ("entropy", "entropy_joint", "logloss", "logloss_joint", "brier", "brier_joint", "mf_gap",
           "joint_stderr", "robots_lost")
LINE = {"own": "-", "tracked": ":", "joint": "--"}

#: per-trial summaries of the second question, measured on the exact posterior in both kinds of
#: mission (the joint is the reference belief: it is what the outcomes imply)
EXACT_ENTROPY_AUC = "entropy AUC of the exact posterior"
EXACT_ENTROPY_FINAL = "final entropy of the exact posterior"
LOST = "robots lost"


@dataclass
class Meanfield:
    """What the figure was drawn from: per-trial summaries and mean curves of every cell."""

    planners: tuple
    lethalities: tuple
    trials: dict = field(default_factory=dict)  # (planner, lam, model) -> per-trial frame
    curves: dict = field(default_factory=dict)  # (planner, lam, model, column) -> (x, M)
    configs: list = field(default_factory=list)


def trial_summary(cell: pd.DataFrame) -> pd.DataFrame:
    """One row per trial: the last round's value of every tracked column (``final_<c>``), the
    largest ``mf_gap`` over the rounds (``max_mf_gap``) and the entropy AUCs (mean normalised
    entropy over rounds 0..R, the initial 1.0 included) of the mission's belief and of the joint."""
    require_columns(cell, ["trial", "round", *TRACKED], WHAT)
    per = cell.groupby(["trial", "round"], sort=True)[list(TRACKED)].first().reset_index()
    g = per.groupby("trial", sort=True)
    out = g[list(TRACKED)].last().add_prefix("final_")
    out["max_mf_gap"] = g["mf_gap"].max()
    n = g["round"].count()
    out["auc_entropy"] = (1.0 + g["entropy"].sum()) / (n + 1)
    out["auc_entropy_joint"] = (1.0 + g["entropy_joint"].sum()) / (n + 1)
    return out


def collect(df, planners=None, lethalities=LETHALITIES) -> Meanfield:
    require_columns(df, ["experiment", "planner", "lethality", "belief_model"], WHAT)
    sub = df[df["experiment"] == EXPERIMENT]
    if sub.empty:
        raise MissingDataError(f"{WHAT}: no rows of experiment={EXPERIMENT!r}")
    planners = tuple(p for p in PLANNERS if p in set(sub["planner"])) if planners is None else tuple(planners)
    out = Meanfield(planners, tuple(lethalities))
    for p in planners:
        for lam in lethalities:
            for m in MODELS:
                cell = select_cell(sub, WHAT, experiment=EXPERIMENT, planner=p, lethality=lam, belief_model=m)
                out.trials[p, lam, m] = trial_summary(cell)
                for c in TRACKED:
                    start = {"entropy": 1.0, "entropy_joint": 1.0, "robots_lost": 0.0, "mf_gap": 0.0,
                             "joint_stderr": 0.0}.get(c)
                    x, mat, _ = curve_matrix(cell, c, WHAT, start=start)
                    out.curves[p, lam, m, c] = (x, mat)
                out.configs.append({**cell_config(cell, report.CONFIG_KEYS),
                                    "rounds": int(cell["round"].max())})
    return out


# ---------------------------------------------------------------------- the figure
PANELS = (("entropy", "normalised map entropy"), ("logloss", "log loss vs the true map (nats/cell)"),
          ("mf_gap", "mean |B_mf − B_joint|"), ("robots_lost", "robots lost"))


def build_meanfield(data: Meanfield):
    lams = data.lethalities
    fig, axes = style.new_figure(len(lams), len(PANELS), (4.0 * len(PANELS), 3.3 * len(lams)), sharex=True)
    for i, lam in enumerate(lams):
        for k, (column, ylabel) in enumerate(PANELS):
            ax = axes[i, k]
            for p in data.planners:
                color, name = style.planner_color(p), style.planner_label(p)
                mf = data.curves[p, lam, "mean_field", column]
                jm = data.curves[p, lam, "joint", column]
                style.band(ax, *mf, color=color, label=f"{name}, mean-field mission", linestyle=LINE["own"])
                if column in ("entropy", "logloss"):
                    x, m = data.curves[p, lam, "mean_field", f"{column}_joint"]
                    style.band(ax, x, m, color=color, label=f"{name}, joint tracked on it", linestyle=LINE["tracked"])
                style.band(ax, *jm, color=color, label=f"{name}, joint mission", linestyle=LINE["joint"])
                if column == "mf_gap":
                    for model, (x, m) in ((mo, data.curves[p, lam, mo, "joint_stderr"]) for mo in MODELS):
                        ax.plot(x, np.nanmean(m, axis=0), color=color, linewidth=0.8, alpha=0.6,
                                linestyle=LINE["own" if model == "mean_field" else "joint"], marker=".",
                                markersize=2, label=f"{name}, joint_stderr (noise floor)" if model == "joint" else None)
            ax.set_title(f"({'abcd'[k]}) {column}, $\\lambda$ = {lam:g}")
            ax.set_ylabel(ylabel)
            if column != "logloss":
                ax.set_ylim(bottom=0)
            if i == len(lams) - 1:
                ax.set_xlabel("deployment")
            if i == 0 and k in (1, 2):
                ax.legend(loc="best", fontsize=6)
    fig.tight_layout()
    return fig


def draw_meanfield(df, out_path, **kw) -> Meanfield:
    data = collect(df, **kw)
    fig = build_meanfield(data)
    style.save(fig, out_path)
    return data


# ---------------------------------------------------------------------- the report section
def _row(planner, lam, label, metric, d, sign_words) -> list[str]:
    s = d.excludes_zero
    return [style.planner_label(planner), f"{lam:g}", label, metric, d.fmt(), report.resolution(d),
            sign_words[s] if s else report.undecided(d)]


HEADER = ["planner", "λ", "paired difference (per trial)", "metric", "mean [95 % bootstrap CI]",
          "resolution: CI half-width / MDE₈₀", "outcome"]


def overconfidence(data: Meanfield) -> tuple[list[list[str]], list[int]]:
    """Question 1: mean-field minus joint on the same trajectory, in the mean-field missions.

    A positive log-loss or Brier difference is a +1 sign (the mean-field belief is worse
    against the truth); the entropy difference is context (negative = the mean-field belief
    claims more certainty) and gets no sign."""
    rows, signs = [], []
    for p in data.planners:
        for lam in data.lethalities:
            t = data.trials[p, lam, "mean_field"]
            for col, scored in (("logloss", True), ("brier", True), ("entropy", False)):
                d = paired_difference(t[f"final_{col}"].to_dict(), t[f"final_{col}_joint"].to_dict())
                words = {1: "mean-field higher", -1: "mean-field lower"}
                rows.append(_row(p, lam, "mean-field − joint", f"final {col}", d, words))
                if scored:
                    signs.append(d.excludes_zero)
    return rows, signs


def exact_summary(t: pd.DataFrame, model: str) -> pd.DataFrame:
    """Per-trial metrics of the second question on the exact posterior of either kind of mission."""
    own = model == "joint"  # a joint mission's own belief is the exact posterior
    return pd.DataFrame({
        EXACT_ENTROPY_AUC: t["auc_entropy"] if own else t["auc_entropy_joint"],
        EXACT_ENTROPY_FINAL: t["final_entropy"] if own else t["final_entropy_joint"],
        LOST: t["final_robots_lost"],
    })


def joint_planning(data: Meanfield) -> tuple[list[list[str]], list[int]]:
    """Question 2: joint missions against mean-field missions, paired by trial (lower = better).

    One sign per (planner, λ): +1 when planning on the joint is significantly better on at
    least one metric and worse on none, -1 the reverse, 0 otherwise (the rule of ``beats``)."""
    rows, signs = [], []
    metrics = (EXACT_ENTROPY_AUC, EXACT_ENTROPY_FINAL, LOST)
    for p in data.planners:
        for lam in data.lethalities:
            summ = {m: exact_summary(data.trials[p, lam, m], m) for m in MODELS}
            s, _ = report.beats(summ, "joint", "mean_field", metrics)
            signs.append(s)
            for metric in metrics:
                d = paired_difference(summ["mean_field"][metric].to_dict(), summ["joint"][metric].to_dict())
                rows.append(_row(p, lam, "mean-field mission − joint mission", metric, d,
                                 {1: "joint planning lower", -1: "joint planning higher"}))
    return rows, signs


def gap_growth(data: Meanfield) -> tuple[list[list[str]], list[int]]:
    """Question 3: ``mf_gap`` over the deployments, next to the noise floor ``joint_stderr``.

    Sign +1 when the t interval of the per-trial final gap lies above the mean final
    ``joint_stderr`` (a gap the Monte Carlo error cannot explain), -1 when it lies below it,
    0 when it straddles it."""
    rows, signs = [], []
    for p in data.planners:
        for lam in data.lethalities:
            for m in MODELS:
                t = data.trials[p, lam, m]
                x, mat = data.curves[p, lam, m, "mf_gap"]
                mean = np.nanmean(mat, axis=0)
                j = int(np.nanargmax(mean))
                final, peak = t_interval(t["final_mf_gap"]), t_interval(t["max_mf_gap"])
                floor = float(t["final_joint_stderr"].mean())
                if final.n < 2 or not math.isfinite(final.low):
                    s = 0
                else:
                    s = 1 if final.low > floor else (-1 if final.high < floor else 0)
                signs.append(s)
                rows.append([style.planner_label(p), f"{lam:g}", m.replace("_", "-"),
                             f"{mean[j]:.3g} (deployment {x[j]:g})", final.fmt(3), peak.fmt(3), f"{floor:.2g}",
                             {1: "above the floor", -1: "below the floor", 0: "not distinguishable"}[s]])
    return rows, signs


def report_section(data: Meanfield) -> list[str]:
    lines = ["", "## What the mean-field belief loses", "",
             "Preset `meanfield` (the Fig. 3 world): Std-ITP and BAPP-TID planned on the mean-field belief "
             "(docs/model.md §2) and on the marginals of the exact joint posterior (docs/model.md §11); every mission also "
             "tracks the other belief on its own trajectory. Differences are paired per trial (same trial = "
             "same hazard map), with 95 % percentile-bootstrap intervals and the report's rule: a question's "
             "answer is **yes** when every comparison behind it is significantly in its direction, **no** "
             "when any is significantly against it, **inconclusive** otherwise. \"Final\" = after the last "
             "deployment of the trial.", ""]
    word = {report.HOLDS: "yes", report.FAILS: "no", report.INCONCLUSIVE: "inconclusive"}

    rows, signs = overconfidence(data)
    lines += [f"### 1. Is the mean-field belief over-confident: worse log loss and Brier than the joint on the "
              f"same trajectory? "
              f"**{word[report.combine(signs)]}**", "",
              "Mean-field missions; their own belief against the joint posterior computed from the same "
              "outcomes. Yes if the final log loss and Brier score of the mean-field belief are significantly "
              "higher in every (planner, λ); the entropy row tells the direction (negative = the mean-field "
              "belief claims more certainty than the outcomes warrant, i.e. over-confident).", ""]
    lines += report._table(rows, HEADER) + [""]

    rows, signs = joint_planning(data)
    floors = [float(t["final_joint_stderr"].mean()) for t in data.trials.values()]
    lines += [f"### 2. Does planning on the joint reduce entropy or losses? **{word[report.combine(signs)]}**", "",
              "Joint missions against mean-field missions of the same trials, both measured on the exact "
              "posterior (the entropy of what the outcomes imply, whichever belief planned). Per (planner, λ) "
              "the joint planner is better when significantly lower on at least one metric and higher on "
              "none (the rule of claim 3); yes if it is better in every (planner, λ). For scale: the Monte "
              "Carlo standard error of the joint marginals (mean final `joint_stderr`, per cell of the map) "
              f"is {min(floors):.2g}–{max(floors):.2g} in these cells.", ""]
    lines += report._table(rows, HEADER) + [""]

    rows, signs = gap_growth(data)
    lines += [f"### 3. How large does the gap grow? Above the Monte Carlo noise floor: "
              f"**{word[report.combine(signs)]}**", "",
              "`mf_gap` = mean over the map of |B_mean_field − B_joint| (probability units, untouched cells "
              "count 0). Peak of the mean-over-trials curve, per-trial final and per-trial maximum (95 % t "
              "intervals), and the noise floor: the mean final `joint_stderr` (Monte Carlo standard error of "
              "the joint marginals, 0 where every component is enumerated). A gap is above the floor when "
              "its final interval lies above it.", ""]
    lines += report._table(rows, ["planner", "λ", "mission planned on", "peak of the mean curve",
                                  "final [95 % t CI]", "per-trial max [95 % t CI]", "noise floor",
                                  "final gap"]) + [""]
    lines += ["![meanfield.png](meanfield.png)", ""] + report_md._configs_md(data.configs)
    return lines


@register_figure("meanfield", presets=("meanfield",), columns=("belief_model",),
                 section=lambda result, ctx: report_section(result))
def _figure(ctx: Context):
    return draw_meanfield(ctx.df, ctx.out / "meanfield.png")
