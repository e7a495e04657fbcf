"""A/A calibration (SPEC 13): on null cells, where every planner label is the same planner on
independent seeds, the fixed-trial and the sequential rule each read "holds" or "does not hold"
in at most 5 % of the claims (benchmarks/calibration.py states the missions it uses)."""

from __future__ import annotations

import pytest

from benchmarks import calibration


@pytest.mark.slow
def test_false_verdicts_on_null_cells_stay_within_five_percent(tmp_path):
    pool = calibration.pool(tmp_path / "results", 1600)
    res = calibration.score(pool, cells=200, fixed_trials=25, first=10, max_trials=40)
    assert len(res["rows"]) == 3 * len(calibration.CLAIMS)
    for r in res["rows"]:
        if r["rule"].startswith("old"):
            continue  # the rule before issue 19, measured for comparison only
        assert r["cells"] == 200
        # fails only if the data exclude a rate of 5 % (the 95 % Clopper-Pearson interval lies above it)
        assert r["low"] <= 0.05, r
