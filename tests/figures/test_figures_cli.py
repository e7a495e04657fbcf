"""bapp-figures end to end on synthetic Parquet results (no runner, no simulation)."""

from __future__ import annotations

import pytest

from bapp.figures import cli
from figures_helpers import fig3_frame


def _write(df, root):
    for h, part in df.groupby("config_hash"):
        d = root / str(h)
        d.mkdir(parents=True)
        part.to_parquet(d / "part-000000.parquet", index=False)


def test_no_run_draws_from_disk_and_writes_the_report(tmp_path):
    _write(fig3_frame(trials=40, rounds=30), tmp_path / "results")  # 40 x 30: enough for a betting test
    out = tmp_path / "figs"
    rc = cli.main(["--no-run", "--all-rows", "--only", "fig3", "--out", str(out), "--results", str(tmp_path / "results")])
    assert rc == 0
    assert (out / "fig3.png").exists() and (out / "fig3.pdf").exists()
    text = (out / "REPORT.md").read_text()
    assert "BAPP-TID reduces entropy fastest: **holds**" in text
    assert "robots lost 1" in text and "Guarantee:" in text  # the margins from conf/, and what they promise
    first = (out / "fig3.png").read_bytes()
    cli.main(["--no-run", "--all-rows", "--only", "fig3", "--out", str(out), "--results", str(tmp_path / "results")])
    assert (out / "fig3.png").read_bytes() == first
    assert (out / "REPORT.md").read_text() == text


def test_missing_cell_is_reported_and_fails_the_command(tmp_path, capsys):
    df = fig3_frame(trials=3, rounds=5)
    _write(df[df.planner != "random"], tmp_path / "results")
    rc = cli.main(["--no-run", "--all-rows", "--only", "fig3", "--out", str(tmp_path / "f"), "--results", str(tmp_path / "results")])
    assert rc == 1
    assert "planner='random'" in capsys.readouterr().err
    assert "planner='random'" in (tmp_path / "f" / "REPORT.md").read_text()


def test_unknown_figure_is_refused(tmp_path):
    with pytest.raises(SystemExit):
        cli.main(["--no-run", "--all-rows", "--only", "fig9", "--out", str(tmp_path)])


def test_config_columns_come_from_the_manifests(tmp_path):
    from bapp.model.config import MissionConfig
    from bapp.figures.data import attach_config
    from bapp.run.store import write_manifest

    df = fig3_frame(trials=1, rounds=2)
    hashes = sorted(df.config_hash.unique())
    cfg = MissionConfig.from_dict({"world": {"density": 0.3}, "planner": {"name": "tid", "alphas": [1.0]}}).to_dict()
    write_manifest(tmp_path, hashes[0], {"config_hash": hashes[0], "mission": cfg})
    out = attach_config(df, tmp_path, ["density", "alphas", "hifi_pool"])
    first = out[out.config_hash == hashes[0]].iloc[0]
    assert first.density == 0.3 and first.alphas == "1" and first.hifi_pool == 20
    assert out[out.config_hash == hashes[1]]["density"].isna().all()  # no manifest: NaN


def test_sensitivity_and_ablation_sections_reach_the_report(tmp_path):
    import pandas as pd

    from test_figures import _abl_frame, _sens_frame

    _write(pd.concat([_sens_frame(), _abl_frame()], ignore_index=True), tmp_path / "results")
    out = tmp_path / "figs"
    rc = cli.main(["--no-run", "--all-rows", "--only", "sensitivity,ablation", "--out", str(out), "--results", str(tmp_path / "results")])
    assert rc == 0
    text = (out / "REPORT.md").read_text()
    assert "## Sensitivity" in text and "## Ablation" in text
    assert (out / "sensitivity.png").exists() and (out / "ablation.png").exists()


def test_only_the_current_configs_rows_are_read(tmp_path):
    """Rows of a hash the current presets do not compute (here: synthetic ones) are ignored."""
    _write(fig3_frame(trials=5, rounds=4), tmp_path / "results")
    rc = cli.main(["--no-run", "--only", "fig3", "--out", str(tmp_path / "f"), "--results", str(tmp_path / "results")])
    assert rc == 1  # nothing of the current fig3 configs is on disk
    assert "no results for the cell" in (tmp_path / "f" / "REPORT.md").read_text()


def test_expected_hashes_follow_the_overrides(tmp_path):
    full = cli.expected(["fig3"], tmp_path, False, [])
    quick = cli.expected(["fig3"], tmp_path, True, [])
    assert len(full) == len(quick) == 8 and not set(full) & set(quick)
    assert {j["trials"] for j in full.values()} == {25} and {j["trials"] for j in quick.values()} == {3}


