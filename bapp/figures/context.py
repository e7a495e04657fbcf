"""The report's sections that explain its verdicts, beside the claims themselves.

- :func:`failure_context`: how often robots fail, and why (malfunction or hazard), per
  configuration: the reason most deployments of the paper's setting teach little;
- :func:`modulation_context`: how often the behavioral modulation changed a decision
  (``alpha_decisive``), per configuration;
- :func:`changes_section`: each claim's verdict beside the one model version 1 gave, and the
  two readings that model version 2 fixed, measured.

They read the rows and the claims of :mod:`bapp.figures.report`; nothing there reads them.
"""

from __future__ import annotations

import math
from typing import Optional

import pandas as pd

from bapp.figures import style
from bapp.figures.report import FAILS, HOLDS, INCONCLUSIVE, Claim, _table
from bapp.figures.report_md import _fmt_value
from bapp.figures.stats import BOOTSTRAP_RESAMPLES

#: experiments whose cells vary gamma (and the failure model): one line per experiment would pool them
VARIED_GAMMA = ("sensitivity", "atlas", "atlas_fig5a", "atlas_fig5b")
#: experiments whose alpha_decisive shares are reported in their own section (the atlas, per cell)
OWN_DECISIVE_SECTION = ("atlas", "atlas_fig5a", "atlas_fig5b")


def failure_context(df: pd.DataFrame) -> list[str]:
    """How often deployments fail, measured, next to the hazard-free rate 1 - (1 - γ)^T.

    Context for every verdict: a failed robot returns one bit spread over its whole path, so
    when nearly every robot fails the map learns little whatever the planner.
    """
    need = {"experiment", "planner", "failed", "malfunction", "path_len", "kind"}
    if df is None or df.empty or not need <= set(df.columns):
        return []
    lines = [
        "",
        "## Context: how often robots fail",
        "",
        "Share of deployments that failed (explorers and high-fidelity robots together), and the "
        "probability that an explorer fails on a hazard-free path of the same length, "
        "1 − (1 − γ)^T with the mean path length deployed (all lethalities of an experiment together; "
        "the sensitivity experiment and the atlas, which vary γ, are left out).",
        "",
        "| experiment | planner | deployments | failed | hifi deployments | hazard-free failure of an explorer path |",
        "|---|---|---|---|---|---|",
    ]
    df = df[~df["experiment"].isin(VARIED_GAMMA)]  # their cells vary gamma on purpose: see their own sections
    for (exp, planner), g in df.groupby(["experiment", "planner"], sort=True):
        ex = g[g["kind"] == "explorer"]
        gamma = float(ex["malfunction"].mean()) if len(ex) else math.nan
        T = float(ex["path_len"].mean()) if len(ex) else math.nan
        free = 1 - (1 - gamma) ** T if math.isfinite(gamma) else math.nan
        lines.append(
            f"| {exp} | {style.planner_label(planner)} | {len(g)} | {g['failed'].mean():.1%} "
            f"| {(g['kind'] == 'hifi').mean():.1%} | {free:.1%} (γ = {gamma:.3g}, T = {T:.3g}) |"
        )
    return lines


#: the columns that tell the settings of the alpha_decisive table apart, where the rows carry them
SETTING_KEYS = ("experiment", "planner", "lethality", "n_robots", "path_length", "density", "explorer_malfunction",
                "alpha_schedule", "alphas", "hifi_pool", "belief_model")


def modulation_context(df: pd.DataFrame) -> list[str]:
    """Does behavioural entropy change a decision: the share of sweep-planner deployments whose
    ``alpha_decisive`` is true (docs/model.md §12), per configuration, with a trial-cluster bootstrap CI."""
    from bapp.figures.stats import cluster_share

    if df is None or df.empty or "alpha_decisive" not in df.columns:
        return []
    own = df["experiment"].isin(OWN_DECISIVE_SECTION) if "experiment" in df.columns else False
    sub = df[df["alpha_decisive"].notna() & ~own]
    if sub.empty:
        return []
    keys = [k for k in SETTING_KEYS if k in sub.columns and sub[k].notna().any()]
    varying = [k for k in keys if k in ("experiment", "planner") or sub[k].astype(str).nunique() > 1]
    lines = [
        "",
        "## Does the behavioural modulation change a decision?",
        "",
        "Share of BAPP-SIG and BAPP-TID deployments in which the deployed candidate's selection score "
        "beats the α = 1 (Shannon) candidate's beyond the tie tolerance of the selection "
        "(`alpha_decisive`, docs/model.md §12): in the others the planner would have deployed a path as good "
        "with plain Shannon planning. 95 % interval: percentile bootstrap over trials "
        f"({BOOTSTRAP_RESAMPLES} resamples; a trial's deployments are resampled together, since they "
        "share a map and a belief).",
        "",
    ]
    rows = []
    for h, g in sub.groupby("config_hash", sort=False):
        per = g.groupby("trial")["alpha_decisive"].agg(["sum", "count"])
        e = cluster_share(per["sum"].astype(float), per["count"].astype(float))
        rows.append(([_fmt_value(_plain(g[k].iloc[0])) for k in varying],
                     [f"{int(per['count'].sum())}", f"{e.n}", e.fmt(3, pct=True)]))
    rows.sort(key=lambda r: r[0])
    lines += _table([a + b for a, b in rows], varying + ["deployments", "trials", "decisive share [95 % CI]"])
    return lines


def _plain(v):
    return v.item() if hasattr(v, "item") else v


