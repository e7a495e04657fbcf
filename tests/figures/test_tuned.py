"""The tuned-constants section: tuned rows replace SIG's and TID's, paired on the same trials."""

from __future__ import annotations

import pandas as pd
import pytest

from bapp.figures import report, tuned
from bapp.figures.data import MissingDataError
from figures_helpers import make_rows

RATES = {"random": 0.01, "std_itp": 0.02, "sig": 0.03, "tid": 0.03}
LOSSES = {"random": 0.8, "std_itp": 0.6, "sig": 0.5, "tid": 0.5}


def _frame(experiment, planners, rates, seed_column=0, trials=40, rounds=20, noise=0, **constants):
    rows = []
    for i, p in enumerate(planners):
        for j, lam in enumerate((0.7, 0.9)):
            rows += make_rows(experiment, trials=trials, rounds=rounds, rate=rates[p], loss_rate=LOSSES[p],
                              seed=100 * i + j + noise, planner=p, lethality=lam,
                              rows=10, cols=10, path_length=15, **constants.get(p, {}))
    df = pd.DataFrame(rows)
    df["seed"] = seed_column  # one seed per experiment: trial i = the same hazard map in both
    return df


def _data(tuned_rates, seed_column=0, noise=7):
    base = _frame("fig3", list(RATES), RATES)
    # SIG and TID are planners 2 and 3 of RATES, 0 and 1 here: the +200 gives them the same
    # noise seeds as in fig3, so with noise=0 and the same rates the tuned
    # rows repeat the paper-constant rows exactly (the planners make the same decisions)
    t = _frame(tuned.TUNED, ["sig", "tid"], tuned_rates, seed_column, noise=noise + 200,
               sig={"alpha_min": 0.9, "alpha_max": 2.0, "epsilon": 0.25},
               tid={"theta_early": 0.02, "eps_max": 0.005, "kappa": 3e-5, "tau": 4})
    return pd.concat([base, t], ignore_index=True)


def test_tuned_rows_replace_sig_and_tid_and_keep_the_baselines():
    df = _data({"sig": 0.03, "tid": 0.2})
    out = tuned.tuned_frame(df)
    assert set(out["experiment"]) == {"fig3"}
    for p in ("random", "std_itp"):  # the baselines' rows are the fig3 rows, untouched
        pd.testing.assert_frame_equal(out[out.planner == p].reset_index(drop=True)[df.columns.drop("experiment")],
                                      df[(df.experiment == "fig3") & (df.planner == p)].reset_index(drop=True)[df.columns.drop("experiment")],
                                      check_dtype=False)
    for p in ("sig", "tid"):  # SIG's and TID's come from fig3_tuned only
        assert set(out[out.planner == p]["config_hash"]) == set(df[(df.experiment == tuned.TUNED) & (df.planner == p)]["config_hash"])


def test_a_tuned_planner_that_wins_moves_the_verdict_and_the_section_says_so():
    df = _data({"sig": 0.03, "tid": 0.2})  # tuned TID reduces entropy far faster than every planner
    result = tuned.compare(df)
    verdicts = {t: (a, b) for t, a, b in result["verdicts"]}
    paper, now = verdicts[report.TITLES["tid_fastest"]]
    assert paper == report.INCONCLUSIVE  # TID tied with SIG under the paper constants
    assert now == report.HOLDS
    text = "\n".join(tuned.report_section(result))
    assert "Tuning changes the verdict of: " + report.TITLES["tid_fastest"] in text
    assert "held out" in text and "not held out" not in text
    tid_rows = [l for l in text.splitlines() if l.startswith("| BAPP-TID | 0.7 |")]
    assert len(tid_rows) == 1 and "tuned better" in tid_rows[0]
    assert "theta_early = 0.02" in tid_rows[0] and "kappa = 3e-05" in tid_rows[0] and "tau = 4" in tid_rows[0]


def test_tuned_constants_that_change_nothing_leave_every_verdict():
    df = _data(dict(RATES), noise=0)
    result = tuned.compare(df)
    assert all(a == b for _, a, b in result["verdicts"])
    assert "Tuning changes no verdict." in "\n".join(tuned.report_section(result))


