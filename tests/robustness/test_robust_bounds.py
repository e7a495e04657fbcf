"""Resource bounds and validate-before-write (issue 21, items 2 and 3).

Facts tested: worker processes, planning threads and the memory of the beam search and of
the joint belief are bounded, and a command beyond a bound is refused in one line naming the
key, the value and what is allowed (exit 2) before any trial; a refused command -- a single
run or any job of a multirun -- leaves nothing on disk (no results_dir, manifest, lock or
Hydra run folder); whether a key is valid does not depend on the trials already stored.
"""

from __future__ import annotations

import pytest

from bapp.run import resources, runner
from bapp import results
from bapp.cli import main
from bapp.model.config import ConfigError, MissionConfig

from conftest import fake_spec, fake_trial

CPUS = resources.cpus()
FAKE = f"runner.trial_fn={fake_spec(fake_trial)}"
QUICK = ["+experiment=smoke", "planner=random", "trials=2", "workers=1", "runner.progress=false", FAKE]


def _refused(tmp_path, capsys, args, key):
    """Run bapp-run in tmp_path; assert exit 2, one line naming ``key``, and an empty tmp_path."""
    before = set(tmp_path.iterdir())
    code = main([*args, "results_dir=r"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, (code, err)
    assert lines[0].startswith(f"bapp-run: error: {key}") and "allowed" in lines[0], lines[0]
    assert set(tmp_path.iterdir()) == before, "a refused command wrote " + str(set(tmp_path.iterdir()) - before)
    return lines[0]


# ---------------------------------------------------------------------- item 2: bounds
def test_workers_beyond_the_documented_cap_are_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _refused(tmp_path, capsys, [*QUICK, "workers=10000"], "workers=10000")
    assert f"[1, {resources.MAX_WORKERS_PER_CPU * CPUS}]" in line
    # the cap itself is allowed (checked without starting anything)
    resources.check(MissionConfig(), trials=10, workers=resources.MAX_WORKERS_PER_CPU * CPUS)
    with pytest.raises(ConfigError, match="workers=5000"):
        resources.check(MissionConfig(), 10, 5000, executor="ray")


def test_a_beam_that_cannot_fit_in_memory_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _refused(tmp_path, capsys, ["planner=tid", "workers=1", "planner.beam_width=1000000000"],
                    "planner.beam_width=1000000000")
    assert "GiB" in line or "TiB" in line
    # the bound scales with what runs at once, against the memory given
    m = MissionConfig.from_dict({"planner": {"name": "sig", "beam_width": 1000}})
    per = resources.beam_bytes(1000, m.effective_path_length, 8)
    resources.check(m, trials=1, workers=1, memory=per)  # exactly fits
    with pytest.raises(ConfigError, match=r"planner.beam_width=1000: .*allowed: planner.beam_width <= 999 "):
        resources.check(m, trials=1, workers=1, memory=per - 1)
    with pytest.raises(ConfigError, match="2 at once"):
        resources.check(m, trials=2, workers=2, n_cpus=2, memory=per + 1)


def test_the_beam_estimate_is_a_lower_bound_of_the_kernels_scratch():
    """The estimate counts the arrays _beam_kernel allocates (W x T beams twice, T x W x K noise,
    W x K candidates): it grows linearly in the width and is at least the noise array alone."""
    for w, t, k in ((1, 1, 8), (64, 15, 8), (1000, 40, 9)):
        assert resources.beam_bytes(w, t, k) >= 8 * t * w * k
        assert resources.beam_bytes(2 * w, t, k) == 2 * resources.beam_bytes(w, t, k)


def test_a_joint_belief_that_cannot_fit_in_memory_is_refused():
    m = MissionConfig.from_dict({"belief": {"model": "joint", "exact_max": 26}, "grid": {"rows": 10, "cols": 10}})
    need = resources.joint_bytes(m)
    assert need["belief.exact_max"] == 8 * 2**26
    with pytest.raises(ConfigError, match=r"^belief.exact_max=26: the joint belief would need about 512.0 MiB"):
        resources.check(m, trials=1, workers=1, memory=2**28)
    m = MissionConfig.from_dict({"belief": {"track_joint": True, "samples": 1_000_000, "max_samples": 1_000_000},
                                 "grid": {"rows": 500, "cols": 500}})
    with pytest.raises(ConfigError, match=r"^belief.samples=1000000: "):
        resources.check(m, trials=1, workers=1, memory=2**40)
    assert resources.joint_bytes(MissionConfig()) == {}  # no joint belief, no scratch


@pytest.mark.parametrize("args, key", [
    (["runner.threads=1000"], "runner.threads=1000"),
    (["workers=2", f"runner.threads={CPUS}"], f"runner.threads={CPUS} with workers=2"),
], ids=["threads=1000", "workers x threads > CPUs"])
def test_threads_beyond_the_cpus_are_refused_before_anything_is_written(tmp_path, capsys, monkeypatch, args, key):
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, capsys, ["+experiment=smoke", "planner=random", "trials=2", FAKE, *args], key)


def test_a_keys_validity_does_not_depend_on_the_trials_on_disk(tmp_path, capsys, monkeypatch):
    """runner.threads=1000 used to pass once every trial was stored (no trial left to plan)."""
    monkeypatch.chdir(tmp_path)
    assert main([*QUICK, "results_dir=r"]) == 0
    capsys.readouterr()
    assert main([*QUICK, "results_dir=r", "runner.threads=1000"]) == 2
    assert "runner.threads=1000" in capsys.readouterr().err
    opts = runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False, threads=1000)
    m = MissionConfig.from_dict({"experiment": "smoke", "rounds": 2, "grid": {"rows": 4, "cols": 4}})
    runner.run(m, trials=1, seed=0, results_dir=tmp_path / "lib", workers=1,
               options=runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False))
    with pytest.raises(ConfigError, match="runner.threads=1000"):  # the library refuses it too
        runner.run(m, trials=1, seed=0, results_dir=tmp_path / "lib", workers=1, options=opts)


