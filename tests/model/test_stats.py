"""bapp.verdicts.stats: the one t quantile and t interval of the run summary and of the report."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bapp.verdicts import stats
from bapp.figures import stats as figure_stats

# t_{0.975, df} from published tables (and scipy.stats.t.ppf), to 4 decimals
REFERENCE = {1: 12.7062, 2: 4.3027, 3: 3.1824, 5: 2.5706, 10: 2.2281, 35: 2.0301, 200: 1.9719,
             10**6: 1.9600}


@pytest.mark.parametrize("df,expected", sorted(REFERENCE.items()))
def test_t975_matches_the_reference_to_4_decimals(df, expected):
    assert round(stats.t975(df), 4) == expected


def test_t_quantile_inverts_the_distribution_function():
    for df in (1, 4, 37, 500):
        for p in (0.6, 0.9, 0.995):
            assert stats.t_cdf(stats.t_quantile(p, df), df) == pytest.approx(p, abs=1e-10)
    assert stats.t_cdf(0.0, 7) == 0.5
    # df = 1 is the Cauchy distribution: P(T <= t) = 1/2 + atan(t) / pi
    assert stats.t_cdf(3.0, 1) == pytest.approx(0.5 + math.atan(3.0) / math.pi, abs=1e-12)


def test_t975_refuses_no_degrees_of_freedom():
    with pytest.raises(ValueError, match="df=0"):
        stats.t975(0)


def test_the_report_and_the_summary_share_one_interval():
    assert figure_stats.t975 is stats.t975 and figure_stats.t_interval is stats.t_interval
    x = np.linspace(0.0, 1.0, 36)
    e = stats.t_interval(x)
    half = 2.0301 * x.std(ddof=1) / 6.0
    assert e.half_width == pytest.approx(half, rel=1e-4)
    assert (e.low, e.high) == pytest.approx((x.mean() - half, x.mean() + half), rel=1e-4)
    assert math.isnan(stats.t_interval([1.0]).half_width)