def test_on_demand_figures_join_the_default_report_only_when_their_trials_are_on_disk(tmp_path, monkeypatch):
    from bapp.figures import registry
    import bapp.run.store
    from bapp.run.store import write_manifest

    drawn = []
    results = tmp_path / "results"
    results.mkdir()
    spec = registry.FigureSpec("extra_demo", lambda ctx: drawn.append(ctx.df), presets=("demo_preset",),
                               section=lambda r, ctx: ["", "## Demo section"], on_demand=True)
    plain = registry.FigureSpec("plain_demo", lambda ctx: None, presets=("plain_preset",))
    monkeypatch.setattr(cli, "figures", lambda: [plain, spec])  # only the two demo figures are registered
    jobs = {"demo_preset": {"feedfacefeedface": {"trials": 2}}, "plain_preset": {"0123456789abcdef": {"trials": 2}}}
    monkeypatch.setattr(cli, "expected", lambda presets, *a: {h: j for p in presets for h, j in jobs[p].items()})
    monkeypatch.setattr(cli, "load_expected", lambda *a: fig3_frame(trials=2, rounds=3))
    ran = []
    monkeypatch.setattr(cli, "produce", lambda presets, *a, **k: ran.append(list(presets)))

    def run():
        assert cli.main(["--out", str(tmp_path / "figs"), "--results", str(results)]) == 0
        return (tmp_path / "figs" / "REPORT.md").read_text()

    text = run()  # nothing on disk: listed as not in the report, not drawn
    assert not drawn and "## Not in this report" in text and "`extra_demo` (presets demo_preset): no trials on disk" in text
    stored = {"feedfacefeedface": {0}}  # trials on disk, as the runner's done_trials reports them
    monkeypatch.setattr(bapp.run.store, "done_trials", lambda root, h: stored.get(h, set()))
    write_manifest(results, "feedfacefeedface", {"config_hash": "feedfacefeedface", "config": {"experiment": "demo_preset"}})
    text = run()  # 1 of 2 trials: still not complete
    assert not drawn and "0 of 1 configurations complete on disk" in text
    stored["feedfacefeedface"] = {0, 1}
    text = run()  # complete: drawn from disk, and its section is in the report
    assert len(drawn) == 1 and "## Demo section" in text and "Not in this report" not in text
    assert ran == [["plain_preset"]] * 3  # the on-demand preset is read from disk, never run


