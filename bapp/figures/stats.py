"""Summary statistics for the figures and the report: t intervals, paired bootstrap, thresholds.

No scipy: the Student-t quantile comes from a table (df <= 30) and the Cornish-Fisher
expansion beyond (error < 1e-4). All random resampling uses an explicit, seeded
``numpy.random.Generator`` so the report is reproducible byte for byte.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: two-sided 95 % Student-t quantiles t_{0.975, df} for df = 1 .. 30
_T975 = (
    12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281,
    2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860,
    2.0796, 2.0739, 2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
)
_Z975 = 1.959963984540054

#: resamples of every bootstrap interval and the seed they are drawn with
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 20240531
#: fewer samples than this never count as a significant difference: percentile-bootstrap
#: intervals of 2-4 values are far too narrow (a resample can only take a handful of values)
MIN_SIGNIFICANT_N = 5


def t975(df: int) -> float:
    """Two-sided 95 % Student-t critical value for ``df`` degrees of freedom (df >= 1)."""
    if df < 1:
        raise ValueError(f"df={df}: a t interval needs at least 2 samples (df >= 1)")
    if df <= 30:
        return _T975[df - 1]
    z = _Z975  # Cornish-Fisher expansion of the t quantile around the normal one
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    return z + g1 / df + g2 / df**2 + g3 / df**3


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95 % interval and the sample size behind it."""

    mean: float
    low: float
    high: float
    n: int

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


def t_interval(values) -> Estimate:
    """Mean of ``values`` (NaN dropped) with its two-sided 95 % Student-t interval."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    m = float(x.mean())
    if n == 1:
        return Estimate(m, math.nan, math.nan, 1)
    half = t975(n - 1) * float(x.std(ddof=1)) / math.sqrt(n)
    return Estimate(m, m - half, m + half, n)


def mean_band(matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-wise mean and 95 % t band of a (trials, points) array (NaN ignored).

    Where fewer than 2 trials are present the band collapses onto the mean.
    """
    a = np.asarray(matrix, dtype=float)
    ok = np.isfinite(a)
    n = ok.sum(axis=0)
    filled = np.where(ok, a, 0.0)
    mean = np.divide(filled.sum(axis=0), n, out=np.full(a.shape[1], np.nan), where=n > 0)
    dev = np.where(ok, a - mean, 0.0)
    var = np.divide((dev**2).sum(axis=0), n - 1, out=np.zeros(a.shape[1]), where=n > 1)
    crit = np.array([t975(int(k) - 1) if k > 1 else 0.0 for k in n])
    half = crit * np.sqrt(var) / np.sqrt(np.maximum(n, 1))
    return mean, mean - half, mean + half


def bootstrap_mean(values, *, seed: int = BOOTSTRAP_SEED, resamples: int = BOOTSTRAP_RESAMPLES) -> Estimate:
    """Mean with a 95 % percentile-bootstrap interval (NaN dropped), seeded."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    m = float(x.mean())
    if n == 1:
        return Estimate(m, math.nan, math.nan, 1)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(resamples, n))
    boots = x[idx].mean(axis=1)
    lo, hi = np.quantile(boots, [0.025, 0.975])
    return Estimate(m, float(lo), float(hi), n)


def paired_difference(a: dict, b: dict, **kw) -> Estimate:
    """Bootstrap mean of a[k] - b[k] over the keys (trial indices) both have."""
    keys = sorted(set(a) & set(b))
    d = [a[k] - b[k] for k in keys]
    return bootstrap_mean(d, **kw)


def ratio_speedup(fast, slow, *, seed: int = BOOTSTRAP_SEED, resamples: int = BOOTSTRAP_RESAMPLES) -> Estimate:
    """Relative speed-up 1 - mean(fast)/mean(slow) with an independent-groups bootstrap interval."""
    f = np.asarray(fast, dtype=float)
    s = np.asarray(slow, dtype=float)
    f = f[np.isfinite(f)]
    s = s[np.isfinite(s)]
    n = int(min(f.size, s.size))
    if f.size == 0 or s.size == 0 or s.mean() == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    est = 1.0 - f.mean() / s.mean()
    if f.size < 2 or s.size < 2:
        return Estimate(float(est), math.nan, math.nan, n)
    rng = np.random.default_rng(seed)
    fb = f[rng.integers(0, f.size, size=(resamples, f.size))].mean(axis=1)
    sb = s[rng.integers(0, s.size, size=(resamples, s.size))].mean(axis=1)
    boots = 1.0 - fb / sb
    lo, hi = np.quantile(boots, [0.025, 0.975])
    return Estimate(float(est), float(lo), float(hi), n)


def first_crossing(x, y, level: float) -> float:
    """First x at which the curve y falls to ``level`` or below (NaN if it never does).

    Linear interpolation between the two points that bracket the crossing, so a curve
    sampled once per round gives a fractional round.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    below = np.nonzero(y <= level)[0]
    if below.size == 0:
        return math.nan
    i = int(below[0])
    if i == 0:
        return float(x[0])
    x0, x1, y0, y1 = x[i - 1], x[i], y[i - 1], y[i]
    return float(x0 + (y0 - level) * (x1 - x0) / (y0 - y1))


def mean_curve_crossing(x, matrix, level: float) -> float:
    """Round at which the mean-over-trials curve first falls to ``level`` (NaN if never)."""
    m = np.nanmean(np.asarray(matrix, dtype=float), axis=0)
    return first_crossing(x, m, level)


def crossing_speedup(
    x_fast, m_fast, x_slow, m_slow, level: float = 0.5, *, seed: int = BOOTSTRAP_SEED,
    resamples: int = 2000,
) -> tuple[Estimate, float, float, float]:
    """Speed-up 1 - R_fast / R_slow of the rounds at which the *mean* curves reach ``level``.

    The interval resamples the trials of each group independently (percentile bootstrap);
    resamples whose mean curve never reaches the level are dropped, and their share is
    returned. Returns (estimate, R_fast, R_slow, share of dropped resamples).
    """
    m_fast = np.asarray(m_fast, dtype=float)
    m_slow = np.asarray(m_slow, dtype=float)
    r_f = mean_curve_crossing(x_fast, m_fast, level)
    r_s = mean_curve_crossing(x_slow, m_slow, level)
    n = int(min(m_fast.shape[0], m_slow.shape[0]))
    est = 1.0 - r_f / r_s if (math.isfinite(r_f) and math.isfinite(r_s) and r_s > 0) else math.nan
    if not math.isfinite(est) or n < 2:
        return Estimate(est, math.nan, math.nan, n if math.isfinite(est) else 0), r_f, r_s, math.nan
    rng = np.random.default_rng(seed)
    boots = []
    dropped = 0
    for _ in range(resamples):
        f = m_fast[rng.integers(0, m_fast.shape[0], m_fast.shape[0])]
        s = m_slow[rng.integers(0, m_slow.shape[0], m_slow.shape[0])]
        bf, bs = mean_curve_crossing(x_fast, f, level), mean_curve_crossing(x_slow, s, level)
        if math.isfinite(bf) and math.isfinite(bs) and bs > 0:
            boots.append(1.0 - bf / bs)
        else:
            dropped += 1
    if len(boots) < 2:
        return Estimate(est, math.nan, math.nan, n), r_f, r_s, dropped / resamples
    lo, hi = np.quantile(boots, [0.025, 0.975])
    return Estimate(float(est), float(lo), float(hi), n), r_f, r_s, dropped / resamples
