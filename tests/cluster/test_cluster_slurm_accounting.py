"""bapp-run and bapp-decide through hydra/launcher=atlas_slurm on a single-node SLURM with
accounting (slurmdbd + MariaDB, so sacct answers, as on most clusters): real fig3 trials give the
rows of a local run, bapp-decide (fig3's claims) its verdicts, each look of bapp-decide submits only the configurations
still undecided, a look cut short by a cancelled job resumes at that look, and cancelled jobs end
the sweep in one line each (sacct names their state)."""

from __future__ import annotations

import json
import threading
import time

import pytest

from bapp import results

from slurm_helpers import (BAPP_DECIDE, BAPP_RUN, FAKE, SLURM, cluster_fixture, run, running_jobs, same_rows,
                           slurm_lines, start, wait_for)

pytestmark = pytest.mark.slurm

#: fig3 at a small scale: 8 configurations (4 planners x 2 lethalities), short missions
FIG3 = ["experiment=fig3", "rounds=10"]
#: fig3's claims on rows of conftest's fake_trial_decisive (0.4 s a trial on SLURM): the first look (20
#: trials) decides every comparison of the random planner, so the second look (40) runs only the
#: other six configurations. Real fig3 trials decide no configuration's every comparison that early.
DECIDE = ["experiment=fig3", "rounds=3", "runner.trial_fn=conftest:fake_trial_decisive", "runner.chunk_trials=1",
          "decide.first_trials=20", "decide.max_trials=40"]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = cluster_fixture(tmp_path_factory, accounting=True)
    yield c
    c.stop()


@pytest.fixture(autouse=True)
def _idle_node(cluster):
    cluster.cancel_all()
    cluster.wait_idle()


def test_sacct_answers_on_this_cluster(cluster):
    assert cluster.run("sacct", "-n", "-X", "-o", "JobID", check=False).returncode == 0


def test_fig3_sweep_on_slurm_stores_the_rows_of_the_local_run(cluster, tmp_path):
    args = ["-m", *FIG3, "planner=random,tid", "lethality=0.9", "trials=2"]
    ref = run(BAPP_RUN, [*args, "workers=2", "results_dir=ref"], cwd=tmp_path)
    assert ref.returncode == 0, ref.stderr
    p = run(BAPP_RUN, [*args, *SLURM, "results_dir=res"], cwd=tmp_path, cluster=cluster)
    assert p.returncode == 0, p.stderr
    assert "2 jobs ran through" in p.stdout
    same_rows(tmp_path / "ref", tmp_path / "res")  # same config hashes, same values
    assert "Bypassing sacct error" not in p.stdout + p.stderr


def test_jobs_cancelled_2_s_after_start_are_named_with_their_state(cluster, tmp_path):
    args = ["-m", *FAKE, "planner=random,tid", "trials=6", *SLURM, "results_dir=res"]
    p = start(BAPP_RUN, args, tmp_path, cluster, BAPP_FAKE_SLEEP="1")
    jobs = wait_for("both jobs running", lambda: (lambda j: j if len(j) == 2 else None)(running_jobs(cluster)))
    time.sleep(2)
    cluster.run("scancel", *jobs)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    lines = slurm_lines(err)
    assert len(lines) == 2 and all("SLURM state CANCELLED" in x and "resume with: cd " in x for x in lines), err


def _look(line: str):
    """The trial count of a "[bapp-decide] running: ... trials=N" line (its look), else None."""
    if "[bapp-decide] running: " not in line or not line.split()[-1].startswith("trials="):
        return None
    return int(line.split()[-1].split("=", 1)[1])


def _hashes(running_line: str, ref_rows) -> set:
    """The config hashes of the bapp-run command a "[bapp-decide] running: ..." line names: the
    product of its planner and lethality values (fig3's two axes), as the local run hashed them."""
    argv = dict(a.split("=", 1) for a in running_line.split("running: ", 1)[1].split() if "=" in a)
    pairs = {(p, float(lam)) for p in argv["planner"].split(",") for lam in argv["lethality"].split(",")}
    by_pair = ref_rows.groupby(["planner", "lethality"])["config_hash"].first().to_dict()
    assert pairs <= set(by_pair), (pairs, by_pair)
    return {by_pair[x] for x in pairs}


def _verdicts(path):
    doc = json.loads(path.read_text())
    doc.pop("seconds")  # wall-clock time: the one field that differs between any two runs
    return doc


def test_decide_on_slurm_resumes_a_cut_look_and_decides_as_the_local_run(cluster, tmp_path):
    local = run(BAPP_DECIDE, [*DECIDE, "workers=2", "results_dir=ref", "decide.out=ref-out"], cwd=tmp_path,
                BAPP_FAKE_SLEEP="0")
    assert local.returncode == 0, local.stderr
    ref = _verdicts(tmp_path / "ref-out" / "verdicts.json")
    assert ref["complete"] and ref["looks"] == [20, 40]
    going_on = sorted(h for h, n in ref["trials_of"].items() if n == 40)
    assert len(going_on) == 6  # the second look runs only the configurations still undecided

    args = [*DECIDE, *SLURM, "results_dir=res", "decide.out=out"]
    p = start(BAPP_DECIDE, args, tmp_path, cluster, BAPP_FAKE_SLEEP="0.4")
    err_lines: list[str] = []
    reader = threading.Thread(target=lambda: err_lines.extend(p.stderr), daemon=True)
    reader.start()
    # cut the second look: cancel one of its jobs 1 s after it started (its 20 trials take 8 s)
    wait_for("the second look", lambda: any(_look(x) == 40 for x in err_lines), timeout=300)
    jid = wait_for("a job of the second look running", lambda: running_jobs(cluster), timeout=120)[0]
    time.sleep(1)
    cluster.run("scancel", jid)
    p.wait(timeout=300)
    reader.join(timeout=10)
    err = "".join(err_lines)
    assert p.returncode == 1, err
    assert any(f"SLURM job {jid} " in x and "CANCELLED" in x for x in err_lines), err
    assert "the runner failed (exit 1)" in err
    runs = [x for x in err_lines if _look(x)]
    assert _look(runs[0]) == 20 and len(runs) >= 2 and all(_look(x) == 40 for x in runs[1:]), runs

    # the same command resumes at the second look: the first one finds its trials on disk
    q = run(BAPP_DECIDE, args, cwd=tmp_path, cluster=cluster, BAPP_FAKE_SLEEP="0.2")
    assert q.returncode == 0, q.stderr
    again = [x for x in q.stderr.splitlines() if _look(x)]
    assert again and all(_look(x) == 40 for x in again), q.stderr
    # each command of the second look (cut, then resumed) covers only configurations the first
    # look left undecided (those the local run took to 40 trials), and together every one of them
    rows = results.load(tmp_path / "ref")
    look2 = [_hashes(x, rows) for x in runs[1:] + again]
    assert all(h <= set(going_on) for h in look2) and set().union(*look2) == set(going_on)
    assert _verdicts(tmp_path / "out" / "verdicts.json") == ref  # the whole document, but its wall-clock time
    same_rows(tmp_path / "ref", tmp_path / "res")
