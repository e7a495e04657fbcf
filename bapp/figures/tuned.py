"""Tuned constants, judged on held-out trials (preset ``fig3_tuned``).

The Optuna studies ``tune_sig`` and ``tune_tid`` search SIG's alpha bounds and TID's trigger
constants in the Fig. 3 setting, on the tuning seed of their presets. The best constants of
each study are written into ``conf/tuned/<planner>_<lambda>.yaml`` and the preset
``fig3_tuned`` runs them on the Fig. 3 seed, which the studies never saw.

The paper's claims are then checked twice with the report's own rules: on the fig3 rows
(paper constants), and on the fig3 rows with SIG and TID replaced by their tuned rows. Trial i
has the same hazard map in both (the map depends only on the seed and the trial index), so the
baselines' rows are shared and every comparison stays paired. The section says whether any
verdict moves, and how far tuning moved each planner (tuned - paper, paired).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bapp.figures import report, report_md, style
from bapp.figures.data import MissingDataError, cell_config, curve_matrix, per_trial, select_cell
from bapp.figures.registry import Context, register_figure
from bapp.figures.stats import paired_difference

WHAT = "tuned constants"
BASE, TUNED = "fig3", "fig3_tuned"
#: the constants each study searches (the params of conf/experiment/tune_<planner>.yaml)
CONSTANTS = {"sig": ("alpha_min", "alpha_max", "epsilon"), "tid": ("theta_early", "eps_max", "kappa", "tau")}
#: the fig3 claims the tuned planners can move
CLAIMS = (("tid_fastest", report.claim_tid_fastest), ("sig_safest", report.claim_sig_safest),
          ("bapp_beats_baselines", report.claim_bapp_beats_baselines))


def conf_dir() -> Path:
    """The folder of bapp's Hydra configs (the package ``bapp.conf``: the repository's conf/ in an
    editable install, the wheel's copy otherwise)."""
    import importlib.resources

    from bapp.run.appconfig import CONFIG_MODULE

    return Path(str(importlib.resources.files(CONFIG_MODULE)))


def tuning_seeds() -> dict:
    """planner -> the seed its tuning study ran on (read from the tune presets)."""
    from omegaconf import OmegaConf

    conf = conf_dir() / "experiment"
    out = {}
    for p in CONSTANTS:
        f = conf / f"tune_{p}.yaml"
        if f.is_file():
            out[p] = int(OmegaConf.load(f).get("seed", 0))
    return out


def tuned_frame(df: pd.DataFrame) -> pd.DataFrame:
    """The fig3 rows with SIG's and TID's replaced by their ``fig3_tuned`` rows, relabelled ``fig3``.

    Refuses (MissingDataError) when the two experiments do not share seed and trials, since
    the comparisons would then no longer be paired on the same hazard maps."""
    if df is None or "experiment" not in df.columns:
        raise MissingDataError(f"{WHAT}: no rows")
    base, tuned = df[df["experiment"] == BASE], df[df["experiment"] == TUNED]
    if base.empty or tuned.empty:
        missing = BASE if base.empty else TUNED
        raise MissingDataError(f"{WHAT}: no rows of experiment={missing!r}")
    for col in ("seed", "rows", "cols", "path_length", "n_robots"):
        a, b = ({v.item() if hasattr(v, "item") else v for v in pd.unique(x[col])} for x in (base, tuned))
        if a != b:
            raise MissingDataError(f"{WHAT}: {BASE} and {TUNED} differ in {col} ({sorted(a)} vs {sorted(b)}); "
                                   "their trials would not share hazard maps")
    replaced = set(pd.unique(tuned["planner"]))
    keep = base[~base["planner"].isin(replaced)]
    return pd.concat([keep, tuned.assign(experiment=BASE)], ignore_index=True)


def _constants(cell: pd.DataFrame, planner: str) -> str:
    vals = []
    for k in CONSTANTS.get(planner, ()):
        v = cell[k].iloc[0] if k in cell.columns else None
        vals.append(f"{k} = {v:.3g}" if isinstance(v, (int, float, np.number)) and not pd.isna(v) else f"{k} = ?")
    return ", ".join(vals)


