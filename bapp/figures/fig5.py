"""Fig. 5: multi-robot BAPP-TID (docs/model.md §8, presets ``fig5a`` and ``fig5b``).

(a) normalised entropy vs round for team sizes n in {3, 5, 7, 15} at T = 15, no relocation;
(b) the same under a fixed energy budget n * T = 105 (15x7, 7x15, 5x21, 3x35), relocation on.
Mean over trials with 95 % t bands; a dotted line marks the 50 % entropy level.
"""

from __future__ import annotations

import matplotlib

from bapp.figures import style
from bapp.figures.data import curve_matrix, require_columns, select_cell
from bapp.figures.registry import Context, register_figure

TEAM_SIZES = (3, 5, 7, 15)
BUDGET_TEAMS = (15, 7, 5, 3)
BUDGET = 105
WHAT = "Fig. 5"


def team_colors(sizes) -> dict:
    cmap = matplotlib.colormaps["viridis"]
    ordered = sorted(sizes)
    return {n: cmap(0.1 + 0.8 * i / max(len(ordered) - 1, 1)) for i, n in enumerate(ordered)}


def path_length_of(cell) -> int:
    """T of a cell: the energy budget split over the team when a budget is set (docs/model.md §8)."""
    if "budget_energy" in cell.columns and cell["budget_energy"].notna().any():
        return int(cell["budget_energy"].dropna().iloc[0]) // int(cell["n_robots"].iloc[0])
    return int(cell["path_length"].iloc[0])


def _panel(ax, df, experiment, sizes, label_of):
    require_columns(df, ["n_robots", "path_length"], WHAT)
    colors = team_colors(sizes)
    for n in sizes:
        cell = select_cell(df, WHAT, experiment=experiment, n_robots=n)
        x, m, _ = curve_matrix(cell, "entropy", WHAT, start=1.0)
        T = path_length_of(cell)
        style.band(ax, x, m, color=colors[n], label=label_of(n, T))
    ax.axhline(0.5, color="k", linestyle=":", linewidth=0.8)
    ax.set_xlabel("round")
    ax.set_ylabel("normalised map entropy")
    ax.set_ylim(bottom=0)
    ax.legend(loc="best")


def build_fig5(df, *, experiments=("fig5a", "fig5b"), sizes=TEAM_SIZES, budget_teams=BUDGET_TEAMS):
    fig, axes = style.new_figure(1, 2, (8.4, 3.4))
    _panel(axes[0, 0], df, experiments[0], sizes, lambda n, T: f"n = {n}")
    axes[0, 0].set_title("(a) team size, T = 15, fixed base")
    _panel(axes[0, 1], df, experiments[1], budget_teams, lambda n, T: f"{n} x {T}")
    axes[0, 1].set_title(f"(b) budget n$\\cdot$T = {BUDGET}, base relocation")
    fig.tight_layout()
    return fig


def draw_fig5(df, out_path, **kw):
    fig = build_fig5(df, **kw)
    style.save(fig, out_path)
    return fig


@register_figure("fig5", presets=("fig5a", "fig5b"), columns=("budget_energy", "team_relocate"))
def _figure(ctx: Context):
    return draw_fig5(ctx.df, ctx.out / "fig5.png")


def build_fig5_long(df, *, experiment="fig5a_long", sizes=TEAM_SIZES):
    """Fig. 5a run longer (preset ``fig5a_long``): does any team reach 50 % entropy?"""
    fig, axes = style.new_figure(1, 1, (5.0, 3.6))
    _panel(axes[0, 0], df, experiment, sizes, lambda n, T: f"n = {n}")
    axes[0, 0].set_title("team size, T = 15, fixed base (fig5a, long run)")
    fig.tight_layout()
    return fig


# 400 rounds x 25 trials of four teams is far longer than the rest of `make figures`: drawn
# only on request (bapp-figures --only fig5_long); its claim joins the report when drawn
@register_figure("fig5_long", presets=("fig5a_long",), columns=("budget_energy", "team_relocate"),
                 on_demand=True)
def _figure_long(ctx: Context):
    fig = build_fig5_long(ctx.df)
    style.save(fig, ctx.out / "fig5_long.png")
    return fig
