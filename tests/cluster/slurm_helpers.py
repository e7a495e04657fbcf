"""What the SLURM tests share: the cluster fixture (skip or, under CI, fail when it cannot
start), bapp-run against it, and the row-level comparison with an uninterrupted local run."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from bapp import results

import slurm_cluster
from conftest import fake_spec, fake_trial_counted, subprocess_env

BIN = Path(sys.executable).parent
BAPP_RUN = str(BIN / "bapp-run")
BAPP_DECIDE = str(BIN / "bapp-decide")
COUNTED = fake_spec(fake_trial_counted)
#: one SLURM job per configuration, one CPU each (the node has 2): what every SLURM run here adds
SLURM = ["hydra/launcher=atlas_slurm", "hydra.launcher.cpus_per_task=1", "hydra.launcher.mem_gb=1", "workers=1"]
#: fake trials of BAPP_FAKE_SLEEP seconds, each written as soon as it is done, counted
FAKE = ["+experiment=smoke", "rounds=3", "runner.chunk_trials=1", f"runner.trial_fn={COUNTED}"]


def cluster_fixture(tmp_path_factory, accounting: bool):
    """Start a throwaway cluster (installing its packages when missing); skip in one line when
    that is impossible here, fail under CI (CI=true), which must run these tests."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")

    def unavailable(why: str):
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"CI must run the SLURM tests, but no test cluster: {why}", pytrace=False)
        pytest.skip(f"no single-node SLURM here: {why}")

    why = slurm_cluster.refusal()
    if why:
        unavailable(why)
    why, secs = slurm_cluster.ensure_packages(accounting, log=lambda m: None)
    if why:
        unavailable(why)
    if secs:
        warnings.warn(f"SLURM packages installed in {secs:.0f} s", stacklevel=1)
    c = slurm_cluster.Cluster(tmp_path_factory.mktemp("slurm-acct" if accounting else "slurm"), accounting)
    try:
        c.start()
    except Exception as exc:  # noqa: BLE001
        c.stop()
        unavailable(f"the daemons did not start ({exc})")
    warnings.warn(f"single-node SLURM ({'with' if accounting else 'without'} accounting) up in "
                  f"{c.started_in:.1f} s", stacklevel=1)
    return c


def env(cluster, **extra) -> dict:
    return subprocess_env(**cluster.env, BAPP_SLURM_GRACE_S="5", **extra)


def run(prog, args, cwd, cluster=None, timeout=400, **extra) -> subprocess.CompletedProcess:
    e = env(cluster, **extra) if cluster is not None else subprocess_env(**extra)
    return subprocess.run([prog, *args], cwd=cwd, env=e, capture_output=True, text=True, timeout=timeout)


def start(prog, args, cwd, cluster, **extra) -> subprocess.Popen:
    return subprocess.Popen([prog, *args], cwd=cwd, env=env(cluster, **extra), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for(what: str, ok, timeout: float = 120, poll: float = 0.3):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = ok()
        if v:
            return v
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def running_jobs(cluster) -> list[str]:
    p = cluster.run("squeue", "-h", "-t", "RUNNING", "-o", "%i", check=False)
    return p.stdout.split()


def counted(path: Path) -> Counter:
    """How often each (planner, trial) was computed, from fake_trial_counted's file."""
    if not path.exists():
        return Counter()
    return Counter(tuple(line.split()) for line in path.read_text().splitlines() if line.strip())


def keys_once(root: Path) -> Counter:
    """(config_hash, trial, round, robot) -> the number of part files holding it (raw files, not
    results.load, which would drop duplicates)."""
    keys: Counter = Counter()
    for f in results.part_files(root):
        for r in pq.read_table(f, columns=["config_hash", "trial", "round", "robot"]).to_pylist():
            keys[(r["config_hash"], r["trial"], r["round"], r["robot"])] += 1
    return keys


KEY = ["config_hash", "trial", "round", "robot"]


def sorted_rows(root: Path) -> pd.DataFrame:
    df = results.load(root)
    return df.sort_values(KEY).reset_index(drop=True)


def same_rows(ref: Path, got: Path) -> None:
    """The two results folders hold the same rows (same config hashes, same values), each
    (config, trial, round, robot) in exactly one part file of ``got``."""
    a, b = sorted_rows(ref), sorted_rows(got)
    assert len(a) > 0
    assert sorted(a["config_hash"].unique()) == sorted(b["config_hash"].unique())
    cols = [c for c in a.columns if c != "path_cells"]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    assert all((x == y).all() for x, y in zip(a["path_cells"], b["path_cells"]))
    dup = {k: n for k, n in keys_once(got).items() if n != 1}
    assert not dup, f"rows stored more than once: {list(dup)[:5]}"


def slurm_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("bapp-run: SLURM job ")]
