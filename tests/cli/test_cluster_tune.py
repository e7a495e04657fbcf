"""hydra/sweeper=optuna (bapp[tune]): bapp-run returns tune.objective, the sweeper minimises it.

A real 3-candidate study of the tune_sig preset at a tiny scale; `make test-cluster` installs the
extra, `make test` skips this file without it.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip("hydra_plugins.hydra_optuna_sweeper")

from bapp import results  # noqa: E402
from bapp.run import store
from bapp.run.sweep import expected_hashes  # noqa: E402

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")


@pytest.mark.slow
def test_a_three_candidate_study_minimises_the_stored_objective(tmp_path):
    res = tmp_path / "r"
    sweep_dir = tmp_path / "sweep"
    argv = ["-m", "experiment=tune_sig", "trials=2", "rounds=6", "workers=1", "hydra.sweeper.n_trials=3",
            f"results_dir={res}", f"hydra.sweep.dir={sweep_dir}", "runner.progress=false"]
    out = subprocess.run([BAPP_RUN, *argv], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    best = yaml.safe_load((sweep_dir / "optimization_results.yaml").read_text())
    # three candidates, three configs stored, each with its two trials on the tuning seed
    index = store.read_manifest(res)
    assert len(index) == 3
    with pytest.warns(results.MixedConfigWarning, match="come from 3 configurations"):  # one per candidate
        df = results.load(res)
    assert set(df["seed"]) == {1000} and df.groupby("config_hash")["trial"].nunique().tolist() == [2, 2, 2]
    # the study's best value is the smallest of the three stored objectives
    values = [results.tune_objective(g, "weighted", 1.0) for _, g in df.groupby("config_hash")]
    assert math.isclose(best["best_value"], min(values), rel_tol=1e-12)
    assert set(best["best_params"]) == {"planner.alpha_min", "planner.alpha_max", "planner.epsilon"}


def test_tune_keys_are_validated_and_not_hashed(tmp_path):
    a = expected_hashes(["planner=sig", f"results_dir={tmp_path}"])
    b = expected_hashes(["planner=sig", "tune.objective=entropy_auc", f"results_dir={tmp_path}"])
    assert list(a) == list(b)  # what a run returns to a sweeper does not change what it computes
    with pytest.raises(ValueError, match=r"tune.objective='fast': must be null or one of entropy_auc"):
        expected_hashes(["tune.objective=fast", f"results_dir={tmp_path}"])
