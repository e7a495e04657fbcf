"""The figures on real simulation output (slow: runs the mission / the runner)."""

from __future__ import annotations

import numpy as np
import pytest

from bapp.figures import cli, fig1
from bapp.figures.mission_view import record

pytestmark = pytest.mark.slow


def test_fig1_from_a_real_team_mission(tmp_path):
    over = {"rounds": 3, "path_length": 5, "grid": {"rows": 10, "cols": 10}, "team": {"explorers": 3}}
    snaps = record(fig1.mission_config(over), seed=1)
    assert [s.round for s in snaps] == [1, 2, 3]
    for s in snaps:
        assert len(s.paths) == 3 and all(len(p) <= 5 for p in s.paths)
        assert s.sectors[s.base] == -1
        assert 0.0 <= s.entropy <= 1.0 + 1e-12 and np.all((s.belief >= 0) & (s.belief <= 1))
    fig = fig1.draw_fig1(fig1.pick_round(snaps), tmp_path / "fig1.png")
    assert len([l for l in fig.axes[0].get_lines() if l.get_gid() == "path"]) == 3
    assert (tmp_path / "fig1.pdf").exists()


def test_runner_data_to_fig3_and_report(tmp_path):
    out, res = tmp_path / "figs", tmp_path / "results"
    rc = cli.main(["--only", "fig3", "--out", str(out), "--results", str(res), "trials=2", "rounds=3", "workers=1"])
    assert rc == 0
    text = (out / "REPORT.md").read_text()
    assert "BAPP-TID reduces entropy fastest" in text and "(n=2)" in text
    # resumable: a second call computes nothing new and draws the same bytes
    first = (out / "fig3.png").read_bytes()
    assert cli.main(["--only", "fig3", "--out", str(out), "--results", str(res), "trials=2", "rounds=3", "workers=1"]) == 0
    assert (out / "fig3.png").read_bytes() == first


def test_runner_data_to_the_tuned_section(tmp_path):
    out, res = tmp_path / "figs", tmp_path / "results"
    rc = cli.main(["--only", "fig3,tuned", "--out", str(out), "--results", str(res), "trials=2", "rounds=3", "workers=1"])
    assert rc == 0
    text = (out / "REPORT.md").read_text()
    section = text.split("## Tuned constants: do they change a verdict?")[1].split("\n## ")[0]
    assert "trials the studies never saw (held out)" in section and "| BAPP-TID | 0.9 | theta_early = 0.0164" in section
    assert section.count("| `fig3_tuned` |") == 4 and (out / "tuned.png").exists()
