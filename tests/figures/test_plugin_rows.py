"""The figure stage reads every registered planner run in a figure's cells, and a missing cell
names what the results folder holds."""

from __future__ import annotations

import pytest

from bapp.run import runner
from bapp.model.config import MissionConfig
from bapp.figures import data
from conftest import fake_spec, fake_trial

BASE = {"experiment": "mix", "rounds": 3, "path_length": 4, "grid": {"rows": 5, "cols": 5}}


def _store(root, **keys):
    cfg = MissionConfig.from_dict({**BASE, **keys})
    return runner.run(cfg, trials=3, seed=0, results_dir=root, workers=1,
                      options=runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False)).config_hash


def _job(planner, trials=2):
    return {"results_dir": "", "trials": trials, "experiment": "mix", "planner": planner, "lethality": 0.9,
            "n_robots": 1, "path_length": 4}


def test_another_planner_in_the_same_cell_joins_and_two_configs_of_one_planner_do_not(tmp_path):
    sig = _store(tmp_path, planner={"name": "sig"})
    tid = _store(tmp_path, planner={"name": "tid", "tau": 2})  # same cell, another planner (its own keys)
    longer = _store(tmp_path, rounds=5, planner={"name": "random"})  # another cell: 5 rounds
    narrow = _store(tmp_path, planner={"name": "std_itp", "beam_width": 4})
    wide = _store(tmp_path, planner={"name": "std_itp", "beam_width": 8})  # a second std_itp in the cell
    more, notes = data.companions(tmp_path, {sig: _job("sig")})
    assert more == {tid: _job("tid")}  # with the trial count of the cell it joins
    assert longer not in more
    (note,) = notes
    assert note.startswith(f"planner std_itp: 2 configurations ({', '.join(sorted([narrow, wide]))}) in the cell of "
                           f"mix lethality=0.9 ({sig}); left out")
    # a name no installed package registers is not drawn by default
    more, _ = data.companions(tmp_path, {sig: _job("sig")}, registered=lambda name: name != "tid")
    assert more == {}


def test_a_missing_cell_names_what_the_rows_and_the_folder_hold(tmp_path):
    _store(tmp_path, planner={"name": "sig"})
    _store(tmp_path, planner={"name": "tid"}, lethality=0.7)
    assert data.folder_summary(tmp_path) == "2 configurations: experiment mix (planner sig, tid; lethality 0.7, 0.9)"
    df = data.load(tmp_path)
    with pytest.raises(data.MissingDataError) as info:
        data.select_cell(df, "fig3", experiment="fig3", planner="sig", lethality=0.9)
    assert str(info.value).endswith("the rows read hold 2 configurations: experiment mix (planner sig, tid; "
                                    "lethality 0.7, 0.9)")
    with pytest.raises(data.MissingDataError) as info:
        data.select_cell(df.iloc[:0], "fig3", experiment="fig3", planner="sig", lethality=0.9)
    assert str(info.value).endswith("the rows read hold no rows") and "{}" not in str(info.value)


def test_bapp_figures_names_the_folder_contents_when_the_preset_cells_are_missing(tmp_path):
    from bapp.figures import cli

    _store(tmp_path / "res", planner={"name": "sig"})
    code = cli.main(["--only", "fig3", "--no-run", "--results", str(tmp_path / "res"), "--out", str(tmp_path / "out")])
    assert code == 1
    report = (tmp_path / "out" / "REPORT.md").read_text()
    line = next(ln for ln in report.splitlines() if ln.startswith("- fig3:"))
    assert "the rows read hold no rows" in line
    assert line.endswith(f"the folder {tmp_path / 'res'} holds 1 configuration: experiment mix (planner sig; "
                         "lethality 0.9)")