#: The verdicts of model version 1, before the issue-13 fixes (a random walk that stopped when it
#: was trapped, a relocation score over the non-empty sectors only), as its ``make figures``
#: reported them at 25 trials (commit 82f36ed). A historical record: those rows are refused by
#: today's code (their model version differs), so only their verdicts are kept here.
PREVIOUS_MODEL = {"model_version": 1, "commit": "82f36ed", "verdicts": {
    "tid_fastest": INCONCLUSIVE, "sig_safest": FAILS, "bapp_beats_baselines": INCONCLUSIVE,
    "theory": HOLDS, "scaling": INCONCLUSIVE, "budget": HOLDS},
    # the scale they were measured at: trials per configuration, rounds per experiment
    "trials": 25, "rounds": {"fig3": 100, "fig5a": 40, "fig5b": 40}}
#: what each model version changed, in the words of the report's "What changed" section
MODEL_CHANGES = {
    2: "Model version 2 fixed two readings (docs/model.md §6, §7): the random walk now deploys T steps "
       "whenever its region allows (it restarts when trapped), and a relocating base scores every "
       "sector, an empty one counting 0 (`team.relocation_score=all_sectors`; `nonempty` is the old "
       "reading). Only the random walk's rows and the relocating teams' (fig5b) rows change; Std-ITP's, "
       "SIG's and TID's fig3 and fig5a missions make the same decisions as before "
       "(`benchmarks/same_decisions.py`).",
    3: "Model version 3 changed no mean-field decision: survival factors and the behavioral entropy "
       "are computed without cancellation at the numerical edges (every path and outcome of "
       "`benchmarks/same_decisions.py` as before, the entropy of 2 deployments in 12,757 one rounding "
       "step away), and the joint belief folds returns into the prior and samples with several Gibbs "
       "chains, diagnosed by split R-hat (columns `joint_rhat`, `joint_converged`): the rows of "
       "`belief.model=joint` and the `*_joint` columns change (docs/model.md).",
}
#: what model version 1 measured of the two readings the fixes replaced
PREVIOUS_READINGS = {"short_walks": 0.05, "base_on_edge_n15": 0.22}


def _share(mask: pd.Series) -> str:
    return f"{mask.mean():.1%} of {mask.size}" if mask.size else "n/a (no rows)"


def _other_scale(claim: Claim) -> str:
    """Why a claim's data are not at the scale model 1's verdicts were measured at ('' if they are)."""
    want_trials, want_rounds = PREVIOUS_MODEL["trials"], PREVIOUS_MODEL["rounds"]
    for cfg in claim.configs:
        exp = cfg.get("experiment")
        if exp in want_rounds and cfg.get("trials") != want_trials:
            return f"{cfg.get('trials')} trials, model 1 had {want_trials}"
        if exp in want_rounds and cfg.get("rounds") != want_rounds[exp]:
            return f"{cfg.get('rounds')} rounds of {exp}, model 1 had {want_rounds[exp]}"
    return ""


def changes_section(claims: list[Claim], df: Optional[pd.DataFrame]) -> list[str]:
    """What the model-version change did: each claim's verdict before and now, and the two
    readings the fixes replaced, measured on today's rows."""
    from bapp import MODEL_VERSION

    prev = PREVIOUS_MODEL["verdicts"]
    rows = []
    for c in claims:
        before = prev.get(c.key, "not run")
        scale = _other_scale(c)
        if not c.measured:
            rows.append([c.title, before, "not measured (data missing)", "n/a"])
        elif scale:
            rows.append([c.title, before, c.verdict, f"n/a (not comparable: {scale})"])
        else:
            rows.append([c.title, before, c.verdict,
                         "n/a (new)" if before == "not run" else "no" if before == c.verdict else "**yes**"])
    moved = [r for r in rows if r[3] == "**yes**"]
    lines = ["", f"## What changed since model version {PREVIOUS_MODEL['model_version']}", "",
             " ".join(MODEL_CHANGES[v] for v in sorted(MODEL_CHANGES)
                      if PREVIOUS_MODEL["model_version"] < v <= MODEL_VERSION)
             + " The verdicts of version "
             f"{PREVIOUS_MODEL['model_version']} are those its `make figures` reported at 25 trials, given by "
             "the sign rule of that time (each comparison on its own at 95 %, no adjustment); its "
             "\"inconclusive\" reads \"undecided\" here. Today's verdicts follow docs/model.md §13, so a "
             "change in this table may come from the rule as well as from the model.", ""]
    lines += _table(rows, ["claim", f"model {PREVIOUS_MODEL['model_version']}", f"model {MODEL_VERSION} (this report)",
                           "changed"])
    lines += ["", "No verdict changed." if not moved else f"{len(moved)} verdict(s) changed.", ""]
    if df is not None and {"experiment", "planner", "path_len", "path_length"} <= set(df.columns):
        walks = df[(df["experiment"] == "fig3") & (df["planner"] == "random")]
        lines.append(f"- random-walk deployments shorter than T in fig3: {_share(walks['path_len'] < walks['path_length'])} "
                     f"(model {PREVIOUS_MODEL['model_version']}: {PREVIOUS_READINGS['short_walks']:.0%})")
    if df is not None and {"experiment", "n_robots", "base_row", "base_col", "rows", "cols"} <= set(df.columns):
        team = df[(df["experiment"] == "fig5b") & (df["n_robots"] == 15)]
        per_round = team.drop_duplicates(["config_hash", "trial", "round"])
        edge = ((per_round["base_row"] == 0) | (per_round["base_col"] == 0)
                | (per_round["base_row"] == per_round["rows"] - 1) | (per_round["base_col"] == per_round["cols"] - 1))
        lines.append(f"- rounds with the base on the map edge, fig5b n = 15: {_share(edge)} "
                     f"(model {PREVIOUS_MODEL['model_version']}: {PREVIOUS_READINGS['base_on_edge_n15']:.0%})")
    return lines
