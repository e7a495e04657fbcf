"""The curves of any results folder: one line per configuration, its mean and band from the rows."""

from __future__ import annotations

import re

import numpy as np
import pytest

from bapp import results
from bapp.figures import cli
from bapp.figures.curves import line_labels, parse_filters, plot_curves
from bapp.figures.data import MissingDataError
from bapp.model.config import MissionConfig
from bapp.run import runner


def _run(root, planner, lethality, rounds=3, trials=3):
    cfg = MissionConfig.from_dict({"experiment": "mine", "lethality": lethality, "path_length": 3, "rounds": rounds,
                                   "grid": {"rows": 4, "cols": 4}, "planner": {"name": planner}})
    return runner.run(cfg, trials=trials, seed=1, results_dir=root, workers=1,
                      options=runner.RunnerOptions(progress=False)).config_hash


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A tiny real sweep of the real model: 2 planners x 2 lethalities, 3 trials of a 4x4 grid."""
    root = tmp_path_factory.mktemp("curves") / "res"
    hashes = {(p, lam): _run(root, p, lam) for p in ("random", "sig") for lam in (0.5, 0.9)}
    return root, hashes


def _lines(ax):
    return {line.get_gid(): line for line in ax.get_lines() if line.get_gid()}


def test_one_line_per_configuration_with_the_mean_of_its_trials(folder):
    root, hashes = folder
    fig = plot_curves(root)
    entropy_ax, lost_ax = fig.axes[:2]
    assert set(_lines(entropy_ax)) == set(hashes.values()) == set(_lines(lost_ax))
    assert entropy_ax.get_xlabel() == "round" and entropy_ax.get_ylabel() == "normalised map entropy"
    assert lost_ax.get_ylabel() == "robots lost so far"
    df = results.load(root)
    for (planner, lam), h in hashes.items():
        rows = df[df["config_hash"] == h].groupby(["trial", "round"]).first().reset_index()
        for ax, column, start in ((entropy_ax, "entropy", 1.0), (lost_ax, "robots_lost", 0.0)):
            line = _lines(ax)[h]
            mean = rows.groupby("round")[column].mean()
            assert list(line.get_xdata()) == [0, 1, 2, 3]
            np.testing.assert_allclose(line.get_ydata(), [start, *mean.to_numpy()])
            assert line.get_label() == f"{planner}, lethality={lam:g} (n=3)"  # the keys that differ
    # the legend names every configuration, bapp's planners in their drawing order
    legend = [t.get_text() for t in entropy_ax.get_legend().get_texts()]
    assert legend == ["random, lethality=0.5 (n=3)", "random, lethality=0.9 (n=3)",
                      "sig, lethality=0.5 (n=3)", "sig, lethality=0.9 (n=3)"]
    # a band around each line: 3 trials that differ give a band of non-zero width somewhere
    assert len(entropy_ax.collections) == 4


def test_filters_and_a_dataframe_draw_the_same_lines(folder):
    root, hashes = folder
    fig = plot_curves(root, filters={"planner": "sig", "lethality": [0.9]})
    (line,) = _lines(fig.axes[0]).values()
    assert line.get_gid() == hashes[("sig", 0.9)] and line.get_label() == "sig (n=3)"
    same = plot_curves(results.load(root), filters={"planner": "sig", "lethality": 0.9})
    (other,) = _lines(same.axes[0]).values()
    np.testing.assert_array_equal(line.get_ydata(), other.get_ydata())
    by = plot_curves(root, by=("planner", "lethality"), filters={"planner": ["random"]})
    assert sorted(l.get_label() for l in _lines(by.axes[0]).values()) == [
        "random, lethality=0.5 (n=3)", "random, lethality=0.9 (n=3)"]


def test_configurations_the_rows_cannot_tell_apart_are_labelled_by_the_keys_they_differ_in(tmp_path):
    root = tmp_path / "res"
    a, b = _run(root, "sig", 0.9, rounds=2, trials=2), _run(root, "sig", 0.9, rounds=3, trials=2)
    with pytest.warns(results.MixedConfigWarning, match="they differ in rounds"):  # the reader's own warning
        rows = results.load(root)
    labels = line_labels(rows, folder=root)
    assert labels == {a: "sig, rounds=2", b: "sig, rounds=3"}
    lines = _lines(plot_curves(root).axes[0])
    assert [len(lines[h].get_xdata()) for h in (a, b)] == [3, 4]


@pytest.mark.parametrize("make, line", [
    (lambda p: None, "results_dir='{p}' does not exist; run the experiments first"),
    (lambda p: p.mkdir(), "results_dir='{p}': no result rows; run bapp-run with results_dir={p} first"),
    (lambda p: p.write_text("x"), "results_dir='{p}': not a folder; allowed: a results folder written by bapp-run"),
])
def test_a_missing_empty_or_non_folder_is_one_line(make, line, tmp_path, capsys):
    p = tmp_path / "res"
    make(p)
    with pytest.raises(MissingDataError, match="^" + re.escape(line.format(p=p)) + "$"):
        plot_curves(p)
    assert cli.main(["curves", str(p), "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert err == f"bapp-figures: error: {line.format(p=p)}\n"
    assert not (tmp_path / "f").exists()


def test_bapp_figures_curves_writes_png_and_pdf_and_refuses_bad_filters(folder, tmp_path, capsys):
    root, _ = folder
    assert cli.main(["curves", str(root), "--out", str(tmp_path / "f"), "planner=sig", "--name", "mine"]) == 0
    out = capsys.readouterr().out.split()
    assert out == [str(tmp_path / "f" / "mine.png"), str(tmp_path / "f" / "mine.pdf")]
    assert all((tmp_path / "f" / n).stat().st_size > 0 for n in ("mine.png", "mine.pdf"))
    for args, line in ((["colour=red"], "load(): unknown column 'colour'; allowed: "),
                       (["planner=astar"], f"results_dir='{root}': no result rows match planner=astar; the folder "
                                           "holds 4 configurations: experiment mine (planner random, sig; "
                                           "lethality 0.5, 0.9)"),
                       (["oops"], "oops: not a filter; allowed: column=value"),
                       (["--by", "colour"], "by=colour: colour not a column of these rows; allowed: ")):
        assert cli.main(["curves", str(root), "--out", str(tmp_path / "g"), *args]) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and err[0].startswith(f"bapp-figures: error: {line}"), err
    assert not (tmp_path / "g").exists()


def test_command_line_filters_parse_to_values():
    assert parse_filters(["planner=sig,tid", "lethality=0.9", "rows=4", "team_relocate=true"]) == {
        "planner": ["sig", "tid"], "lethality": 0.9, "rows": 4, "team_relocate": True}
    with pytest.raises(ValueError, match="^planner=: not a filter"):
        parse_filters(["planner="])