# ---------------------------------------------------------------------- item 3: nothing written
def test_a_multirun_with_one_bad_job_writes_nothing_and_runs_no_job(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    grid = tmp_path / "map.csv"
    grid.write_text("\n".join(",".join("0" for _ in range(6)) for _ in range(6)))
    before = set(tmp_path.iterdir())
    code = main(["-m", *QUICK, "belief.prior=0.5,density", "world=file", f"world.file={grid}", "results_dir=r"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "belief.prior=density" in err, err
    assert set(tmp_path.iterdir()) == before  # no results_dir, no Hydra folder
    # the second job's threads are too many: the first does not start either
    code = main(["-m", *QUICK, "runner.threads=1,1000", "results_dir=r"])
    assert code == 2 and "runner.threads=1000" in capsys.readouterr().err
    assert set(tmp_path.iterdir()) == before


def test_a_refusal_from_stored_rows_of_another_model_writes_nothing_new(tmp_path, capsys, monkeypatch):
    """Rows of another model version: refused while validating, before Hydra's run folder,
    the manifest or the lock are touched."""
    import bapp
    from bapp.run import provenance

    monkeypatch.chdir(tmp_path)
    assert main([*QUICK, "results_dir=r", "hydra.run.dir=first"]) == 0
    capsys.readouterr()
    index = tmp_path / "r" / results.MANIFEST_DIR / results.MANIFEST
    stamp = index.stat().st_mtime_ns
    monkeypatch.setattr(runner, "MODEL_VERSION", bapp.MODEL_VERSION + 1)
    monkeypatch.setattr(provenance, "MODEL_VERSION", bapp.MODEL_VERSION + 1)
    assert main([*QUICK, "results_dir=r", "hydra.run.dir=second", "trials=3"]) == 2
    assert "results.reuse=any" in capsys.readouterr().err
    assert not (tmp_path / "second").exists() and index.stat().st_mtime_ns == stamp


def test_an_unwritable_results_dir_is_refused_without_creating_anything(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    before = set(tmp_path.iterdir())
    assert main([*QUICK, f"results_dir={blocker}/sub/deeper"]) == 2
    assert "results_dir=" in capsys.readouterr().err
    assert set(tmp_path.iterdir()) == before


# ---------------------------------------------------------------------- item 4: group options
ESCAPES = [
    ("tuned=../experiment/large", "tuned=../experiment/large"),  # another group's preset
    ("tuned=../../../../any/dir/x", "tuned=../../../../any/dir/x"),  # any YAML on disk
    ("tuned=../../etc/passwd", "tuned=../../etc/passwd"),  # was a garbled 'tuned/../../etc=passwd'
    ("+tuned=../experiment/large", "tuned=../experiment/large"),
    ("experiment=../tuned/tid_07", "experiment=../tuned/tid_07"),
    ("+experiment=/etc/hosts", "experiment=/etc/hosts"),
    ("planner=../planner/tid", "planner=../planner/tid"),
    ("world=file/..", "world=file/.."),
    ("team=..", "team=.."),
    ("runner=default/../ray", "runner=default/../ray"),
    ("hydra/launcher=../../x", "hydra/launcher=../../x"),
]


@pytest.mark.parametrize("arg, shown", ESCAPES, ids=[a for a, _ in ESCAPES])
def test_a_group_option_must_be_a_plain_name(tmp_path, capsys, monkeypatch, arg, shown):
    monkeypatch.chdir(tmp_path)
    group = shown.split("=", 1)[0]
    line = _refused(tmp_path, capsys, [*QUICK, arg], shown)
    assert f"not a {group} option" in line and "plain names" in line
    for sweep in ([f"{group}=x,{shown.split('=', 1)[1]}"],):  # one value of a sweep is enough
        assert main(["-m", *QUICK, *sweep, "results_dir=r"]) == 2
        assert f"{shown}: not a {group} option" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_plain_group_options_and_glob_still_compose():
    from bapp.run import sweep

    jobs = sweep.compose_jobs(["tuned=tid_07", "world=clusters"], check_dirs=False).jobs
    assert jobs[0].mission.planner.name == "tid" and jobs[0].mission.world.hazard == "clusters"
    names = {j.mission.planner.name for j in sweep.compose_jobs(["-m", "planner=glob(s*)"], check_dirs=False).jobs}
    assert names == {"sig", "std_itp"}


def test_the_rows_of_a_trial_and_the_mutual_information_samples_are_bounded_too():
    m = MissionConfig.from_dict({"rounds": 1_000_000, "team": {"explorers": 99}})
    with pytest.raises(ConfigError, match=r"^rounds=1000000 with team.explorers=99: a trial's 99,000,000 rows"):
        resources.check(m, trials=1, workers=1, memory=2**36)
    resources.check(MissionConfig(), trials=1, workers=1, memory=2**30)  # the default fits easily
    m = MissionConfig.from_dict({"belief": {"model": "joint", "mi_samples": 100_000}, "grid": {"rows": 1000, "cols": 1000},
                                 "planner": {"name": "std_itp", "objective": "mutual_info"}})
    with pytest.raises(ConfigError, match=r"^belief.mi_samples=100000: "):
        resources.check(m, trials=1, workers=1, memory=2**36)


# ---------------------------------------------------------------------- item 3: every job of a big sweep
def test_a_big_sweep_composes_each_job_as_hydra_does(monkeypatch):
    """Beyond MAX_PREFLIGHT_JOBS jobs, Hydra composes once per choice of config groups and the
    plain key=value lines are applied to it; every job must come out as Hydra's own compose
    gives it (same resolved config, same hash)."""
    from bapp.run import sweep

    argv = ["-m", "planner=sig,tid", "seed=0,1,2", "lethality=0.7,0.9", "planner.beam_width=8,16",
            "grid.base=[1,1]", "+experiment=smoke"]
    slow = sweep.compose_jobs(argv, every=True, check_dirs=False).jobs
    monkeypatch.setattr(sweep, "MAX_PREFLIGHT_JOBS", 5)
    quick = sweep.compose_jobs(argv, every=True, check_dirs=False).jobs
    assert len(slow) == len(quick) == 24
    assert [j.resolved for j in slow] == [j.resolved for j in quick]
    assert [j.config_hash for j in slow] == [j.config_hash for j in quick]


def test_every_job_of_a_big_sweep_is_validated_before_the_first_starts(tmp_path, capsys, monkeypatch):
    """A bad combination deep inside a 400-job sweep (belief.prior=density needs a bernoulli
    world) is refused up front; a subset holding every value once used to miss it."""
    monkeypatch.chdir(tmp_path)
    code = main(["-m", *QUICK, "seed=range(0,100)", "belief.prior=0.5,density", "world=bernoulli,clusters",
                 "results_dir=r"])
    err = capsys.readouterr().err
    assert code == 2 and "belief.prior=density: needs world.hazard=bernoulli" in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_sent_to_other_machines_is_not_held_to_this_ones_cpus():
    """workers=64 on a 2-CPU login node is fine for SLURM jobs (checked where they run); the
    same command run here is refused."""
    from bapp.run import sweep

    huge = resources.MAX_WORKERS_PER_CPU * CPUS + 1
    with pytest.raises(sweep.Refused, match=f"workers={huge}"):
        sweep.compose_jobs(["-m", "planner=sig,tid", f"workers={huge}"], check_dirs=False)
    job = sweep.compose_jobs(["planner=sig"], check_dirs=False)
    assert job.jobs
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({**job.jobs[0].resolved, "workers": huge})
    sweep.build_job(cfg, check_files=False, here=False)  # another machine's job: not refused here
    with pytest.raises(ConfigError, match=f"workers={huge}"):
        sweep.build_job(cfg, check_files=False)


@pytest.mark.parametrize("group", ["tuned", "experiment", "planner", "world"])
def test_a_null_group_option_is_one_line_naming_the_group(tmp_path, capsys, monkeypatch, group):
    """Hydra's own words were 'Config group override must be a string or a list. Got NoneType'."""
    monkeypatch.chdir(tmp_path)
    line = _refused(tmp_path, capsys, [*QUICK, f"{group}=null"], f"{group}=null: a {group} option must be named")
    assert ("~" + group in line) == (group in ("tuned", "experiment"))
