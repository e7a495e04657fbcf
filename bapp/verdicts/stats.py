"""The Student-t quantile and the t interval, shared by the ``bapp-run`` summary and the report.

The t distribution comes from ``scipy.stats.t`` (it replaced a hand-written incomplete beta
function); the verdicts built on these intervals are in :mod:`bapp.verdicts`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for a Student-t variable with ``df`` degrees of freedom."""
    from scipy import stats

    return float(stats.t.cdf(t, df))


@functools.lru_cache(maxsize=1024)
def t_quantile(p: float, df: int) -> float:
    """The ``p`` quantile of Student's t with ``df`` >= 1 degrees of freedom (0.5 <= p < 1)."""
    if not (isinstance(df, (int, np.integer)) and df >= 1):
        raise ValueError(f"df={df!r}: a t quantile needs an integer df >= 1 (at least 2 samples)")
    if not 0.5 <= p < 1.0:
        raise ValueError(f"p={p!r}: allowed: 0.5 <= p < 1")
    from scipy import stats

    return float(stats.t.ppf(p, int(df)))


def t975(df: int) -> float:
    """Two-sided 95 % Student-t critical value t_{0.975, df} (df >= 1)."""
    return t_quantile(0.975, int(df))


#: standard normal quantiles z_0.975 and z_0.8 of the minimal detectable effect
Z975, Z80 = 1.959963984540054, 0.8416212335729143

#: fewer samples than this never count as a significant difference: percentile-bootstrap
#: intervals of 2-4 values are far too narrow (a resample can only take a handful of values)
MIN_SIGNIFICANT_N = 5


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95 % interval and the sample size behind it."""

    mean: float
    low: float
    high: float
    n: int
    sd: float = math.nan  # sample standard deviation behind the mean (ddof 1), when known

    @property
    def half_width(self) -> float:
        """Half the interval's width (NaN when there is no interval, e.g. one sample)."""
        return 0.5 * (self.high - self.low)

    @property
    def bound(self) -> float:
        """The interval's end farthest from 0: the data exclude a larger difference (95 %)."""
        return max(abs(self.low), abs(self.high))

    @property
    def mde80(self) -> float:
        """Minimal detectable effect of a mean over ``n`` samples, two-sided 5 % test at 80 %
        power: ``(z_0.975 + z_0.8) * sd / sqrt(n)`` (normal approximation; NaN without sd)."""
        if self.n < 2 or not math.isfinite(self.sd):
            return math.nan
        return (Z975 + Z80) * self.sd / math.sqrt(self.n)

    def fmt(self, digits: int = 4, pct: bool = False) -> str:
        if self.n == 0 or not math.isfinite(self.mean):
            return "n/a"
        k = 100.0 if pct else 1.0
        unit = " %" if pct else ""
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            return f"{self.mean * k:.{digits}g}{unit} (n={self.n})"
        return (
            f"{self.mean * k:.{digits}g}{unit} [{self.low * k:.{digits}g}, {self.high * k:.{digits}g}]"
            f" (n={self.n})"
        )

    @property
    def excludes_zero(self) -> int:
        """+1 if the interval is entirely above 0, -1 if entirely below, 0 otherwise.

        Always 0 with fewer than :data:`MIN_SIGNIFICANT_N` samples.
        """
        if self.n < MIN_SIGNIFICANT_N or not (math.isfinite(self.low) and math.isfinite(self.high)):
            return 0
        if self.low > 0:
            return 1
        if self.high < 0:
            return -1
        return 0


def t_half_width(n, sd) -> np.ndarray:
    """``t_{0.975, n-1} * sd / sqrt(n)`` elementwise; 0 where n < 2 (no interval)."""
    n = np.asarray(n, dtype=np.int64)
    crit = np.array([t975(int(k) - 1) if k > 1 else 0.0 for k in n.ravel()]).reshape(n.shape)
    return crit * np.asarray(sd, dtype=float) / np.sqrt(np.maximum(n, 1))


def finite_sample(values) -> tuple[np.ndarray, Optional[Estimate]]:
    """The finite ``values`` as floats, and with fewer than two of them the Estimate that says
    all there is (no interval); None when an interval can be computed."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return x, Estimate(math.nan, math.nan, math.nan, 0)
    if x.size == 1:
        return x, Estimate(float(x[0]), math.nan, math.nan, 1)
    return x, None


def t_interval(values) -> Estimate:
    """Mean of ``values`` (NaN dropped) with its two-sided 95 % Student-t interval."""
    x, short = finite_sample(values)
    if short is not None:
        return short
    n, m = int(x.size), float(x.mean())
    half = float(t_half_width(n, x.std(ddof=1)))
    return Estimate(m, m - half, m + half, n, float(x.std(ddof=1)))
