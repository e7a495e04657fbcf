"""Shared look of every figure: one colour per planner, labels, deterministic saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display; identical raster output everywhere

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bapp.figures.stats import mean_band  # noqa: E402

def _specs():
    from bapp.registry import planner_specs

    return planner_specs()


#: every registered planner (bapp.registry), in the order they are drawn and listed; a
#: planner's colour, label and abbreviation are declared where it registers
PLANNERS = tuple(s.name for s in _specs())
PLANNER_COLORS = {s.name: s.color for s in _specs()}
PLANNER_LABELS = {s.name: s.label for s in _specs()}
PLANNER_ABBREVS = {s.name: s.abbrev for s in _specs()}


def planners_in(df, experiment: str | None = None) -> tuple[str, ...]:
    """The planners a figure of ``experiment`` shows: bapp's own always (a missing one is then
    named as missing data), a planner of another package when ``df`` holds its rows."""
    rows = df if experiment is None or "experiment" not in df.columns else df[df["experiment"] == experiment]
    present = set(rows["planner"].unique()) if "planner" in rows.columns else set()
    return tuple(s.name for s in _specs() if s.planner.__module__.startswith("bapp.") or s.name in present)


#: behaviour modes of a deployed path (paper Fig. 1): conservative / neutral / aggressive
MODE_COLORS = {"conservative": "#1f77b4", "neutral": "#9467bd", "aggressive": "#ff7f0e"}

DPI = 150
RC = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "svg.hashsalt": "bapp",
    "pdf.compression": 6,
}


def planner_color(name: str) -> str:
    return PLANNER_COLORS.get(name, "#000000")


def planner_label(name: str) -> str:
    return PLANNER_LABELS.get(name, name)


def planner_abbrev(name: str) -> str:
    return PLANNER_ABBREVS.get(name, name)


def behaviour_mode(alpha: float) -> str:
    """conservative for alpha < 1, neutral for alpha == 1, aggressive for alpha > 1."""
    if not np.isfinite(alpha) or abs(alpha - 1.0) < 1e-9:
        return "neutral"
    return "conservative" if alpha < 1.0 else "aggressive"


def band(ax, x, matrix, *, color, label, alpha=0.2, **kw):
    """Draw the mean of ``matrix`` (trials x points) with its 95 % t band; returns the line."""
    mean, lo, hi = mean_band(matrix)
    ax.fill_between(x, lo, hi, color=color, alpha=alpha, linewidth=0)
    (line,) = ax.plot(x, mean, color=color, label=label, **kw)
    return line


def new_figure(nrows: int, ncols: int, size: tuple[float, float], **kw):
    with plt.rc_context(RC):
        fig, axes = plt.subplots(nrows, ncols, figsize=size, squeeze=False, **kw)
    return fig, axes


def save(fig, out_path) -> list[Path]:
    """Save ``fig`` as PNG and PDF next to ``out_path`` (suffix ignored), with no dates.

    Returns the two paths. The same figure saved twice gives identical bytes.
    """
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    stem = out.with_suffix("")
    png, pdf = stem.with_suffix(".png"), stem.with_suffix(".pdf")
    with plt.rc_context(RC):
        fig.savefig(png, dpi=DPI, metadata={"Software": None})
        fig.savefig(
            pdf,
            dpi=DPI,
            metadata={"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None},
        )
    plt.close(fig)
    return [png, pdf]
