"""The claims atlas: where each of the paper's claims holds (presets ``atlas``, ``atlas_fig5a``,
``atlas_fig5b``).

The atlas repeats the Fig. 3 comparison over the readings the paper leaves open (failure model,
explorer gamma, hazard density, prior, at both lambda) and the Fig. 5 team experiments over
failure model x gamma. Every cell gets the verdict of the report's own claim function
(:mod:`bapp.figures.report`), called on that cell's rows alone, so the atlas and REPORT.md
apply one rule (docs/model.md §13). Across cells the decided verdicts are adjusted by e-BH
(:func:`adjust`, q = 0.05); the figure shows the adjusted verdicts. Next to the verdict each
cell shows its **resolution**: the largest half-width of the 95 % paired intervals behind the
claim (in the claim's metric), so a cell that is undecided because 25 trials cannot see a
difference of that size reads as such; ``bapp-decide experiment=atlas`` runs more trials.

The atlas is not drawn by a plain ``bapp-figures`` (its presets take about half an hour on two
cores); ``make atlas`` runs them and draws it (``bapp-figures --only atlas``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import pandas as pd

from bapp import verdicts as engine
from bapp.figures import report, report_md, style
from bapp.figures.data import MissingDataError, per_trial, require_columns, select_cell
from bapp.figures.registry import Context, register_figure
from bapp.figures.stats import paired_difference
from bapp.verdicts.stats import t_interval

WHAT = "claims atlas"
PRESETS = ("atlas", "atlas_fig5a", "atlas_fig5b")
#: the settings a fig3 atlas cell is one value of, in the order they are listed
FIG3_AXES = ("failure_model", "explorer_malfunction", "density", "prior", "lethality")
#: the settings of a team atlas cell
TEAM_AXES = ("failure_model", "explorer_malfunction")
#: claim key -> (report claim function, the comparisons' metric for the resolution, unit)
FIG3_CLAIMS = {
    "tid_fastest": (report.claim_tid_fastest, "auc_entropy", "entropy AUC"),
    "sig_safest": (report.claim_sig_safest, "robots_lost", "robots lost"),
    "bapp_beats_baselines": (report.claim_bapp_beats_baselines, "auc_entropy", "entropy AUC"),
}
TEAM_CLAIMS = {
    "scaling": (report.claim_scaling, "rounds_to_half", "rounds to 50 %"),
    "budget": (report.claim_budget, "auc_entropy", "entropy AUC"),
}
#: the titles of the team claims at the atlas's sizes (report.TITLES fills them from the data)
TEAM_TITLES = {"scaling": "15 robots reach 50 % entropy about 68 % sooner than 3",
               "budget": "15 x 7 is best under the fixed energy budget n·T = 105"}
VERDICT_COLORS = {report.HOLDS: "#4daf4a", report.FAILS: "#e41a1c", report.NO_DIFFERENCE: "#377eb8",
                  report.INCONCLUSIVE: "#d9d9d9", engine.MISSING: "#ffffff"}
#: the claims whose cells are adjusted together (e-BH): those the engine decides
#: from paired comparisons alone; the scaling claim's speed-up band is a bootstrap rule of its own
FDR_CLAIMS = ("tid_fastest", "sig_safest", "bapp_beats_baselines", "budget")


@dataclass
class CellVerdict:
    """One claim in one atlas cell."""

    claim: str  # key of report.TITLES
    setting: dict  # axis -> value
    verdict: str
    resolution: float  # largest half-width of the claim's paired 95 % intervals (NaN: none)
    metric: str  # what the resolution is measured in
    trials: int  # fewest paired trials behind a comparison
    hashes: list = field(default_factory=list)
    decision: object = None  # the engine's Decision (bapp.verdicts)
    adjusted: str = ""  # the verdict after e-BH across the atlas's cells ("" = not adjusted)

    @property
    def shown(self) -> str:
        """The verdict the atlas shows: the adjusted one where there is one."""
        return self.adjusted or self.verdict


def _prior_label(v) -> str:
    if isinstance(v, str):
        return v
    return f"{float(v):g}" if v is not None and not (isinstance(v, float) and math.isnan(v)) else "?"


def _comparisons(claim: str) -> list[tuple]:
    """(winner, rival) pairs behind a claim, as the report's claim functions compare them."""
    if claim == "tid_fastest":
        return [("tid", p) for p in ("random", "std_itp", "sig")]
    if claim == "sig_safest":
        return [("sig", p) for p in ("random", "std_itp", "tid")]
    if claim == "bapp_beats_baselines":
        return [(a, b) for a in report.BAPP for b in report.BASELINES]
    if claim == "scaling":
        return [(15, 3)]
    if claim == "budget":
        return [(15, n) for n in (7, 5, 3)]
    raise ValueError(f"claim={claim!r}: must be one of {', '.join(list(FIG3_CLAIMS) + list(TEAM_CLAIMS))}")


