"""Summary statistics for the figures and the report: t intervals, paired bootstrap, thresholds.

The t quantile, :class:`Estimate` and :func:`t_interval` come from :mod:`bapp.verdicts.stats`, which
the ``bapp-run`` summary uses too, so both print the same interval for the same data. All
random resampling uses an explicit, seeded ``numpy.random.Generator`` so the report is
reproducible byte for byte.
"""

from __future__ import annotations

import math

import numpy as np

from bapp.verdicts.stats import MIN_SIGNIFICANT_N, Estimate, finite_sample, t975, t_half_width, t_interval

__all__ = ["MIN_SIGNIFICANT_N", "Estimate", "t975", "t_interval", "mean_band", "bootstrap_mean",
           "paired_difference", "cluster_share", "ratio_speedup", "first_crossing", "mean_curve_crossing", "crossing_speedup",
           "BOOTSTRAP_RESAMPLES", "BOOTSTRAP_SEED"]

#: resamples of every bootstrap interval and the seed they are drawn with
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 20240531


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
    half = t_half_width(n, np.sqrt(var))
    return mean, mean - half, mean + half


def bootstrap_mean(values, *, seed: int = BOOTSTRAP_SEED, resamples: int = BOOTSTRAP_RESAMPLES) -> Estimate:
    """Mean with a 95 % percentile-bootstrap interval (NaN dropped), seeded."""
    x, short = finite_sample(values)
    if short is not None:
        return short
    n, m = int(x.size), float(x.mean())
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(resamples, n))
    boots = x[idx].mean(axis=1)
    lo, hi = np.quantile(boots, [0.025, 0.975])
    return Estimate(m, float(lo), float(hi), n, float(x.std(ddof=1)))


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


def cluster_share(hits, counts, *, seed: int = BOOTSTRAP_SEED, resamples: int = BOOTSTRAP_RESAMPLES) -> Estimate:
    """Pooled share sum(hits) / sum(counts) over clusters (trials), with a 95 % percentile
    bootstrap interval that resamples whole clusters: the events of one trial are not
    independent (they share a map and a belief), so they are resampled together."""
    h = np.asarray(hits, dtype=float)
    c = np.asarray(counts, dtype=float)
    if c.size == 0 or c.sum() == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    est = float(h.sum() / c.sum())
    if c.size < 2:
        return Estimate(est, math.nan, math.nan, int(c.size))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, c.size, size=(resamples, c.size))
    boots = h[idx].sum(axis=1) / np.maximum(c[idx].sum(axis=1), 1e-300)
    lo, hi = np.quantile(boots, [0.025, 0.975])
    return Estimate(est, float(lo), float(hi), int(c.size))
