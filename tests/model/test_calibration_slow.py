"""The calibration's synthetic families under every rule (benchmarks/calibration.py): the engine
stays at or below nominal on each (slow: every family, three rules, the design's repetitions)."""

from __future__ import annotations

import pytest

from benchmarks import calibration as cal


@pytest.mark.slow
def test_every_synthetic_family_passes_under_every_rule():
    reps = cal.design(0.025)[0]
    res = cal.score(cal.synthetic_families(), reps)
    assert len(res["rows"]) >= 3 * len(cal.synthetic_families())
    assert res["passed"], "\n".join(cal.table(res))