def _resolution(summ: dict, claim: str, metric: str) -> tuple[float, int]:
    """The largest half-width of the claim's paired intervals on ``metric``, and the fewest pairs."""
    widths, ns = [], []
    for a, b in _comparisons(claim):
        if a not in summ or b not in summ:
            continue
        d = paired_difference(summ[b][metric].dropna().to_dict(), summ[a][metric].dropna().to_dict())
        ns.append(d.n)
        if math.isfinite(d.half_width):
            widths.append(d.half_width)
    return (max(widths) if widths else math.nan), (min(ns) if ns else 0)


def _with_prior_label(df: pd.DataFrame) -> pd.DataFrame:
    out = df.copy()
    out["prior"] = out["prior"].map(_prior_label)
    return out


def fig3_verdicts(df: pd.DataFrame, experiment: str = "atlas", margins: Optional[dict] = None) -> list[CellVerdict]:
    """Every fig3 claim in every (failure model, gamma, density, prior, lambda) cell."""
    require_columns(df, ["experiment", *FIG3_AXES], WHAT)
    sub = df[df["experiment"] == experiment]
    if sub.empty:
        raise MissingDataError(f"{WHAT}: no rows of experiment={experiment!r}; run `make atlas`")
    sub = _with_prior_label(sub)
    out = []
    for values, cell in sub.groupby(list(FIG3_AXES), sort=True):
        setting = dict(zip(FIG3_AXES, values))
        lam = float(setting["lethality"])
        summ = {}
        for p in pd.unique(cell["planner"]):
            summ[p] = per_trial(select_cell(cell, WHAT, planner=p), WHAT).set_index("trial")
        hashes = sorted(map(str, pd.unique(cell["config_hash"])))
        for key, (fn, metric, unit) in FIG3_CLAIMS.items():
            claim = report_md.safe_claim(fn, cell, lethalities=(lam,), experiment=experiment, title=report.TITLES[key],
                                      margins=margins)
            res, n = _resolution(summ, key, metric)
            out.append(CellVerdict(key, setting, claim.verdict, res, unit, n, hashes, claim.decision))
    return out


def team_verdicts(df: pd.DataFrame, experiments=("atlas_fig5a", "atlas_fig5b"),
                  margins: Optional[dict] = None) -> list[CellVerdict]:
    """The Fig. 5a claim on ``experiments[0]`` and the Fig. 5b claim on ``experiments[1]``,
    per (failure model, gamma) cell; a missing experiment gives no cells."""
    out = []
    for key, experiment in zip(TEAM_CLAIMS, experiments):
        fn, metric, unit = TEAM_CLAIMS[key]
        sub = df[df["experiment"] == experiment] if "experiment" in df.columns else df.iloc[:0]
        if sub.empty:
            continue
        require_columns(sub, [*TEAM_AXES, "n_robots"], WHAT)
        for values, cell in sub.groupby(list(TEAM_AXES), sort=True):
            setting = dict(zip(TEAM_AXES, values))
            summ = {int(n): per_trial(g, WHAT).set_index("trial") for n, g in cell.groupby("n_robots")}
            claim = report_md.safe_claim(fn, cell, experiment=experiment, title=report.TITLES[key], margins=margins)
            res, n = _resolution(summ, key, metric)
            out.append(CellVerdict(key, setting, claim.verdict, res, unit, n,
                                   sorted(map(str, pd.unique(cell["config_hash"]))), claim.decision))
    return out


def decisive_shares(df: pd.DataFrame, experiment: str = "atlas", planners=("sig", "tid")) -> list[tuple]:
    """(setting, planner, Estimate) of the share of deployments in which the behavioral modulation
    changed the decision (the ``alpha_decisive`` column, docs/model.md §12), per fig3 atlas cell.

    The interval is the t interval over trials of each trial's share (the deployments of one
    trial share a mission, so they are not independent). Empty when the rows lack the column.
    """
    if df is None or "alpha_decisive" not in df.columns:
        return []
    sub = df[(df["experiment"] == experiment) & df["planner"].isin(planners)]
    if sub.empty:
        return []
    sub = _with_prior_label(sub)
    out = []
    for values, cell in sub.groupby([*FIG3_AXES, "planner"], sort=True):
        per = cell.groupby("trial")["alpha_decisive"].apply(lambda x: float(np.mean(x.astype(bool))))
        out.append((dict(zip(FIG3_AXES, values[:-1])), values[-1], t_interval(per.to_numpy())))
    return out


