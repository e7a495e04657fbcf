"""`make bench` on a fresh checkout: every code path of benchmarks/ at a tiny size.

The numbers of a tiny run mean nothing; what is checked is that each measure runs with the
configs the typed schema accepts (a bench that builds a refused config, as bench_joint once did
with a Std-ITP ``be_prior`` objective, fails here) and lands in bench.json as a finite number.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _numbers(obj):
    if isinstance(obj, bool):
        return
    if isinstance(obj, (int, float)):
        yield float(obj)
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _numbers(v)


@pytest.mark.slow  # 47 s, the longest test of make test; CI runs it in make test-slow
def test_every_bench_path_runs_tiny(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    out = subprocess.run([sys.executable, "-m", "benchmarks.run", "--tiny", str(tmp_path / "bench")], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads((tmp_path / "bench" / "bench.json").read_text())
    for key in ("scoring_paths_per_s_T15", "targets", "plan_seconds_10x10_beam64", "team_round_seconds_20x20_15_tid",
                "first_call_seconds", "runner_default_experiment", "two_cores_without_runner", "joint_belief",
                "scaling", "mission_ratio"):
        assert key in res, key
    assert res["tiny"] is True
    # the planners' times, the scoring rates and the trial time are real measurements
    t = res["targets"]
    assert all(0 < v < 60 for v in t["plans_s"].values())
    assert all(v > 0 for k, v in t["extensions"].items() if k.endswith("_per_s"))
    rate = t["beam_rate"]  # the beam's own rate, with and without the two-pass scoring
    assert rate["pruned"]["candidates"] == rate["unpruned"]["candidates"] > 0  # the same searches
    assert 0 < rate["pruned"]["scored"] < rate["unpruned"]["scored"] == rate["unpruned"]["candidates"]
    assert all(rate[k]["extensions_per_s"] > 0 for k in ("pruned", "unpruned"))
    assert all(0 < t["fig3_tid_trial_s"][m]["wall"] < 600 for m in ("incremental", "reference"))
    joint = res["joint_belief"]["trial_seconds_fig3_joint"]
    assert set(joint) == {"std_itp lethality=0.7", "std_itp lethality=0.9", "tid lethality=0.7", "tid lethality=0.9",
                          "std_itp mutual_info lethality=0.9"}
    assert res["scaling"]["points"] and (tmp_path / "bench" / "bench_scaling.png").is_file()
    # two threads against one, beside Amdahl's bound from the one-thread round's split
    two = [p for p in res["scaling"]["points"] if p["threads"] == 2]
    assert two and all(0 < p["shared_share_1"] <= 1 and 1 <= p["amdahl_bound"] <= 2 and p["speedup_vs_1"] > 0
                       for p in two)
    assert "2 threads vs 1, 2 robots on 6x6" in out.stdout
    assert t["extensions"]["series_part_extensions_per_s"] > 0
    # every number but the skipped cold start (nan by design) and the idle tail of a pool that
    # did not reach both workers is finite
    res["first_call_seconds"].pop("cold")
    for run in res["runner_default_experiment"].values():
        for r in run.get("runs", []) if isinstance(run, dict) else []:
            r.pop("idle_tail_s")
        if isinstance(run, dict):
            run.pop("idle_tail_s", None)
    # the mission-ratio commands ran; at the tiny size their start-up-free part is within the
    # noise (it may be negative, its ratio nan), so only the command times are checked here
    m = res.pop("mission_ratio")
    assert all(t > 0 for v in m["runs_s"].values() for t in v) and m["command_ratio"] > 0
    assert "mission through bapp-run" in out.stdout
    assert all(math.isfinite(x) for x in _numbers(res))
    # the table names the targets
    assert "speed targets, measured in this run" in out.stdout and "TID plan, 10x10, beam 64, 7 alphas" in out.stdout
    assert "inside the TID plan's beam" in out.stdout
    assert not (tmp_path / "outputs").exists()  # a tiny run writes only where it was told


def test_bench_usage_error(tmp_path):
    out = subprocess.run([sys.executable, "-m", "benchmarks.run", "--nope"], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 2 and "usage:" in out.stderr
