"""Fig. 1: the concept, drawn from a real team mission.

The belief map after one round of a BAPP-TID team mission, the true hazards outlined, the
mobile base, its radial sectors, and every robot's path of that round coloured by its
behaviour mode (conservative alpha < 1, neutral alpha = 1, aggressive alpha > 1).
"""

from __future__ import annotations

from bapp.figures import style
from bapp.figures.mission_view import Snapshot, draw_map, legend_handles, record
from bapp.figures.registry import Context, register_figure

#: the mission behind Fig. 1 (docs/model.md §7 team defaults; a 20 x 20 map, 7 explorers, BAPP-TID)
FIG1_MISSION = {
    "experiment": "fig1",
    "lethality": 0.9,
    "path_length": 8,
    "rounds": 10,
    "grid": {"rows": 20, "cols": 20},
    "planner": {"name": "tid"},
    "team": {"explorers": 7, "relocate": True},
}


def pick_round(snaps: list[Snapshot]) -> Snapshot:
    """The round that shows the most: most behaviour modes, then both outcomes, then most returns.

    Ties go to the round nearest round 5 (early enough for the map to be mostly unknown).
    """
    if not snaps:
        raise ValueError("Fig. 1: the mission produced no rounds")

    def score(s):
        returned = sum(not f for f in s.failed)
        both = returned > 0 and returned < len(s.failed)
        return (len({style.behaviour_mode(a) for a in s.alphas}), both, returned, -abs(s.round - 5))

    return max(snaps, key=score)


def build_fig1(snap: Snapshot, title: str | None = None):
    fig, axes = style.new_figure(1, 1, (6.0, 6.4))
    ax = axes[0, 0]
    draw_map(ax, snap, fig=fig)
    n_fail = sum(snap.failed)
    ax.set_title(title or f"BAPP-TID team, round {snap.round}: {len(snap.paths)} robots, {n_fail} lost,\n"
                 f"normalised map entropy {snap.entropy:.2f}")
    fig.legend(handles=legend_handles(), loc="lower center", ncol=3, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    return fig


def draw_fig1(snap: Snapshot, out_path, **kw):
    fig = build_fig1(snap, **kw)
    style.save(fig, out_path)
    return fig


def mission_config(overrides: dict | None = None):
    from bapp.model.config import MissionConfig

    data = _merge(FIG1_MISSION, overrides or {})
    return MissionConfig.from_dict(data)


def _merge(a: dict, b: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in a.items()}
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def fig1_from_mission(out_path, seed: int = 0, trial: int = 0, overrides: dict | None = None):
    snaps = record(mission_config(overrides), seed=seed, trial=trial)
    return draw_fig1(pick_round(snaps), out_path)


#: the reduced mission of ``bapp-figures --quick``
FIG1_QUICK = {"rounds": 3, "path_length": 8, "grid": {"rows": 14, "cols": 14}, "team": {"explorers": 5}}


@register_figure("fig1")
def _figure(ctx: Context):
    """One recorded mission (no result rows)."""
    return fig1_from_mission(ctx.out / "fig1.png", seed=ctx.seed, overrides=FIG1_QUICK if ctx.quick else None)
