"""``bapp-animate``: a GIF (and an MP4 when ffmpeg is present) of one real mission.

Each frame is one round: the belief heat map, the true hazards outlined, the base and its
sectors, the round's paths (solid + dot = returned, dashed + cross = failed, colour = behaviour
mode) and, on the right, the normalised map entropy so far.

    bapp-animate                                  # default: the Fig. 1 team mission, 20 rounds
    bapp-animate --out anim.gif --seed 3 planner=sig team.explorers=5 rounds=30

The overrides are those of ``bapp-run``, composed the same way (the same presets and the same
one-line errors); without any, the mission is that of Fig. 1.
"""

from __future__ import annotations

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


#: the mission of Fig. 1 (bapp.figures.fig1.FIG1_MISSION) as bapp-run overrides: the defaults
#: of bapp-animate, each dropped when the command line names its key or group
FIG1_OVERRIDES = ("planner=tid", "team=relocating", "team.explorers=7", "lethality=0.9", "path_length=8",
                  "grid.rows=20", "grid.cols=20")


def overrides(given, rounds: int) -> list[str]:
    """The bapp-run command line of the animated mission: the Fig. 1 mission, ``rounds``, then
    ``given``. A preset (``experiment=``) replaces the Fig. 1 mission; a config group the user
    names (``team=single``) drops the Fig. 1 keys of that group (``team.explorers=7``)."""
    keys = {g.split("=", 1)[0].lstrip("+~") for g in given}
    preset = bool(keys & {"experiment"})
    base = [] if preset else [o for o in FIG1_OVERRIDES
                              if o.split("=", 1)[0] not in keys and o.split(".", 1)[0].split("=", 1)[0] not in keys]
    return [*base, f"rounds={rounds}", *given]


def compose_mission(given, rounds: int):
    """The mission config of ``bapp-animate``'s overrides, composed and validated as bapp-run
    composes them (Hydra, the same presets and one-line errors); Refused on bad input."""
    import dataclasses

    from bapp.run.sweep import Refused, compose_jobs

    plan = compose_jobs(overrides(list(given), rounds), check_dirs=False)
    if not plan.jobs:  # only Hydra's own flags compose to no job, and argparse refuses every flag
        raise Refused(f"{' '.join(given)}: not a mission; allowed: key=value overrides as bapp-run takes them")
    job = plan.jobs[0]
    mission = job.mission
    if "experiment" not in {g.split("=", 1)[0].lstrip("+~") for g in given}:
        mission = dataclasses.replace(mission, experiment="animation")
    return mission, job.hazard_map, plan.note


def main(argv=None) -> int:
    from bapp.run.errors import OneLineArgumentParser
    from bapp.run.sweep import Refused

    ap = OneLineArgumentParser(prog="bapp-animate", description=__doc__.split("\n\n")[0],
                               epilog="The overrides are bapp-run's (planner=tid, team=radial, experiment=fig3, "
                               "grid.rows=12, ...); without any, the mission of Fig. 1 (BAPP-TID, 7 robots, "
                               "mobile base, 20x20).")
    ap.add_argument("--out", default="outputs/figures/animation.gif", help="GIF path (MP4 next to it if ffmpeg exists)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--rounds", type=int, default=20, help="rounds to record (an override rounds=N wins)")
    ap.add_argument("--fps", type=int, default=FPS)
    ap.add_argument("overrides", nargs="*", help="bapp-run overrides, e.g. planner=sig team.explorers=5")
    args = ap.parse_intermixed_args(argv)
    for name in ("seed", "trial", "rounds", "fps"):
        if getattr(args, name) < (0 if name in ("seed", "trial") else 1):
            ap.error(f"--{name}={getattr(args, name)}: must be an integer >= {0 if name in ('seed', 'trial') else 1}")
    try:
        cfg, hazard_map, note = compose_mission(args.overrides, args.rounds)
    except Refused as exc:
        print(f"bapp-animate: error: {exc}", file=sys.stderr)
        return 2
    if note:  # the note of a preset's sweep: the first job is the one animated
        note = note.replace("bapp-run: note:", "bapp-animate: note:")
        print(note.replace("running one job; add -m to run the whole sweep", "animating its first job"),
              file=sys.stderr)
    from bapp.figures.mission_view import record

    snaps = record(cfg, seed=args.seed, trial=args.trial, hazard_map=hazard_map)
    title = f"{style.planner_label(cfg.planner.name)}, {cfg.team.explorers} robots"
    try:
        written = write_animation(snaps, args.out, fps=args.fps, title=title)
    except (OSError, ValueError) as exc:
        print(f"bapp-animate: error: --out={args.out}: cannot write the animation ({type(exc).__name__}: "
              f"{' '.join(str(exc).split())})", file=sys.stderr)
        return 2
    for p in written:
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
