"""Fig. 4: the single-cell information gain of the behavioral objective (theory, no simulation).

Delta I(p, alpha) = I_B - I_BGS where I_B is the ``be_prior`` path gain (the Shannon gain
evaluated on the Prelec-distorted prior, docs/model.md §4) and I_BGS the ``shannon`` path
gain, both of a one-cell path with prior p, lethality lambda and malfunction gamma.

(a) Delta I against p for alpha in {0.3, 0.5, 0.7, 1, 1.5, 2} at lambda = 0.9, gamma = 0.1;
(b) Delta I averaged over the (lambda, gamma) box [0.70, 0.99] x [0.01, 0.30], as a heat map
over p x alpha, with a dashed contour where it is zero.

This is pure math on :func:`bapp.information.path_gain`; the gain function can be injected
(``gain=``) so the figure can be tested before or independently of the core.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from bapp.figures import style
from bapp.figures.registry import Context, register_figure

CURVE_ALPHAS = (0.3, 0.5, 0.7, 1.0, 1.5, 2.0)
CURVE_LAMBDA, CURVE_GAMMA = 0.9, 0.1
LAMBDA_BOX = (0.70, 0.99)
GAMMA_BOX = (0.01, 0.30)

Gain = Callable[[float, float, float, str, float], float]


def default_gain() -> Gain:
    """Single-cell gain through ``bapp.information.path_gain``: gain(p, lam, gam, objective, alpha)."""
    from bapp.information import path_gain

    cells = np.array([[0, 0]], dtype=np.int64)

    def gain(p, lam, gam, objective, alpha):
        return float(path_gain(np.array([[p]], dtype=float), cells, lam, gam, objective=objective, alpha=alpha))

    return gain


def delta_i(p, alpha, lam, gam, gain: Gain) -> float:
    """I_B - I_BGS of one cell (be_prior minus shannon)."""
    return gain(p, lam, gam, "be_prior", alpha) - gain(p, lam, gam, "shannon", 1.0)


@dataclass
class TheoryGrid:
    """Panel data: curves (a) and the (lambda, gamma)-averaged map (b)."""

    curve_p: np.ndarray  # (P,)
    curve_alphas: tuple
    curves: np.ndarray  # (len(alphas), P) Delta I at lambda = 0.9, gamma = 0.1
    map_p: np.ndarray  # (Pm,)
    map_alpha: np.ndarray  # (A,)
    lambdas: np.ndarray
    gammas: np.ndarray
    gain_map: np.ndarray  # (A, Pm) averaged over the (lambda, gamma) grid
    positive_share: np.ndarray  # (A, Pm) share of (lambda, gamma) points where Delta I > 0
    worst: np.ndarray  # (A, Pm) minimum of Delta I over the (lambda, gamma) grid
    worst_at: np.ndarray  # (A, Pm, 2) the (lambda, gamma) of that minimum


def theory_grid(
    *,
    gain: Optional[Gain] = None,
    curve_points: int = 99,
    map_points: int = 41,
    map_alphas: int = 28,
    box_points: int = 5,
    curve_alphas=CURVE_ALPHAS,
) -> TheoryGrid:
    """Evaluate Delta I on the grids of Fig. 4 (interior priors only: p in (0, 1))."""
    gain = gain or default_gain()
    cp = np.linspace(0.0, 1.0, curve_points + 2)[1:-1]
    curves = np.array(
        [[delta_i(p, a, CURVE_LAMBDA, CURVE_GAMMA, gain) for p in cp] for a in curve_alphas]
    )
    mp = np.linspace(0.0, 1.0, map_points + 2)[1:-1]
    ma = np.round(np.linspace(0.1, 2.8, map_alphas), 10)  # alpha = 1 exactly on the grid
    lams = np.linspace(*LAMBDA_BOX, box_points)
    gams = np.linspace(*GAMMA_BOX, box_points)
    # the Shannon gain does not depend on alpha: compute it once per (p, lambda, gamma)
    shannon = np.array([[[gain(p, l, g, "shannon", 1.0) for p in mp] for g in gams] for l in lams])
    total = np.zeros((ma.size, mp.size))
    pos = np.zeros((ma.size, mp.size))
    worst = np.full((ma.size, mp.size), np.inf)
    worst_at = np.zeros((ma.size, mp.size, 2))
    for i, a in enumerate(ma):
        for li, l in enumerate(lams):
            for gi, g in enumerate(gams):
                d = np.array([gain(p, l, g, "be_prior", a) for p in mp]) - shannon[li, gi]
                total[i] += d
                pos[i] += d > 0
                lower = d < worst[i]
                worst[i] = np.where(lower, d, worst[i])
                worst_at[i, lower] = (l, g)
    n = lams.size * gams.size
    return TheoryGrid(cp, tuple(curve_alphas), curves, mp, ma, lams, gams, total / n, pos / n, worst, worst_at)


def build_fig4(grid: TheoryGrid):
    fig, axes = style.new_figure(1, 2, (9.0, 3.5))
    ax = axes[0, 0]
    import matplotlib

    cmap = matplotlib.colormaps["coolwarm"]
    for k, (a, y) in enumerate(zip(grid.curve_alphas, grid.curves)):
        color = "k" if abs(a - 1.0) < 1e-9 else cmap(k / max(len(grid.curve_alphas) - 1, 1))
        ax.plot(grid.curve_p, y, color=color, label=f"$\\alpha$ = {a:g}", linestyle="--" if a == 1.0 else "-")
    ax.axhline(0.0, color="k", linewidth=0.6)
    ax.set_xlabel("prior belief p = P(hazard)")
    ax.set_ylabel("$I_B - I_{BGS}$ (nats)")
    ax.set_title(f"(a) one cell, $\\lambda$ = {CURVE_LAMBDA:g}, $\\gamma$ = {CURVE_GAMMA:g}")
    ax.legend(loc="best", ncol=2)

    ax = axes[0, 1]
    lim = float(np.nanmax(np.abs(grid.gain_map))) or 1.0
    mesh = ax.pcolormesh(
        grid.map_p, grid.map_alpha, grid.gain_map, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="nearest"
    )
    ax.contour(grid.map_p, grid.map_alpha, grid.gain_map, levels=[0.0], colors="k", linestyles="dashed")
    ax.axhline(1.0, color="k", linewidth=0.5, linestyle=":")
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label("mean $I_B - I_{BGS}$ (nats)")
    ax.set_xlabel("prior belief p")
    ax.set_ylabel("$\\alpha$")
    ax.set_title(
        f"(b) averaged over $\\lambda\\in$[{LAMBDA_BOX[0]:g}, {LAMBDA_BOX[1]:g}], "
        f"$\\gamma\\in$[{GAMMA_BOX[0]:g}, {GAMMA_BOX[1]:g}]"
    )
    ax.grid(False)
    fig.tight_layout()
    return fig


def draw_fig4(out_path, grid: Optional[TheoryGrid] = None, **kw):
    grid = grid or theory_grid(**kw)
    fig = build_fig4(grid)
    style.save(fig, out_path)
    return fig, grid


@register_figure("fig4")
def _figure(ctx: Context):
    """Theory only: no result rows; returns the grid the Theorem 1 claim reads."""
    return draw_fig4(ctx.out / "fig4.png")[1]
