"""The animation: one frame per round, entropy so far, byte-identical GIFs."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pytest
from PIL import Image

from bapp.figures import animate
from bapp.figures.mission_view import Snapshot
from figures_helpers import fake_state


def test_gif_has_one_frame_per_round_and_is_deterministic(tmp_path):
    snaps = [Snapshot.of(fake_state(r, seed=r)) for r in (1, 2, 3)]
    (a,) = animate.write_animation(snaps, tmp_path / "a.gif", mp4=False)
    (b,) = animate.write_animation(snaps, tmp_path / "b.gif", mp4=False)
    assert a.read_bytes() == b.read_bytes()
    with Image.open(a) as im:
        assert im.n_frames == 3


def test_frame_shows_entropy_so_far():
    snaps = [Snapshot.of(fake_state(r, seed=r)) for r in (1, 2, 3, 4)]
    fig, anim = animate.build_animation(snaps)
    animate._frame(fig, fig.axes[0], fig.axes[1], snaps, 2, "")
    (line,) = [l for l in fig.axes[1].get_lines() if l.get_gid() == "entropy"]
    assert list(line.get_xdata()) == [0, 1, 2, 3]
    assert line.get_ydata()[0] == 1.0 and line.get_ydata()[-1] == pytest.approx(snaps[2].entropy)
    anim._draw_was_started = True  # never saved on purpose: silence matplotlib's reminder
    plt.close(fig)


def test_the_default_mission_is_fig1s_and_the_overrides_are_bapp_runs():
    from bapp.figures.fig1 import mission_config
    from bapp.model.config import hashed_dict

    mission, hazard_map, note = animate.compose_mission([], rounds=20)
    assert hashed_dict(mission) == hashed_dict(mission_config({"experiment": "animation", "rounds": 20}))
    assert hazard_map is None and note is None
    mission, _, _ = animate.compose_mission(["planner=sig", "team=single", "rounds=3"], rounds=20)
    # a group the user names drops the Fig. 1 keys of that group: team=single is one robot
    assert (mission.planner.name, mission.team.explorers, mission.rounds, mission.grid.rows) == ("sig", 1, 3, 20)
    mission, _, note = animate.compose_mission(["+experiment=smoke"], rounds=2)
    assert (mission.experiment, mission.grid.rows, mission.rounds) == ("smoke", 6, 2)  # the preset's own grid
    assert "declares a sweep over planner" in note  # smoke sweeps four planners: the first is animated
