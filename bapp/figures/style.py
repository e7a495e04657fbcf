"""Shared look of every figure: one colour per planner, labels, deterministic saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display; identical raster output everywhere

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bapp.model import registry  # noqa: E402  (data only: imports no planner of bapp)
from bapp.figures.stats import mean_band  # noqa: E402

#: bapp's own planners, in the order they are drawn and listed, with their colour, label and
#: abbreviation: data of the registry (bapp.model.registry.BUILTINS), read without importing a planner
PLANNERS = tuple(registry.BUILTINS)
PLANNER_COLORS = {name: look.color for name, (_, look) in registry.BUILTINS.items()}
PLANNER_LABELS = {name: look.label for name, (_, look) in registry.BUILTINS.items()}
PLANNER_ABBREVS = {name: look.abbrev for name, (_, look) in registry.BUILTINS.items()}
#: the colour of a planner no installed package registers (its rows are drawn, labelled by name)
UNKNOWN_COLOR = "#000000"


def ordered(names) -> tuple[str, ...]:
    """``names`` in drawing order: bapp's own planners first, then the others by name."""
    names = set(names)
    return tuple(p for p in PLANNERS if p in names) + tuple(sorted(n for n in names if n not in PLANNERS))


def planners_in(df, experiment: str | None = None) -> tuple[str, ...]:
    """The planners a figure of ``experiment`` shows: bapp's own always (a missing one is then
    named as missing data), and every other planner that has rows in ``df``."""
    rows = df if experiment is None or "experiment" not in df.columns else df[df["experiment"] == experiment]
    present = set(map(str, rows["planner"].unique())) if "planner" in rows.columns else set()
    return ordered(set(PLANNERS) | present)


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
    look = registry.look(name)
    return look.color if look is not None else UNKNOWN_COLOR


def planner_label(name: str) -> str:
    look = registry.look(name)
    return look.label if look is not None else name


def planner_abbrev(name: str) -> str:
    look = registry.look(name)
    return look.abbrev if look is not None else name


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
    """A figure and its ``nrows x ncols`` axes, outside pyplot's list of open figures: a figure
    whose drawing stops on an error (a missing cell, say) is freed with its last reference
    instead of staying open in the process."""
    from matplotlib.figure import Figure

    with plt.rc_context(RC):
        fig = Figure(figsize=size)
        axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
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