def adjust(cells: list[CellVerdict], q: float = engine.FDR_Q) -> engine.FdrResult:
    """e-BH at ``q`` across the cells of :data:`FDR_CLAIMS`, one family (sets each one's
    ``adjusted`` verdict); returns the engine's result."""
    sel = [c for c in cells if c.claim in FDR_CLAIMS and c.decision is not None]
    r = engine.ebh_verdicts([c.decision for c in sel], q)
    for c, a in zip(sel, r.verdicts):
        c.adjusted = a
    return r


def atlas_verdicts(df: pd.DataFrame, margins: Optional[dict] = None) -> list[CellVerdict]:
    if df is None or df.empty:
        raise MissingDataError(f"{WHAT}: no rows; run `make atlas`")
    margins = report_md.conf_margins() if margins is None else margins
    cells = fig3_verdicts(df, margins=margins) + team_verdicts(df, margins=margins)
    adjust(cells)
    return cells


# ---------------------------------------------------------------------- drawing
def _fmt_setting(setting: dict) -> str:
    names = {"failure_model": "", "explorer_malfunction": "γ", "density": "density", "prior": "prior",
             "lethality": "λ"}
    parts = []
    for k, v in setting.items():
        v = f"{v:g}" if isinstance(v, float) else str(v)
        parts.append(v if not names.get(k) else f"{names[k]} = {v}")
    return ", ".join(parts)


def _panel(ax, cells: list[CellVerdict], row_axes, col_axes, title):
    """Heat map of verdicts: rows = combinations of ``row_axes``, columns of ``col_axes``."""
    import matplotlib.patches as mpatches

    def key(c, axes):
        return tuple(c.setting[a] for a in axes)

    rows = sorted({key(c, row_axes) for c in cells}, key=str)
    cols = sorted({key(c, col_axes) for c in cells}, key=str)
    for c in cells:
        i, j = rows.index(key(c, row_axes)), cols.index(key(c, col_axes))
        ax.add_patch(mpatches.Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor=VERDICT_COLORS[engine.verdict_word(c.shown)],
                                        edgecolor="white", gid="cell"))
        text = "±" + (f"{c.resolution:.2g}" if math.isfinite(c.resolution) else "?")
        ax.text(j, i, text, ha="center", va="center", fontsize=6)
    ax.set_xlim(-0.5, len(cols) - 0.5)
    ax.set_ylim(len(rows) - 0.5, -0.5)

    def lab(v, axes):
        return "\n".join(_fmt_setting({a: x}) for a, x in zip(axes, v))

    ax.set_xticks(range(len(cols)), [lab(v, col_axes) for v in cols], fontsize=6)
    ax.set_yticks(range(len(rows)), [lab(v, row_axes).replace("\n", ", ") for v in rows], fontsize=7)
    ax.set_title(title, fontsize=9)
    ax.grid(False)


def build_atlas(verdicts: list[CellVerdict]):
    keys = [k for k in (*FIG3_CLAIMS, *TEAM_CLAIMS) if any(v.claim == k for v in verdicts)]
    if not keys:
        raise MissingDataError(f"{WHAT}: no cell verdicts")
    fig, axes = style.new_figure(len(keys), 1, (11.0, 3.2 * len(keys)))
    for ax, k in zip(axes[:, 0], keys):
        cells = [v for v in verdicts if v.claim == k]
        unit = cells[0].metric
        adj = "BH-adjusted verdicts" if k in FDR_CLAIMS else "unadjusted verdicts"
        title = f"{TEAM_TITLES.get(k, report.TITLES[k])} ({adj}; cell text: resolution, ± {unit})"
        if k in FIG3_CLAIMS:
            _panel(ax, cells, ("failure_model", "explorer_malfunction"), ("density", "prior", "lethality"), title)
        else:
            _panel(ax, cells, ("failure_model",), ("explorer_malfunction",), title)
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=c, label=v) for v, c in VERDICT_COLORS.items()]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return fig


def draw_atlas(df, out_path, margins: Optional[dict] = None):
    """Draw the atlas; returns (cell verdicts, alpha_decisive shares)."""
    verdicts = atlas_verdicts(df, margins)
    fig = build_atlas(verdicts)
    style.save(fig, out_path)
    return verdicts, decisive_shares(df)


# ---------------------------------------------------------------------- REPORT.md
def _decisive_lines(decisive: list[tuple]) -> list[str]:
    lines = ["", "### Does the behavioral modulation decide anything?", ""]
    if not decisive:
        return lines + ["Not measured: the atlas rows carry no `alpha_decisive` column (docs/model.md §12)."]
    lines += ["Share of SIG and TID deployments whose deployed candidate beat the α = 1 candidate "
              "(`alpha_decisive`), mean over trials of each trial's share [95 % t CI].", "",
              "| setting | planner | share decisive |", "|---|---|---|"]
    lines += [f"| {_fmt_setting(s)} | {style.planner_label(p)} | {e.fmt(3)} |" for s, p, e in decisive]
    return lines