def compare(df: pd.DataFrame) -> dict:
    """Everything the section reports: the verdicts with paper and tuned constants, the tuned
    constants, and the paired effect of tuning per planner and lethality."""
    combined = tuned_frame(df)
    base = df[df["experiment"] == BASE]
    tuned = df[df["experiment"] == TUNED]
    lams = tuple(sorted(float(x) for x in pd.unique(tuned["lethality"])))
    verdicts = []
    for key, fn in CLAIMS:
        paper = report_md.safe_claim(fn, base, lethalities=lams, experiment=BASE, title=report.TITLES[key])
        new = report_md.safe_claim(fn, combined, lethalities=lams, experiment=BASE, title=report.TITLES[key])
        verdicts.append((report.TITLES[key], paper.verdict, new.verdict))
    effects, configs = [], []
    for p in sorted(pd.unique(tuned["planner"]), key=lambda x: style.PLANNERS.index(x) if x in style.PLANNERS else 99):
        for lam in lams:
            t = select_cell(tuned, WHAT, planner=p, lethality=lam)
            b = select_cell(base, WHAT, planner=p, lethality=lam)
            st, sb = per_trial(t, WHAT).set_index("trial"), per_trial(b, WHAT).set_index("trial")
            diffs = {m: paired_difference(st[m].to_dict(), sb[m].to_dict()) for m in ("auc_entropy", "robots_lost")}
            effects.append((p, lam, _constants(t, p), diffs))
            configs.append(cell_config(t, report.CONFIG_KEYS))
    return {"verdicts": verdicts, "effects": effects, "configs": configs}


def build_tuned(df: pd.DataFrame):
    """Entropy (top) and robots lost (bottom) of SIG and TID, paper constants (solid) vs tuned
    (dashed), one column per lethality; the baselines are in Fig. 3."""
    tuned = df[df["experiment"] == TUNED]
    lams = sorted(float(x) for x in pd.unique(tuned["lethality"]))
    planners = [p for p in style.PLANNERS if p in set(pd.unique(tuned["planner"]))]
    fig, axes = style.new_figure(2, len(lams), (4.2 * len(lams), 6.4), sharex=True)
    for j, lam in enumerate(lams):
        for p in planners:
            for exp, ls, suffix in ((BASE, "-", "paper constants"), (TUNED, "--", "tuned")):
                cell = select_cell(df, WHAT, experiment=exp, planner=p, lethality=lam)
                kw = dict(color=style.planner_color(p), label=f"{style.planner_label(p)}, {suffix}", linestyle=ls)
                x, m, _ = curve_matrix(cell, "entropy", WHAT, 1.0)
                style.band(axes[0, j], x, m, **kw)
                x, m, _ = curve_matrix(cell, "robots_lost", WHAT, 0.0)
                style.band(axes[1, j], x, m, **kw)
        axes[0, j].set_title(f"entropy reduction, $\\lambda$ = {lam:g}")
        axes[0, j].set_ylabel("normalised map entropy")
        axes[1, j].set_title(f"cumulative robots lost, $\\lambda$ = {lam:g}")
        axes[1, j].set_ylabel("robots lost")
        axes[1, j].set_xlabel("deployment")
        for ax in axes[:, j]:
            ax.set_ylim(bottom=0)
        axes[0, j].legend(loc="best", fontsize=7)
    fig.tight_layout()
    return fig


def draw_tuned(df, out_path) -> dict:
    result = compare(df)
    style.save(build_tuned(df), out_path)
    return result


def report_section(result: dict) -> list[str]:
    seeds = tuning_seeds()
    scored = sorted({int(c["seed"]) for c in result["configs"] if "seed" in c})
    if not seeds:
        held = " — the tuning seeds are unknown here (no tune presets found), so whether these trials are held out is not checked."
    elif any(s in scored for s in seeds.values()):
        held = " — **not held out: the scoring seed is a tuning seed**."
    else:
        held = " — trials the studies never saw (held out)."
    lines = [
        "",
        "## Tuned constants: do they change a verdict?",
        "",
        "SIG's α bounds and TID's trigger constants were searched by the Optuna studies `tune_sig` and "
        "`tune_tid` (Fig. 3 setting, one study per planner and λ, tuning seed "
        + ", ".join(f"{style.planner_label(p)} {s}" for p, s in seeds.items())
        + "); their best constants are `conf/tuned/*.yaml` and the preset `fig3_tuned` runs them on seed "
        + ", ".join(map(str, scored))
        + held
        + " The claims are re-checked with the same rules, the tuned SIG and TID rows replacing the "
        "paper-constant ones and the baselines' rows shared (same trial = same hazard map). These are "
        "labelled configurations; the paper's defaults are unchanged.",
        "",
    ]
    moved = [(t, a, b) for t, a, b in result["verdicts"] if a != b]
    lines += report._table([[t, a, b, "**yes**" if a != b else "no"] for t, a, b in result["verdicts"]],
                           ["claim", "paper constants", "tuned constants", "changed"])
    lines += ["", ("Tuning changes no verdict." if not moved else
                   "Tuning changes the verdict of: " + "; ".join(f"{t} ({a} → {b})" for t, a, b in moved) + "."), ""]
    rows = []
    for p, lam, consts, d in result["effects"]:
        row = [style.planner_label(p), f"{lam:g}", consts]
        for m in ("auc_entropy", "robots_lost"):
            e = d[m]
            word = {1: "tuned better", -1: "tuned worse"}.get(-e.excludes_zero)
            row.append(f"{e.fmt()}; {report.resolution(e)}; {word or report.undecided(e)}")
        rows.append(row)
    lines += ["Effect of tuning (tuned − paper constants, per trial, 95 % bootstrap CI; resolution: "
              "half-width / MDE₈₀; negative = tuned lower = better):", ""]
    lines += report._table(rows, ["planner", "λ", "tuned constants", "entropy AUC", "robots lost"])
    lines += ["", "![tuned.png](tuned.png)", ""] + report_md._configs_md(result["configs"])
    return lines