def test_a_runner_failure_ends_bapp_figures_with_its_exit_code_in_one_line(tmp_path, capsys):
    rc = cli.main(["--only", "fig3", "--out", str(tmp_path / "f"), "--results", str(tmp_path / "r"), "planner.beam_width=-1"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    # refused before any trial, in one line that names the key, the value and what is allowed
    assert ("bapp-figures: error: experiment=fig3: planner.beam_width=-1: unknown key for "
            "planner random; allowed: name") in err.splitlines()
    assert not (tmp_path / "f" / "REPORT.md").exists()  # nothing drawn from a sweep that did not run


@pytest.mark.parametrize("sub", ["", pytest.param("1", marks=pytest.mark.slow)])
def test_failed_trials_end_bapp_figures_with_the_runners_exit_code_and_draw_nothing(tmp_path, capsys, monkeypatch, sub):
    """A trial that raises: exit 1 and one line, through either path (in this process under the
    basic launcher; through bapp-run -m under any other, which BAPP_SUBPROCESS=1 forces)."""
    from conftest import fake_spec, fake_trial_raising, subprocess_env

    monkeypatch.setenv("BAPP_SUBPROCESS", sub)
    monkeypatch.setenv("PYTHONPATH", subprocess_env()["PYTHONPATH"])  # the fake, importable in bapp-run
    rc = cli.main(["--only", "fig3", "--out", str(tmp_path / "f"), "--results", str(tmp_path / "r"), "trials=2",
                   "lethality=0.9", "workers=1", f"runner.trial_fn={fake_spec(fake_trial_raising)}"])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err, err
    assert "bapp-figures: error: the runner failed (exit 1) on: -m +experiment=fig3" in err
    assert not (tmp_path / "f" / "REPORT.md").exists()


def test_rows_of_another_model_version_refuse_the_whole_preset_before_any_job(tmp_path, capsys, monkeypatch):
    """In process, the preset's results folders are checked before its first job, as bapp-run
    checks a sweep: one line, exit 2, and not one more trial of any configuration."""
    import bapp
    from bapp.run import provenance, runner
    from bapp import results
    from conftest import fake_spec, fake_trial

    args = ["--only", "fig3", "--out", str(tmp_path / "f"), "--results", str(tmp_path / "r"), "lethality=0.9",
            "workers=1", f"runner.trial_fn={fake_spec(fake_trial)}"]
    from bapp.figures.data import run_experiment

    run_experiment("fig3", tmp_path / "r", [*args[6:], "trials=2"], quiet=True)
    before = sorted(p.name for p in (tmp_path / "r").rglob("part-*.parquet"))
    assert len(before) == 4  # one chunk per planner
    capsys.readouterr()
    for mod in (runner, provenance):
        monkeypatch.setattr(mod, "MODEL_VERSION", bapp.MODEL_VERSION + 1)
    assert cli.main([*args, "trials=3"]) == 2
    err = capsys.readouterr().err
    line = [x for x in err.splitlines() if x.startswith("bapp-figures: error:")]
    assert len(line) == 1 and "experiment=fig3:" in line[0] and "model version" in line[0], err
    assert sorted(p.name for p in (tmp_path / "r").rglob("part-*.parquet")) == before
    assert set(results.load(tmp_path / "r")["trial"]) == {0, 1}


def test_each_preset_run_reports_its_wall_time_and_a_failed_one_does_not(tmp_path, capsys, monkeypatch):
    """bapp-figures says how long each preset's trials took (so a slow make figures names the
    preset it spent its time on), once, after the runner finished; a preset the runner refuses
    gets its error and no time."""
    import time

    import bapp
    from bapp.run import provenance, runner
    from bapp.figures.data import RunnerFailed, run_experiment
    from conftest import fake_spec, fake_trial

    over = ["lethality=0.9", "workers=1", f"runner.trial_fn={fake_spec(fake_trial)}", "trials=2"]
    t = time.perf_counter()
    run_experiment("fig3", tmp_path / "r", over, quiet=True)
    wall = time.perf_counter() - t
    lines = [x for x in capsys.readouterr().err.splitlines() if "trials done in" in x]
    assert len(lines) == 1 and lines[0].startswith("[bapp-figures] experiment=fig3: trials done in "), lines
    assert 0.0 <= float(lines[0].rsplit(" in ", 1)[1].removesuffix(" s")) <= wall + 0.05
    for mod in (runner, provenance):
        monkeypatch.setattr(mod, "MODEL_VERSION", bapp.MODEL_VERSION + 1)
    with pytest.raises(RunnerFailed):
        run_experiment("fig3", tmp_path / "r", over[:-1] + ["trials=3"], quiet=True)
    assert "trials done in" not in capsys.readouterr().err


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_the_presets_run_in_process_give_the_rows_bapp_run_gives(tmp_path, monkeypatch):
    """bapp-figures runs a preset's jobs in its own process under the basic launcher; through
    bapp-run -m (any other launcher) the same trials give the same rows."""
    from bapp import results
    from bapp.figures.data import run_experiment

    rows = []
    for sub in ("", "1"):
        monkeypatch.setenv("BAPP_SUBPROCESS", sub)
        res = tmp_path / (sub or "here")
        run_experiment("fig3", res, ["trials=2", "rounds=3", "lethality=0.9", "workers=1"], quiet=True)
        df = results.load(res, strict=True)
        rows.append(df.sort_values(["config_hash", "trial", "round", "robot"]).reset_index(drop=True))
    assert len(rows[0]) == 4 * 2 * 3  # four planners, two trials, three rounds of one robot
    import pandas.testing as pdt

    pdt.assert_frame_equal(rows[0], rows[1])


def test_the_note_of_a_missing_on_demand_figure_names_the_command_of_the_scale(tmp_path):
    from bapp.figures import registry

    spec = registry.FigureSpec("atlas", lambda ctx: None, presets=("atlas",), on_demand=True)
    assert cli.on_disk(spec, tmp_path / "none", False, []) == (
        False, "`atlas` (presets atlas): no trials on disk; `make atlas` runs them, and the next `bapp-figures` then includes it")
    done, note = cli.on_disk(spec, tmp_path / "none", True, [])
    assert not done and "`bapp-figures --quick --only atlas` runs them" in note


def test_no_run_on_a_results_folder_that_does_not_exist_is_one_line(tmp_path, capsys):
    rc = cli.main(["--no-run", "--only", "fig3,tuned", "--out", str(tmp_path / "f"), "--results", str(tmp_path / "nope")])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err
    assert f"bapp-figures: error: --results '{tmp_path / 'nope'}' does not exist" in err


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_bapp_figures_composes_each_preset_once_and_reads_the_hashes_it_ran(tmp_path, monkeypatch):
    """A preset's jobs are composed to run them and again to know which config hashes to read
    (about 8 s of Hydra for the default presets): inside bapp-figures the second time reuses
    the first. Outside it, and for a call that checks the folders, Hydra composes anew."""
    from bapp import results
    from bapp.run import sweep
    from conftest import fake_spec, fake_trial

    calls = []
    real = sweep._compose_jobs

    def counting(argv, check_dirs):
        calls.append((tuple(argv), check_dirs))
        return real(argv, check_dirs)

    monkeypatch.setattr(sweep, "_compose_jobs", counting)
    over = ["workers=1", f"runner.trial_fn={fake_spec(fake_trial)}", "trials=2"]
    out, res = tmp_path / "f", tmp_path / "r"
    assert cli.main(["--only", "fig3", "--out", str(out), "--results", str(res), *over]) == 0
    assert len(calls) == 1 and calls[0][1] is False, calls
    ran = set(results.load(res)["config_hash"])
    argv = list(calls[0][0])
    assert set(sweep.expected_hashes(argv)) == ran  # composed afresh, outside the block
    assert len(calls) == 2
    with sweep.composed_once():
        first = sweep.compose_jobs(argv, every=True, check_dirs=False)
        again = sweep.compose_jobs(argv, every=True, check_dirs=False)
        sweep.compose_jobs(argv, every=True)  # checks the folders: never from the memo
    assert len(calls) == 4
    assert [j.config_hash for j in again.jobs] == [j.config_hash for j in first.jobs]
    assert again.jobs is not first.jobs  # a caller's list is its own
    assert "fig3" in (out / "REPORT.md").read_text()
