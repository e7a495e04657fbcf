"""bapp-decide: looks through the runner, decided comparisons frozen, a second run computes nothing."""

from __future__ import annotations

import json

import pytest

from bapp import verdicts
from bapp.figures import decide

TINY = ["experiment=fig3", "rounds=3", "grid.rows=4", "grid.cols=4", "path_length=3", "trials=5",
        "decide.max_trials=10", "workers=1", "lethality=0.9"]


@pytest.mark.parametrize("args, line", [
    (["experiment=smoke"], "experiment=smoke: bapp-decide has no claims for it"),
    (["experiment=fig3", "decide.max_trials=3"], "decide.max_trials=3: must be an integer >= the first look (25)"),
    (["experiment=fig3", "decide.first_trials=0"], "decide.first_trials=0: must be null or an integer >= 1"),
    (["experiment=fig3", "report.margins.robots_lost=0"], "report.margins.robots_lost=0.0: must be a finite number > 0"),
    ([], "experiment: missing"),
    (["experiment=fig3", "planner=sig,tid"], "planner=sig,tid: the claims of experiment=fig3 compare planner random, sig"),
    # one atlas cell (the 72-cell sweep takes 15 s to compose, and the check is the same)
    (["experiment=atlas", "planner=tid", "world.failure_model=per_step", "robots.explorer_malfunction=0.1",
      "world.density=0.2", "belief.prior=0.5"], "(the preset's own; missing: random, sig, std_itp)"),
    (["experiment=fig5a", "team.explorers=3,15"], "team.explorers=3,15: the claims of experiment=fig5a compare"),
    (["experiment=fig5b", "team.explorers=15"], "missing: 3, 5, 7)"),
])
def test_bad_input_is_one_line_and_exit_2(args, line, capsys, tmp_path):
    assert decide.main([*args, f"results_dir={tmp_path}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bapp-decide: error: ") and line in err[0]


def test_decide_runs_looks_writes_verdicts_and_a_second_run_computes_nothing(tmp_path, capsys):
    args = [*TINY, f"results_dir={tmp_path / 'r'}", f"decide.out={tmp_path / 'out'}"]
    p = decide.plan(args)
    assert p.schedule.looks == (5, 10) and len(p.jobs) == 4  # 4 planners at one lethality
    calls = []

    def run(jobs, n, results_dir):
        calls.append((n, len(jobs)))
        return decide.run_trials(jobs, n, results_dir)

    doc = decide.decide_all(p, run=run)
    err = capsys.readouterr().err
    assert "look 1/2 at 5 trials:" in err and "comparisons still undecided" in err
    # the last look does not promise a next one: it says what a larger decide.max_trials would run
    last = next(line for line in err.splitlines() if "look 2/2" in line)
    assert "the last look: 4 of 4 configurations would go on with a larger decide.max_trials" in last, last
    on_disk = json.loads((tmp_path / "out" / "verdicts.json").read_text())
    assert on_disk == json.loads(json.dumps(doc))
    assert {e["claim"] for e in doc["entries"]} == set(decide.CLAIM_SETS["fig3"])
    for e in doc["entries"]:
        assert e["verdict"].startswith(("holds", "does not hold", "no difference larger than δ", "undecided",
                                        "missing data"))
        assert set(e["trials"].values()) <= {5, 10}
        for c in e["comparisons"]:
            assert {"estimate", "confidence_sequence95", "margin", "bound", "outcome", "n"} <= set(c)
    assert on_disk["format"] == decide.FORMAT and "at any number of trials" in on_disk["guarantee"]
    assert "## How often these verdicts are wrong" in (tmp_path / "out" / "REPORT.md").read_text()
    # the same command again: every trial is on disk, the runner is not asked for any
    before = {f.name for f in (tmp_path / "r").rglob("*.parquet")}
    calls.clear()
    again = decide.decide_all(decide.plan(args), run=run)
    assert {f.name for f in (tmp_path / "r").rglob("*.parquet")} == before
    assert [e["verdict"] for e in again["entries"]] == [e["verdict"] for e in doc["entries"]]
    assert calls == []  # the finished report holds: not even a look is replayed
    assert "already decided" in capsys.readouterr().err


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_a_finished_report_is_recomputed_when_what_it_depends_on_changed(tmp_path, monkeypatch):
    args = [*TINY, f"results_dir={tmp_path / 'r'}", f"decide.out={tmp_path / 'out'}"]
    first = decide.decide_all(decide.plan(args))
    assert first["complete"] and decide.finished(decide.plan(args)) == json.loads(json.dumps(first))
    looks = []
    real = decide.load_rows
    monkeypatch.setattr(decide, "load_rows", lambda *a, **k: looks.append(1) or real(*a, **k))
    # other margins: other verdicts, so the looks are replayed (on the trials on disk)
    other = decide.decide_all(decide.plan([*args, "report.margins.robots_lost=2"]))
    assert looks and other["margins"]["robots_lost"] == 2.0 and other["fingerprint"] != first["fingerprint"]
    looks.clear()
    # a trial it used is gone from disk: the looks run again and put it back
    victim = sorted((tmp_path / "r").rglob("part-*.parquet"))[0]
    victim.unlink()
    again = decide.decide_all(decide.plan([*args, "report.margins.robots_lost=2"]))
    assert looks and victim.parent.exists()
    assert [e["verdict"] for e in again["entries"]] == [e["verdict"] for e in other["entries"]]
    # the verdict code itself changed (here: its fingerprint)
    looks.clear()
    monkeypatch.setattr(decide, "fingerprint", lambda p: "another version of the code")
    decide.decide_all(decide.plan(args))
    assert looks


def test_a_decided_comparison_is_frozen_and_its_configurations_stop():
    from bapp import verdicts as v

    cell = decide.ClaimCell("tid_fastest", {}, None, lambda key, label: label)
    big = v.compare([0.5] * 30, 0.1, key="λ=0.9:auc_entropy:random-tid", bound=1.0)
    noisy = v.compare([0.5, -0.4, 0.3, -0.2, 0.1, 0.0] * 5, 0.1, key="λ=0.9:auc_entropy:sig-tid", bound=1.0)

    class C:
        requirements = [v.Requirement(big.key, (big,)), v.Requirement(noisy.key, (noisy,))]

    decide.update(cell, C)
    assert cell.decided == {big.key: v.BETTER + v.MORE}
    assert decide.needed([cell]) == {"sig", "tid"}
    first = cell.frozen[big.key]
    # a later look with other numbers for the decided comparison does not move it
    flipped = v.compare([-0.5] * 30, 0.1, key=big.key, bound=1.0)

    class D:
        requirements = [v.Requirement(big.key, (flipped,)), v.Requirement(noisy.key, (noisy,))]

    decide.update(cell, D)
    assert cell.decided[big.key] == v.BETTER + v.MORE and cell.frozen[big.key] is first


def test_a_comparison_no_trial_measures_runs_no_more_trials_and_stays_undecided():
    from bapp import verdicts as v

    cell = decide.ClaimCell("scaling", {}, None, lambda key, label: label)
    never = v.compare([], 2.0, key="rounds_to_half:3-15", bound=40.0)  # no paired trial
    assert never.n == 0

    class C:
        requirements = [v.Requirement(never.key, (never,))]

    decide.update(cell, C)
    assert cell.decided == {} and cell.unmeasured == {never.key}
    assert cell.decision.verdict == v.MISSING
    assert decide.needed([cell]) == set()
    assert decide.undecided_count([cell]) == (1, 1, 1)
    # some trials reach it at a later look: it is measured, and its configurations continue
    some = v.compare([3.0, -1.0, 2.0], 2.0, key=never.key, bound=40.0)

    class D:
        requirements = [v.Requirement(some.key, (some,))]

    decide.update(cell, D)
    assert cell.unmeasured == set() and decide.needed([cell]) == {"3", "15"}


def test_groups_cover_exactly_the_active_configurations():
    from types import SimpleNamespace as S

    jobs = [S(lines=["experiment=fig3", f"planner={p}", f"lethality={lam}", "trials=5"])
            for p in ("a", "b", "c") for lam in (0.7, 0.9)]
    assert decide._groups(jobs) == [["experiment=fig3", "lethality=0.7,0.9", "planner=a,b,c"]]
    # the lethalities in another order for one planner: still one command
    mixed = [jobs[1], jobs[0], *jobs[2:]]
    assert decide._groups(mixed) == [["experiment=fig3", "lethality=0.7,0.9", "planner=a,b,c"]]
    two = decide._groups([jobs[0], jobs[3]])  # (a, 0.7) and (b, 0.9): not a product
    assert sorted(map(sorted, two)) == [["experiment=fig3", "lethality=0.7", "planner=a"],
                                        ["experiment=fig3", "lethality=0.9", "planner=b"]]


def test_the_report_states_how_often_the_verdicts_are_wrong():
    cal = {"format": decide.FORMAT, "engine": decide.engine_id(), "reps": 2130, "passed": True, "rows": [
        {"family": "discrete", "rule": "fixed 25", "error": "false worse", "count": 28, "reps": 2130,
         "rate": 28 / 2130, "low": 0.0088, "high": 0.0189, "nominal": 0.025, "passed": True}]}
    lines = "\n".join(decide.calibration_lines(cal))
    assert "| discrete | fixed 25 | false worse | 28 of 2130 | 1.31 % [0.88, 1.89] | 2.5 % | pass |" in lines
    assert "make calibrate" in "\n".join(decide.calibration_lines(None))
    fdr = {"family": "every cell at 0", "cells": 24, "reps": 200, "q": 0.05, "fdr": 0.001, "se": 0.0007,
           "kept_share": 0.02, "passed": True}
    text = "\n".join(decide.calibration_lines(dict(cal, across_cells=[fdr])))
    assert "24 cells, every cell at 0, 200 runs: a false discovery rate of 0.10 % (± 0.07) against q = 5 %" in text
    # a table measured on another version of the engine is not shown beside these verdicts
    stale = "\n".join(decide.calibration_lines(dict(cal, engine="0" * 16)))
    assert "another version of the verdict engine" in stale and "28 of 2130" not in stale


@pytest.mark.slow
def test_fig5a_with_too_few_rounds_stops_after_one_look_and_says_why(tmp_path, capsys):
    # 2 rounds of 3 steps on 8x8: no team gets its map to half its entropy
    args = ["experiment=fig5a", "rounds=2", "grid.rows=8", "grid.cols=8", "path_length=3", "trials=5",
            "decide.max_trials=20", "workers=1", f"results_dir={tmp_path / 'r'}", f"decide.out={tmp_path / 'out'}"]
    looks = []

    def run(jobs, n, results_dir):
        looks.append(n)
        return decide.run_trials(jobs, n, results_dir)

    doc = decide.decide_all(decide.plan(args), run=run)
    assert looks == [5]
    (e,) = doc["entries"]
    # no paired trial has the metric: the claim reads missing data (no verdict), and no more trials run
    assert e["verdict"] == verdicts.MISSING and [c["measurable"] for c in e["comparisons"]] == [False]
    assert "not measurable" in capsys.readouterr().err
    assert "missing data: not measurable" in (tmp_path / "out" / "REPORT.md").read_text()


def test_an_unwritable_report_folder_is_refused_before_any_trial(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    for out in (blocker, blocker / "sub"):
        assert decide.main(["experiment=fig3", f"results_dir={tmp_path / 'r'}", f"decide.out={out}"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"bapp-decide: error: decide.out='{out}'")
    assert not (tmp_path / "r").exists()  # no trial ran


def test_a_report_that_cannot_be_written_after_a_look_is_one_line_and_exit_1(tmp_path, capsys, monkeypatch):
    import errno

    from bapp.run import store

    def full(path, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    args = [*TINY, "decide.max_trials=5", f"results_dir={tmp_path / 'r'}", f"decide.out={tmp_path / 'out'}"]
    assert decide.main(args) == 0  # the trials on disk: the runner writes nothing the second time
    capsys.readouterr()
    monkeypatch.setattr(store, "write_json_atomic", full)
    assert decide.main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (f"bapp-decide: error: decide.out='{tmp_path / 'out'}': cannot write the report "
                       "(No space left on device); finished trials are kept; run the same command again")
    assert not any("Traceback" in line for line in err)


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_the_runner_in_process_writes_the_rows_bapp_run_writes(tmp_path, capsys):
    """Under the basic launcher the looks call bapp.run.runner.run here; through bapp-run -m (any
    other launcher) the same trials give the same rows and the same verdicts."""
    from bapp import results

    docs, rows = [], []
    for local in (True, False):
        args = [*TINY, f"results_dir={tmp_path / str(local) / 'r'}", f"decide.out={tmp_path / str(local) / 'out'}"]
        p = decide.plan(args)
        assert p.local  # the default launcher
        p.local = local
        docs.append(decide.decide_all(p))
        df = results.load(tmp_path / str(local) / "r", strict=True)
        rows.append(df.sort_values(["config_hash", "trial", "round", "robot"]).reset_index(drop=True))
    assert len(rows[0]) > 0
    import pandas.testing as pdt

    pdt.assert_frame_equal(rows[0], rows[1])
    assert docs[0]["entries"] == docs[1]["entries"]


def test_prior_labels_are_the_atlas_labels_computed_once_per_value():
    """The looks label the atlas's prior column once per distinct value, as the atlas labels
    each row: floats as %g, names as they are, a missing value as '?'."""
    import math

    import pandas as pd

    from bapp.figures.atlas import _prior_label

    col = [0.1, "ring", 0.30000000000000004, float("nan"), None, 0.1, "ring", 0.5]
    df = pd.DataFrame({"prior": pd.Series(col, dtype=object), "x": range(len(col))})
    got = decide._prior_labels(df)
    assert list(got["prior"]) == [_prior_label(v) for v in col] == ["0.1", "ring", "0.3", "?", "?", "0.1", "ring", "0.5"]
    assert list(got["x"]) == list(range(len(col)))
    floats = pd.DataFrame({"prior": [0.1, math.nan, 0.25]})
    assert list(decide._prior_labels(floats)["prior"]) == ["0.1", "?", "0.25"]
    labelled = decide._prior_labels(df)
    assert decide._prior_labels(labelled) is labelled  # already labels: left as it is


def test_a_verdicts_file_of_the_old_engine_is_not_reused(tmp_path, capsys):
    args = [*TINY, f"results_dir={tmp_path / 'r'}", f"decide.out={tmp_path / 'out'}"]
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "verdicts.json").write_text(json.dumps({"complete": True, "spending": "obf"}))
    assert decide.finished(decide.plan(args)) is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "older verdict engine" in err[0] and "not reused" in err[0]


def test_the_learned_planner_in_a_fig3_sweep_adds_its_claim_and_only_there():
    class Job:
        def __init__(self, planner):
            self.resolved = {"planner": {"name": planner}}

    paper = [Job(p) for p in ("random", "std_itp", "sig", "tid")]
    assert decide.claims_of("fig3", paper) == decide.CLAIM_SETS["fig3"]
    assert decide.claims_of("fig3", [*paper, Job("learned")]) == (*decide.CLAIM_SETS["fig3"], "learned_beats")
    assert decide.claims_of("atlas", [*paper, Job("learned")])[-1] == "learned_beats"
    assert decide.claims_of("fig5a", [Job("learned")]) == ("scaling",)


def test_the_report_of_a_sweep_with_the_learned_planner_says_so_in_its_title():
    entry = {"claim": "learned_beats", "setting": {}, "trials": {"h": 5}, "comparisons": [], "verdict": "undecided",
             "verdict_fixed": "undecided"}
    doc = {"experiment": "fig3", "entries": [entry], "margins": {}, "guarantee": "g", "looks": [5], "looks_run": 1,
           "trials_total": 5, "configurations": 1, "seconds": 1.0, "complete": True}
    assert decide.render(doc, None).splitlines()[0] == "# Decided verdicts: fig3, with planner=learned"
    doc["entries"] = [dict(entry, claim="tid_fastest")]
    assert decide.render(doc, None).splitlines()[0] == "# Decided verdicts: fig3"


def test_a_decided_atlas_cell_runs_on_until_e_bh_keeps_it_and_then_stops():
    """e-BH across 4 cells (12 statements, at most 8 of them false) keeps 3 verdicts only at
    e >= 8 / (0.05 * 3) = 53.3. Three cells decided alone at e = 52 (15 trials) are not kept yet
    (the fourth, on noise, is undecided), so their configurations keep running; at 16 trials their
    wealth is 76, e-BH keeps all three, and they stop with that e-value frozen."""
    from bapp import verdicts as v

    cells = [decide.ClaimCell("tid_fastest", {"prior": i}, None, lambda key, label, i=i: f"{label}{i}", ebh=True)
             for i in range(4)]

    def look(n, x=0.5):
        for i, cell in enumerate(cells):
            d = [x] * n if i < 3 else [0.5, -0.5] * (n // 2) + [0.5] * (n % 2)
            c = v.compare(d, 0.1, key="λ=0.9:auc_entropy:sig-tid", bound=1.0)

            class C:
                requirements = [v.Requirement(c.key, (c,))]

            decide.update(cell, C)
        return decide.keep(cells)

    assert look(15) == 0
    assert all(decide.decided(c) and not c.kept for c in cells[:3]) and not decide.decided(cells[3])
    assert cells[0].running_e[0] == pytest.approx(52.16, abs=0.01)
    assert decide.needed(cells) == {f"{p}{i}" for i in range(4) for p in ("sig", "tid")}
    assert decide.across_cells(cells).decided == 0
    assert look(16) == 3
    assert decide.needed(cells) == {"sig3", "tid3"} and decide.across_cells(cells).decided == 3
    frozen = cells[0].family_e
    assert frozen[0] == pytest.approx(75.63, abs=0.01) and frozen[1:] == (cells[0].running_e[1:])
    look(16, x=0.0)  # later rows of these configurations (run for another claim) move nothing
    assert cells[0].family_e == frozen and decide.across_cells(cells).decided == 3


def test_a_claim_stuck_with_every_comparison_decided_runs_its_within_margin_comparisons_on():
    """TID better than two rivals and equivalent to the third: at 34 trials the tie is decided on
    its own (p 0.046 <= 0.05) but the claim needs 3 x p <= 0.05. Only the tie's configurations run
    on; at 50 trials (p 0.010) the claim reads no difference in one of its advantages, and that
    verdict stays although the later rows are not even decisive."""
    from bapp import verdicts as v

    cell = decide.ClaimCell("tid_fastest", {}, None, lambda key, label: label)

    def look(n, tie):
        comps = [v.compare([0.5] * n, 0.1, key="λ=0.9:auc_entropy:random-tid", bound=1.0),
                 v.compare([0.5] * n, 0.1, key="λ=0.9:auc_entropy:std_itp-tid", bound=1.0),
                 v.compare(tie, 0.1, key="λ=0.9:auc_entropy:sig-tid", bound=1.0)]

        class C:
            requirements = [v.Requirement(c.key, (c,)) for c in comps]

        decide.update(cell, C)

    look(34, [0.0] * 34)
    assert set(cell.decided.values()) == {v.BETTER + v.MORE, v.EQUIVALENT}
    assert cell.decision.verdict == v.UNDECIDED_CLAIM and decide.stuck(cell)
    assert decide.needed([cell]) == {"sig", "tid"}
    look(50, [0.0] * 50)
    assert cell.decision.verdict == v.NO_DIFFERENCE + v.SHORT and not decide.stuck(cell)
    assert decide.needed([cell]) == set()
    look(60, [0.0] * 50 + [0.9] * 10)
    assert cell.decision.verdict == v.NO_DIFFERENCE + v.SHORT


def test_a_cells_setting_reads_in_the_atlas_axes_order_whatever_the_stored_order():
    # verdicts.json stores settings with sorted keys; a report rewritten from it keeps the axes' order
    stored = {"density": 0.2, "explorer_malfunction": 0.03, "failure_model": "per_step", "lethality": 0.7,
              "prior": "0.5"}
    assert decide.setting_text(stored, "atlas") == ("failure_model = per_step, explorer_malfunction = 0.03, "
                                                    "density = 0.2, prior = 0.5, lethality = 0.7")
    assert decide.setting_text({"lethality": 0.9, "b": 1}, "atlas") == "lethality = 0.9, b = 1"
    assert decide.setting_text({}, "fig3") == ""