def report_section(verdicts: list[CellVerdict], decisive: list[tuple] = (), margins: Optional[dict] = None) -> list[str]:
    """REPORT.md section "Where the claims hold": per claim, the settings where it holds; and,
    when the rows carry it, the share of deployments the modulation decided, per cell."""
    lines = [
        "",
        "## Where the claims hold (claims atlas)",
        "",
        "The atlas (`make atlas`; presets `atlas`, `atlas_fig5a`, `atlas_fig5b`: separate, labelled "
        "configurations, not the paper's setting) repeats each claim in every setting of the readings the "
        "paper leaves open. Each cell's verdict is the claim's own rule (above), applied to that cell's "
        "rows alone (docs/model.md §13: holds / does not hold / no difference larger than δ / undecided). "
        "*Resolution* is the largest half-width of the 95 % paired intervals behind the cell's verdict. "
        f"Margins δ: {report_md.margins_text(margins)}. "
        "Across cells the decided verdicts of "
        + ", ".join(f"\"{TEAM_TITLES.get(k, report.TITLES[k])}\"" for k in FDR_CLAIMS)
        + f" are adjusted together by e-BH at q = {engine.FDR_Q:g}: each cell contributes the e-values of "
        "its three statements (holds, does not hold, no difference larger than δ) to one family, "
        "each counted only when it is the cell's own verdict (0 otherwise), and a decided cell whose "
        "statement e-BH does not keep reads undecided. The figure shows the adjusted "
        "verdicts; the scaling claim's cells are unadjusted (its speed-up band is a bootstrap rule).",
    ]
    fdr = [c for c in verdicts if c.claim in FDR_CLAIMS and c.adjusted]
    if fdr:
        decided = sum(engine.is_decided(c.adjusted) for c in fdr)
        raw = sum(engine.is_decided(c.verdict) for c in fdr)
        lines += ["", f"Decided cells: {raw} of {len(fdr)} before the adjustment, {decided} after. Bound: the "
                  f"expected share of wrong verdicts among the {decided} kept is at most {engine.FDR_Q:g} "
                  f"(e-BH over {3 * len(fdr)} statements), whatever the dependence between cells (they share "
                  "seeds and comparisons)."]
    for k in (*FIG3_CLAIMS, *TEAM_CLAIMS):
        cells = [v for v in verdicts if v.claim == k]
        if not cells:
            continue
        title = TEAM_TITLES.get(k, report.TITLES[k])
        counts = {v: sum(engine.verdict_word(c.shown) == v for c in cells) for v in VERDICT_COLORS}
        res = np.array([c.resolution for c in cells if math.isfinite(c.resolution)])
        lines += ["", f"### {title}", "",
                  f"{counts[report.HOLDS]} of {len(cells)} cells hold, {counts[report.FAILS]} do not hold, "
                  f"{counts[report.NO_DIFFERENCE]} show no difference larger than δ, "
                  f"{counts[report.INCONCLUSIVE]} are undecided"
                  + (" (after e-BH across cells)" if k in FDR_CLAIMS else " (unadjusted)")
                  + "; resolution (" + cells[0].metric + ") "
                  + (f"median ±{np.median(res):.3g}, range ±{res.min():.3g} to ±{res.max():.3g}" if res.size else "n/a")
                  + f"; fewest paired trials in a comparison: {min(c.trials for c in cells)}.", ""]
        for verdict in (report.HOLDS, report.FAILS, report.NO_DIFFERENCE):
            sel = [c for c in cells if engine.verdict_word(c.shown) == verdict]
            lines.append(f"- **{verdict}**: " + ("none" if not sel else "; ".join(
                f"{_fmt_setting(c.setting)} (±{c.resolution:.2g})" for c in sel)))
        demoted = [c for c in cells if c.adjusted and c.adjusted != c.verdict]
        if demoted:
            lines.append("- decided before the adjustment, undecided after: " + "; ".join(
                f"{_fmt_setting(c.setting)} ({c.verdict})" for c in demoted))
    lines += ["", "![atlas.png](atlas.png)"]
    lines += _decisive_lines(decisive)
    hashes = sorted({h for v in verdicts for h in v.hashes})
    lines += ["", f"Configurations: {len(hashes)} config hashes."]
    return lines


@register_figure("atlas", presets=PRESETS, columns=("failure_model", "prior", "density", "explorer_malfunction"),
                 section=lambda result, ctx: report_section(*result, margins=ctx.margins), on_demand=True)
def _figure(ctx: Context):
    return draw_atlas(ctx.df, ctx.out / "atlas.png", ctx.margins)
