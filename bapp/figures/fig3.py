"""Fig. 3: single-robot proof of concept (docs/model.md §8, preset ``fig3``).

(a, b) normalised map entropy vs deployment for lethality 0.7 and 0.9; (c, d) cumulative
robots lost vs deployment; one curve per planner (mean over trials, 95 % t band).
"""

from __future__ import annotations

from bapp.figures import style
from bapp.figures.data import curve_matrix, select_cell
from bapp.figures.registry import Context, register_figure

LETHALITIES = (0.7, 0.9)
WHAT = "Fig. 3"


def build_fig3(df, *, experiment: str = "fig3", planners=None, lethalities=LETHALITIES):
    """The Fig. 3 figure (2 rows x len(lethalities) columns) from result rows ``df``.

    ``planners``: the curves drawn; default :func:`style.planners_in` (every registered one
    with rows in ``experiment``, bapp's own always)."""
    planners = style.planners_in(df, experiment) if planners is None else planners
    fig, axes = style.new_figure(2, len(lethalities), (4.2 * len(lethalities), 6.4), sharex=True)
    letters = "abcdefgh"
    for j, lam in enumerate(lethalities):
        ax_h, ax_l = axes[0, j], axes[1, j]
        for planner in planners:
            cell = select_cell(df, WHAT, experiment=experiment, planner=planner, lethality=lam)
            kw = dict(color=style.planner_color(planner), label=style.planner_label(planner))
            x, m, _ = curve_matrix(cell, "entropy", WHAT, start=1.0)
            style.band(ax_h, x, m, **kw)
            x, m, _ = curve_matrix(cell, "robots_lost", WHAT, start=0.0)
            style.band(ax_l, x, m, **kw)
        ax_h.set_title(f"({letters[j]}) entropy reduction, $\\lambda$ = {lam:g}")
        ax_h.set_ylabel("normalised map entropy")
        ax_l.set_title(f"({letters[len(lethalities) + j]}) cumulative robots lost, $\\lambda$ = {lam:g}")
        ax_l.set_ylabel("robots lost")
        ax_l.set_xlabel("deployment")
        ax_h.set_ylim(bottom=0)
        ax_l.set_ylim(bottom=0)
        ax_h.legend(loc="best")
    fig.tight_layout()
    return fig


def draw_fig3(df, out_path, **kw):
    """Build Fig. 3 and save it as PNG + PDF at ``out_path``; returns the figure."""
    fig = build_fig3(df, **kw)
    style.save(fig, out_path)
    return fig


@register_figure("fig3", presets=("fig3",))
def _figure(ctx: Context):
    return draw_fig3(ctx.df, ctx.out / "fig3.png")
