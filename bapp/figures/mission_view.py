"""Drawing one mission round: belief map, true hazards, base, sectors and the deployed paths.

Used by Fig. 1 and the animation. A *state* is any object with the attributes the observer
of ``bapp.model.mission.simulate`` receives (``round, belief, truth, base, sectors, paths,
failed, kinds, alphas, entropy``); :func:`record` runs a real mission and keeps a copy of
every round's state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import matplotlib
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from bapp.figures import style

#: light-to-dark grey for the belief, stopping short of black so paths stay visible
BELIEF_CMAP = ListedColormap(matplotlib.colormaps["Greys"](np.linspace(0.0, 0.75, 256)), name="belief")

STATE_FIELDS = ("round", "belief", "truth", "base", "sectors", "paths", "failed", "kinds", "alphas", "entropy")


@dataclass
class Snapshot:
    """A detached copy of one observer state (the simulation may reuse its arrays)."""

    round: int
    belief: np.ndarray
    truth: np.ndarray
    base: tuple
    sectors: Optional[np.ndarray]
    paths: list
    failed: list
    kinds: list
    alphas: list
    entropy: float

    @classmethod
    def of(cls, state: Any) -> "Snapshot":
        missing = [f for f in STATE_FIELDS if not hasattr(state, f)]
        if missing:
            raise AttributeError(f"mission state lacks attribute(s) {', '.join(missing)}")
        sectors = getattr(state, "sectors")
        return cls(
            round=int(state.round),
            belief=np.array(state.belief, dtype=float, copy=True),
            truth=np.array(state.truth, dtype=bool, copy=True),
            base=tuple(int(v) for v in state.base),
            sectors=None if sectors is None else np.array(sectors, dtype=int, copy=True),
            paths=[np.array(p, dtype=int, copy=True).reshape(-1, 2) for p in state.paths],
            failed=[bool(f) for f in state.failed],
            kinds=[str(k) for k in state.kinds],
            alphas=[float(a) for a in state.alphas],
            entropy=float(state.entropy),
        )


def record(cfg, seed: int = 0, trial: int = 0) -> list[Snapshot]:
    """Run one real mission and return the snapshot of every round (round 1 first)."""
    from bapp.model.mission import simulate

    states: list[Snapshot] = []
    simulate(cfg, seed=seed, trial=trial, observer=lambda s: states.append(Snapshot.of(s)))
    return states


def sector_edges(sectors: np.ndarray) -> list[tuple]:
    """Unit segments ((x0, x1), (y0, y1)) between 4-neighbour cells of different sectors."""
    segs = []
    rows, cols = sectors.shape
    for r in range(rows):
        for c in range(cols):
            if c + 1 < cols and sectors[r, c] != sectors[r, c + 1] and -1 not in (sectors[r, c], sectors[r, c + 1]):
                segs.append(((c + 0.5, c + 0.5), (r - 0.5, r + 0.5)))
            if r + 1 < rows and sectors[r, c] != sectors[r + 1, c] and -1 not in (sectors[r, c], sectors[r + 1, c]):
                segs.append(((c - 0.5, c + 0.5), (r + 0.5, r + 0.5)))
    return segs


#: maps with more cells than this are drawn as images (block means of at most MAX_PIXELS a
#: side) instead of one artist per hazard and per sector border segment
LARGE_CELLS = 40_000
MAX_PIXELS = 500
LARGE_MAX_SECTORS = 64  # more sectors than this on a large map: borders would fill every block, none drawn


def block_mean(a: np.ndarray, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Means over k x k blocks (k the smallest factor that fits max_pixels a side; the last
    blocks of a side not divisible by k are means over the cells they hold)."""
    a = np.asarray(a, dtype=float)
    k = max(1, -(-max(a.shape) // max_pixels))
    if k == 1:
        return a
    rows, cols = a.shape
    pr, pc = -(-rows // k) * k, -(-cols // k) * k
    pad = np.zeros((pr, pc))
    cnt = np.zeros((pr, pc))
    pad[:rows, :cols] = a
    cnt[:rows, :cols] = 1.0
    s = pad.reshape(pr // k, k, pc // k, k).sum(axis=(1, 3))
    n = cnt.reshape(pr // k, k, pc // k, k).sum(axis=(1, 3))
    return s / n


def _draw_large(ax, snap: Snapshot, show_truth: bool):
    """Belief, hazards and sector borders of a large map as three images, block-averaged."""
    rows, cols = snap.belief.shape
    extent = (-0.5, cols - 0.5, rows - 0.5, -0.5)
    im = ax.imshow(block_mean(snap.belief), cmap=BELIEF_CMAP, vmin=0.0, vmax=1.0, origin="upper",
                   interpolation="nearest", extent=extent)
    if show_truth:
        frac = block_mean(snap.truth)  # share of hazard cells in each block, drawn as red tint
        rgba = np.zeros(frac.shape + (4,))
        rgba[..., 0], rgba[..., 1], rgba[..., 2] = 0.894, 0.102, 0.110
        rgba[..., 3] = 0.4 * frac
        ax.imshow(rgba, origin="upper", interpolation="nearest", extent=extent, gid="hazard")
    if snap.sectors is not None and snap.sectors.max() < LARGE_MAX_SECTORS:
        sec = snap.sectors
        border = np.zeros(sec.shape, dtype=bool)
        border[:, :-1] |= (sec[:, :-1] != sec[:, 1:]) & (sec[:, :-1] >= 0) & (sec[:, 1:] >= 0)
        border[:-1, :] |= (sec[:-1, :] != sec[1:, :]) & (sec[:-1, :] >= 0) & (sec[1:, :] >= 0)
        b = block_mean(border) > 0
        rgba = np.zeros(b.shape + (4,))
        rgba[..., 0] = 0.545
        rgba[..., 3] = np.where(b, 0.8, 0.0)
        ax.imshow(rgba, origin="upper", interpolation="nearest", extent=extent, gid="sector")
    return im


def draw_map(ax, snap: Snapshot, *, colorbar: bool = True, fig=None, show_truth: bool = True, mode_colors=True):
    """Belief heat map with hazards outlined, sector borders, base and this round's paths.

    Artists (for tests): one image (the belief), one Rectangle per true hazard (label
    ``hazard``), one line per sector border segment (gid ``sector``), one line per path
    (gid ``path``; dashed if the robot failed) and a star for the base (gid ``base``).
    A map of more than LARGE_CELLS cells is drawn downsampled instead: the block-mean belief,
    the share of hazards per block as a red tint (an image, gid ``hazard``) and the blocks
    that hold a sector border (an image, gid ``sector``; none above LARGE_MAX_SECTORS
    sectors); paths and base stay in cell units.
    """
    if snap.belief.size > LARGE_CELLS:
        im = _draw_large(ax, snap, show_truth)
    else:
        im = ax.imshow(snap.belief, cmap=BELIEF_CMAP, vmin=0.0, vmax=1.0, origin="upper", interpolation="nearest")
    if colorbar and fig is not None:
        cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
        cb.set_label("belief P(hazard)")
    if show_truth and snap.belief.size <= LARGE_CELLS:
        for r, c in np.argwhere(snap.truth):
            ax.add_patch(
                Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor="#e41a1c", linewidth=1.2, gid="hazard")
            )
    if snap.sectors is not None and snap.belief.size <= LARGE_CELLS:
        for xs, ys in sector_edges(snap.sectors):
            ax.plot(xs, ys, color="#8b0000", linewidth=1.3, linestyle="--", gid="sector")
    br, bc = snap.base
    for k, path in enumerate(snap.paths):
        if path.size == 0:
            continue
        alpha = snap.alphas[k] if k < len(snap.alphas) else 1.0
        mode = style.behaviour_mode(alpha)
        color = style.MODE_COLORS[mode] if mode_colors else "C0"
        failed = snap.failed[k] if k < len(snap.failed) else False
        hifi = k < len(snap.kinds) and snap.kinds[k] == "hifi"
        xs = np.concatenate([[bc], path[:, 1]])
        ys = np.concatenate([[br], path[:, 0]])
        ax.plot(xs, ys, color=color, linewidth=2.2 if hifi else 1.6, linestyle="--" if failed else "-", gid="path")
        ax.plot(
            path[-1, 1], path[-1, 0], marker="X" if failed else "o", color=color,
            markeredgecolor="k", markersize=7 if failed else 5, linestyle="none", gid="path_end",
        )
    ax.plot(bc, br, marker="*", color="#ffd700", markeredgecolor="k", markersize=14, linestyle="none", gid="base")
    ax.set_xlim(-0.5, snap.belief.shape[1] - 0.5)
    ax.set_ylim(snap.belief.shape[0] - 0.5, -0.5)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    ax.grid(False)
    return im


def legend_handles(include_hifi: bool = True) -> list:
    h = [
        Line2D([], [], color=style.MODE_COLORS["conservative"], label="conservative (α < 1)"),
        Line2D([], [], color=style.MODE_COLORS["neutral"], label="neutral (α = 1)"),
        Line2D([], [], color=style.MODE_COLORS["aggressive"], label="aggressive (α > 1)"),
        Line2D([], [], color="k", marker="o", linestyle="-", label="returned"),
        Line2D([], [], color="k", marker="X", linestyle="--", label="failed"),
        Rectangle((0, 0), 1, 1, fill=False, edgecolor="#e41a1c", label="true hazard"),
        Line2D([], [], color="#8b0000", linestyle="--", label="sector border"),
        Line2D([], [], color="#ffd700", marker="*", markeredgecolor="k", linestyle="none", markersize=10,
               label="mobile base"),
    ]
    if include_hifi:
        h.append(Line2D([], [], color="k", linewidth=2.4, label="thick: high-fidelity robot"))
    return h