@register_figure("tuned", presets=(BASE, TUNED), columns=tuple(c for cs in CONSTANTS.values() for c in cs),
                 section=lambda result, ctx: report_section(result))
def _figure(ctx: Context):
    return draw_tuned(ctx.df, ctx.out / "tuned.png")


# ---------------------------------------------------------------------- conf/tuned/ from the studies
#: docs/model.md §6 defaults of the tuned constants, quoted in the comments of the written files
PAPER_VALUES = {"alpha_min": 0.3, "alpha_max": 1.5, "epsilon": 0.2, "theta_early": 0.01, "eps_max": 0.01,
                "kappa": 1e-4, "tau": 3}
DESCRIPTIONS = {"alpha_min": "alpha-hat with no robot lost", "alpha_max": "alpha-hat with the whole pool lost",
                "epsilon": "half-width of the alpha sweep", "theta_early": "early-phase trigger threshold",
                "eps_max": "late-phase threshold start", "kappa": "its fall per deployment",
                "tau": "window of the progress test"}


def tuned_yaml(planner: str, lethality: float, best: dict, best_value: float, study: str) -> str:
    """The text of ``conf/tuned/<planner>_<lambda>.yaml`` for a study's best constants."""
    lines = [
        "# @package _global_",
        f"# {style.planner_label(planner)} at lambda = {lethality:g} with the best constants of the Optuna study",
        f"# `bapp-run -m experiment=tune_{planner} lethality={lethality:g}`:",
        f"#   {study}; best objective {best_value:.6g} (lower is better).",
        "# Written by `make tune`; read by the preset fig3_tuned, which scores them on held-out trials.",
        "defaults:",
        f"  - override /planner: {planner}",
        "",
        f"lethality: {lethality:g}".ljust(34) + "# the lethality the constants were tuned at",
        "planner:",
    ]
    for k in CONSTANTS[planner]:
        v = best[f"planner.{k}"]
        # 12 significant digits: what the runner uses of any float (bapp.run.sweep rounds them so)
        text = f"  {k}: {int(v) if k == 'tau' else format(float(v), '.12g')}"
        lines.append(text.ljust(33) + f" # {DESCRIPTIONS[k]} (docs/model.md §6: {PAPER_VALUES[k]:g})")
    return "\n".join(lines) + "\n"


def write_tuned_configs(study_dirs, conf_dir) -> list[Path]:
    """Write one conf/tuned/ file per study folder ``<planner>-<lambda>`` holding Hydra's
    ``optimization_results.yaml``; returns the files written."""
    from omegaconf import OmegaConf

    out = []
    for d in map(Path, study_dirs):
        planner, lam = d.name.split("-")
        res = OmegaConf.to_container(OmegaConf.load(d / "optimization_results.yaml"))
        study = d.name
        first = d / "0" / ".hydra"  # the first candidate's job: the study's own settings
        if (first / "config.yaml").is_file() and (first / "hydra.yaml").is_file():
            cfg, hy = OmegaConf.load(first / "config.yaml"), OmegaConf.load(first / "hydra.yaml")
            study = (f"{hy.hydra.sweeper.n_trials} candidates of {cfg.trials} trials on seed {cfg.seed}, "
                     f"objective {cfg.tune.objective}")
        f = Path(conf_dir) / f"{planner}_{lam.replace('.', '')[:2]}.yaml"
        f.write_text(tuned_yaml(planner, float(lam), res["best_params"], float(res["best_value"]), study), encoding="utf-8")
        out.append(f)
    return out


if __name__ == "__main__":  # python -m bapp.figures.tuned outputs/tune/sig-0.7 ... -> conf/tuned/
    import sys

    for f in write_tuned_configs(sys.argv[1:], conf_dir() / "tuned"):
        print(f)
