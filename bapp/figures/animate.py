"""``bapp-animate``: a GIF (and an MP4 when ffmpeg is present) of one real mission.

Each frame is one round: the belief heat map, the true hazards outlined, the base and its
sectors, the round's paths (solid + dot = returned, dashed + cross = failed, colour = behaviour
mode) and, on the right, the normalised map entropy so far.

    bapp-animate                                  # default: the Fig. 1 team mission, 20 rounds
    bapp-animate --out anim.gif --seed 3 planner.name=sig team.explorers=5 rounds=30
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path


from bapp.figures import style
from bapp.figures.mission_view import Snapshot, draw_map, legend_handles
from bapp.figures.registry import Context, register_figure

FPS = 2


def _frame(fig, ax_map, ax_h, snaps: list[Snapshot], i: int, title: str):
    ax_map.clear()
    ax_h.clear()
    s = snaps[i]
    draw_map(ax_map, s, colorbar=False)
    ax_map.set_title(f"{title}round {s.round}: {sum(s.failed)}/{len(s.paths)} lost this round")
    x = [0] + [t.round for t in snaps[: i + 1]]
    y = [1.0] + [t.entropy for t in snaps[: i + 1]]
    ax_h.plot(x, y, color=style.planner_color("tid"), marker=".", gid="entropy")
    ax_h.set_xlim(0, max(t.round for t in snaps))
    ax_h.set_ylim(0, 1.05)
    ax_h.set_xlabel("round")
    ax_h.set_ylabel("normalised map entropy")
    ax_h.set_title("entropy so far")


def build_animation(snaps: list[Snapshot], title: str = ""):
    """A matplotlib FuncAnimation over the snapshots (one frame per round)."""
    from matplotlib.animation import FuncAnimation

    if not snaps:
        raise ValueError("bapp-animate: the mission produced no rounds to animate")
    fig, axes = style.new_figure(1, 2, (9.6, 5.0), gridspec_kw={"width_ratios": [1.25, 1]})
    ax_map, ax_h = axes[0, 0], axes[0, 1]
    fig.legend(handles=legend_handles(), loc="lower center", ncol=5, fontsize=7, frameon=False)
    fig.subplots_adjust(bottom=0.2, wspace=0.3)
    prefix = f"{title}: " if title else ""
    anim = FuncAnimation(
        fig, lambda i: _frame(fig, ax_map, ax_h, snaps, i, prefix), frames=len(snaps), repeat=False
    )
    return fig, anim


def write_animation(snaps: list[Snapshot], out_path, *, fps: int = FPS, title: str = "", mp4: bool | None = None):
    """Write ``out_path`` (.gif); also ``.mp4`` when ffmpeg exists (or ``mp4=True``). Returns the paths."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter, PillowWriter

    out = Path(out_path).with_suffix(".gif")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, anim = build_animation(snaps, title)
    written = []
    with plt.rc_context(style.RC):
        anim.save(out, writer=PillowWriter(fps=fps), dpi=100)
        written.append(out)
        if mp4 is None:
            mp4 = shutil.which("ffmpeg") is not None
        if mp4:
            mp = out.with_suffix(".mp4")
            anim.save(mp, writer=FFMpegWriter(fps=fps, metadata={"creation_time": "1970-01-01T00:00:00Z"}), dpi=100)
            written.append(mp)
    plt.close(fig)
    return written


def parse_overrides(items) -> dict:
    """``a.b=value`` strings -> nested dict (values parsed as YAML scalars/lists)."""
    import yaml

    out: dict = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"bapp-animate: override {item!r} must look like key=value (e.g. team.explorers=5)")
        key, raw = item.split("=", 1)
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = yaml.safe_load(raw)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bapp-animate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="outputs/figures/animation.gif", help="GIF path (MP4 next to it if ffmpeg exists)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--fps", type=int, default=FPS)
    ap.add_argument("overrides", nargs="*", help="mission keys, e.g. planner.name=sig team.explorers=5")
    args = ap.parse_args(argv)

    from bapp.figures.fig1 import mission_config
    from bapp.figures.mission_view import record

    over = {"experiment": "animation", "rounds": args.rounds}
    over.update(parse_overrides(args.overrides))
    cfg = mission_config(over)
    snaps = record(cfg, seed=args.seed, trial=args.trial)
    title = f"{style.planner_label(cfg.planner.name)}, {cfg.team.explorers} robots"
    for p in write_animation(snaps, args.out, fps=args.fps, title=title):
        print(p)
    return 0


@register_figure("animation")
def _figure(ctx: Context):
    """One recorded mission as a GIF (no result rows)."""
    a = [f"--out={ctx.out / 'animation.gif'}", f"--seed={ctx.seed}"]
    if ctx.quick:
        a += ["--rounds=4", "grid.rows=14", "grid.cols=14", "team.explorers=5", "path_length=8"]
    return main(a)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