def test_scoring_on_the_tuning_seed_is_called_out():
    seeds = tuned.tuning_seeds()
    assert seeds == {"sig": 1000, "tid": 1000}  # the tune presets' seeds
    df = _data({"sig": 0.03, "tid": 0.03}, seed_column=1000)
    df.loc[df.experiment == "fig3", "seed"] = 1000
    assert "**not held out" in "\n".join(tuned.report_section(tuned.compare(df)))


def test_unpaired_experiments_are_refused():
    df = _data({"sig": 0.03, "tid": 0.03}, seed_column=5)
    with pytest.raises(MissingDataError, match=r"differ in seed \(\[0\] vs \[5\]\)"):
        tuned.tuned_frame(df)
    with pytest.raises(MissingDataError, match="experiment='fig3_tuned'"):
        tuned.tuned_frame(df[df.experiment == "fig3"])


def test_the_tuned_preset_pairs_with_fig3_and_differs_only_in_the_constants():
    from bapp.run.sweep import compose_jobs

    fig3 = {(j.mission.planner.name, j.mission.lethality): j for j in compose_jobs(["-m", "experiment=fig3"]).jobs}
    jobs = compose_jobs(["-m", "experiment=fig3_tuned"]).jobs
    assert sorted((j.mission.planner.name, j.mission.lethality) for j in jobs) == [
        ("sig", 0.7), ("sig", 0.9), ("tid", 0.7), ("tid", 0.9)]
    for j in jobs:
        ref = fig3[(j.mission.planner.name, j.mission.lethality)]
        assert (j.seed, j.trials) == (ref.seed, ref.trials) == (0, 25)
        a, b = j.mission.to_dict(), ref.mission.to_dict()
        assert a.pop("experiment") == "fig3_tuned" and b.pop("experiment") == "fig3"
        pa, pb = a.pop("planner"), b.pop("planner")
        assert a == b  # world, grid, team, robots, rounds: the fig3 setting
        changed = {k for k in pa if pa[k] != pb[k]}
        assert changed and changed <= set(tuned.CONSTANTS[j.mission.planner.name])


@pytest.mark.parametrize("arg", ["tuned=tid_09", "+tuned=tid_09"])
def test_a_tuned_option_sets_planner_lethality_and_the_studys_constants(arg):
    from omegaconf import OmegaConf

    from bapp.run.sweep import compose_jobs

    (job,) = compose_jobs([arg, "results_dir=/tmp/unused"], check_dirs=False).jobs
    m = job.mission
    written = OmegaConf.load(tuned.Path(tuned.__file__).resolve().parents[2] / "conf" / "tuned" / "tid_09.yaml")
    assert (m.planner.name, m.lethality) == ("tid", 0.9)
    assert {k: getattr(m.planner, k) for k in tuned.CONSTANTS["tid"]} == dict(written.planner)


def test_tuned_yaml_round_trips_the_studys_best_constants(tmp_path):
    best = {"planner.theta_early": 0.016447849894736827, "planner.eps_max": 0.0033518698953167187,
            "planner.kappa": 6.454054127412485e-05, "planner.tau": 2}
    study = tmp_path / "tid-0.9"
    study.mkdir()
    (study / "optimization_results.yaml").write_text(
        "name: optuna\nbest_params:\n" + "".join(f"  {k}: {v!r}\n" for k, v in best.items()) + "best_value: 1.73\n")
    (f,) = tuned.write_tuned_configs([study], tmp_path)
    assert f.name == "tid_09.yaml"
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(f)
    # written as the runner uses them: 12 significant digits (bapp.run.sweep._tidy_floats)
    assert cfg.lethality == 0.9 and {f"planner.{k}": v for k, v in cfg.planner.items()} == {
        k: (v if isinstance(v, int) else float(f"{v:.12g}")) for k, v in best.items()}
    assert "override /planner: tid" in f.read_text()


def test_without_the_tune_presets_the_section_does_not_claim_held_out_trials(monkeypatch):
    monkeypatch.setattr(tuned, "tuning_seeds", lambda: {})
    text = "\n".join(tuned.report_section(tuned.compare(_data({"sig": 0.03, "tid": 0.03}))))
    assert "whether these trials are held out is not checked" in text and "(held out)" not in text


def test_the_tune_presets_are_found_through_the_config_package():
    assert (tuned.conf_dir() / "experiment" / "tune_sig.yaml").is_file()
    assert (tuned.conf_dir() / "tuned" / "tid_07.yaml").is_file()
