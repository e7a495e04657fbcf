"""Convergence diagnostics of the Gibbs chains: split R-hat, batch-means standard errors.

:func:`split_rhat` and :func:`_batch_stderr` are the definitions, on every draw so far.
:class:`_Diagnostics` keeps running prefix sums of the draws so that the stopping rule asked
after every round of sweeps costs O(cells), not O(draws), and says "too close to call" when
rounding could flip the answer (then the direct computation decides). :func:`_final_summaries`
gives the reported mean, standard error and R-hat of a component.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit




#: a sampled component counts as converged when every cell's split R-hat is at most this (the
#: threshold Vehtari et al. 2021 recommend) and its standard error is at most the tolerance
RHAT_MAX = 1.01


def split_rhat(draws: np.ndarray) -> np.ndarray:
    """Split R-hat of each column of draws (chains, n, k) (Gelman et al., BDA3 section 11.4).

    Each chain is split into halves (the first and the last n // 2 draws); with m = n // 2, W the
    mean of the halves' variances and B / m the variance of their means,
    R-hat = sqrt(((m - 1) / m W + B / m) / W). This is ``arviz.rhat(method="split")``. Stan's and
    ArviZ's default ranks the draws first (Vehtari et al. 2021), a guard against heavy tails and
    infinite variance; the draws here are conditional probabilities in [0, 1], and ranking them
    (a sort per cell) would cost more than the Gibbs sweeps themselves. A column constant over
    every draw gets 1 (nothing to mix); one constant within each half but not between them, inf.
    """
    C, n, k = draws.shape
    m = n // 2
    split = np.concatenate([draws[:, :m], draws[:, n - m:]], axis=0)  # (2C, m, k)
    chain_mean = split.mean(axis=1)
    within = split.var(axis=1, ddof=1).mean(axis=0)
    between = m * chain_mean.var(axis=0, ddof=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.sqrt(((m - 1) / m * within + between / m) / within)
    # below 1e-20 a variance of numbers in [0, 1] is the rounding of a constant
    return np.where(within > 1e-20, r, np.where(between > 1e-20, np.inf, 1.0))


_EPS = float(np.finfo(float).eps)


@njit(cache=True, nogil=True)
def _segment(P, Q, shift, c, i, a, b, gam):
    # mean and variance of draws [a, b) of chain c at cell i, with bounds on their errors
    L = b - a
    S = P[c, b, i] - P[c, a, i]
    Qs = Q[c, b, i] - Q[c, a, i]
    dS = gam * (math.sqrt(b * Q[c, b, i]) + math.sqrt(a * Q[c, a, i]))  # |sum d| <= sqrt(count sum d^2)
    mean = shift[c, i] + S / L
    # this computation's error, plus the direct one's (a sum of at most n numbers in [0, 1])
    mean_err = dS / L + 2.0 * _EPS * (abs(shift[c, i]) + abs(S / L)) + gam
    num = Qs - S * S / L
    num_err = gam * (Q[c, b, i] + Q[c, a, i]) + (2.0 * abs(S) * dS + dS * dS) / L + 4.0 * _EPS * (abs(Qs) + S * S / L)
    d = max(L - 1, 1)
    return mean, mean_err, max(num, 0.0) / d, num_err / d


@njit(cache=True, nogil=True)
def _decide(P, Q, shift, n, batches, tolerance, rhat_max):
    """1: every cell passes both thresholds for certain, 0: some cell fails one for certain,
    -1: too close to call (see _Diagnostics)."""
    C, _, k = P.shape
    gam = 4.0 * (n + 2) * _EPS
    L = n // batches
    m = n // 2
    if L < 1 or m < 2:
        return -1
    N = C * batches
    M = 2 * C
    mus = np.empty(N)
    errs = np.empty(N)
    hm = np.empty(M)
    hme = np.empty(M)
    r2 = rhat_max * rhat_max
    base = (m - 1) / m
    certain = True
    for i in range(k):
        # batch-means standard error, as _batch_stderr
        j = 0
        for c in range(C):
            for b in range(batches):
                mu, e, _, _ = _segment(P, Q, shift, c, i, b * L, (b + 1) * L, gam)
                mus[j] = mu
                errs[j] = e
                j += 1
        mbar = mus.sum() / N
        ss = 0.0
        for j in range(N):
            ss += (mus[j] - mbar) ** 2
        se = math.sqrt(ss / (N - 1)) / math.sqrt(N)
        se_err = errs.max() * math.sqrt(N / (N - 1)) / math.sqrt(N) + 1e-9 * se + 1e-300
        if se - se_err > tolerance:
            return 0
        if not se + se_err < tolerance:
            certain = False
        # split R-hat, as split_rhat: the first and the last m draws of every chain
        W = 0.0
        W_err = 0.0
        j = 0
        for c in range(C):
            for a in (0, n - m):
                mu, e, v, ve = _segment(P, Q, shift, c, i, a, a + m, gam)
                hm[j] = mu
                hme[j] = e
                W += v
                W_err += ve
                j += 1
        W /= M
        W_err /= M
        # the direct within-variance's own rounding: its means are off by up to ~n eps
        W_err += 2.0 * math.sqrt(W + W_err) * gam + gam * gam + 1e-8 * W + 1e-300
        hbar = hm.sum() / M
        emax = hme.max()
        ss = 0.0
        sb = 0.0
        for j in range(M):
            dev = abs(hm[j] - hbar)
            tot = hme[j] + emax
            ss += dev * dev
            sb += 2.0 * dev * tot + tot * tot
        Bm = ss / (M - 1)  # B / m
        Bm_err = sb / (M - 1) + 1e-8 * Bm + 1e-300
        W_lo = W - W_err
        W_hi = W + W_err
        if W_lo > 1e-20:  # the direct rule takes the ratio for certain
            if base + max(Bm - Bm_err, 0.0) / W_hi > r2 * (1 + 1e-9):
                return 0
            if not base + (Bm + Bm_err) / W_lo < r2 * (1 - 1e-9):
                certain = False
        elif W_hi <= 1e-20:  # ... or the constant-column answer for certain
            if m * (Bm - Bm_err) > 1e-20:
                return 0
            if not m * (Bm + Bm_err) <= 1e-20:
                certain = False
        else:
            certain = False
    return 1 if certain else -1


@njit(cache=True, nogil=True)
def _prefix_add(block, shift, P, Q, n):
    # P[c, n + t + 1] = P[c, n + t] + (block[c, t] - shift[c]), and Q the same for the squares
    C, per, k = block.shape
    for c in range(C):
        for t in range(per):
            for i in range(k):
                d = block[c, t, i] - shift[c, i]
                P[c, n + t + 1, i] = P[c, n + t, i] + d
                Q[c, n + t + 1, i] = Q[c, n + t, i] + d * d


class _Diagnostics:
    """Running sums of a Gibbs run's kept draws, answering its stopping rule in O(chains x cells).

    The rule (:meth:`JointBelief._run_gibbs`) is "the largest batch-means standard error is at
    most the tolerance and the largest split R-hat at most RHAT_MAX", asked after every round of
    sweeps. Computed from every draw so far (:func:`_batch_stderr`, :func:`split_rhat`), the
    checks of one run cost O(n^2 k) in all: on the ``meanfield`` preset that was half of a
    trial's time (measured: 13 of 26 s in a trial whose components ran to max_samples).

    Here prefix sums of each chain's draws and squared draws (shifted by the chain's first draw,
    which keeps the variance of a near-constant cell free of cancellation) give every half
    chain's and every batch's mean and variance in O(1). Their rounding differs from the direct
    computation, so :meth:`decide` also bounds the difference: it answers only when the answer
    holds for every value within the bound (forward error bounds of recursive summation, widened
    by the direct computation's own rounding), and returns None when it is too close to call,
    for the caller to compute the diagnostics directly. So the run stops after exactly the
    rounds it stopped after before, and the marginals, standard errors and R-hat it reports
    are computed as before, from the draws.
    """

    def __init__(self, chains: int, k: int, rows: int, buffers: tuple[np.ndarray, np.ndarray] | None = None):
        # P[c, j] = sum of the first j shifted draws of chain c, Q the same of their squares:
        # (chains, rows, k) arrays, the caller's (reused between runs) or new ones. Only row 0 is
        # set here: each add writes the rows after the last one
        P, Q = buffers if buffers is not None else (np.empty((chains, rows, k)), np.empty((chains, rows, k)))
        if P.shape != (chains, rows, k) or Q.shape != (chains, rows, k):
            raise ValueError(f"running-sum buffers of shape {P.shape} and {Q.shape}; need {(chains, rows, k)}")
        P[:, 0] = 0.0
        Q[:, 0] = 0.0
        self.P = P
        self.Q = Q
        self.shift = None
        self.n = 0

    def add(self, block: np.ndarray) -> None:
        """Append every chain's next kept draws, block (chains, per, k)."""
        if self.shift is None:
            self.shift = np.ascontiguousarray(block[:, 0, :])
        _prefix_add(block, self.shift, self.P, self.Q, self.n)
        self.n += block.shape[1]

    def decide(self, tolerance: float, batches: int):
        """True (stop), False (go on) or None (too close to call from the sums)."""
        return {1: True, 0: False, -1: None}[_decide(self.P, self.Q, self.shift, self.n, batches,
                                                     float(tolerance), RHAT_MAX)]


def _batch_stderr(x: np.ndarray, batches: int) -> np.ndarray:
    """Batch-means standard error of the column means of x (chains, n, k): each chain's n draws
    split into ``batches`` equal batches, the batch means of every chain pooled."""
    C, n, k = x.shape
    m = n // batches * batches
    means = x[:, :m].reshape(C, batches, -1, k).mean(axis=2).reshape(C * batches, k)
    return means.std(axis=0, ddof=1) / math.sqrt(C * batches)


@njit(cache=True, nogil=True)
def _column_var(a, i):
    """``a[:, i].var(ddof=1)`` as numpy computes it for a column of a 2-d array reduced over
    axis 0: the rows' sum in order over the count, then the squared deviations' sum over the
    count less one."""
    R = a.shape[0]
    mu = 0.0
    for r in range(R):
        mu += a[r, i]
    mu = mu / R
    ss = 0.0
    for r in range(R):
        d = a[r, i] - mu
        ss += d * d
    return ss / (R - 1)


@njit(cache=True, nogil=True)
def _summaries(draws, batches, mean, err, rh):
    """The mean over every draw, :func:`_batch_stderr` and :func:`split_rhat` of draws
    (chains, n, k) in one pass each, without their copies, bit for bit: numpy reduces an axis
    that is not the innermost one element by element in index order (k > 1), and divides sums
    by counts; the same operations in the same order give the same values (tested against
    numpy on random draws). Fills mean, err and rh (k,)."""
    C, n, k = draws.shape
    # the mean over every chain's draws: draws.reshape(-1, k).mean(axis=0)
    for i in range(k):
        mean[i] = 0.0
    for c in range(C):
        for t in range(n):
            for i in range(k):
                mean[i] += draws[c, t, i]
    for i in range(k):
        mean[i] = mean[i] / (C * n)
    # batch means: the first n // batches * batches draws of a chain in `batches` batches
    L = n // batches
    nb = C * batches
    bm = np.empty((nb, k))
    for c in range(C):
        for b in range(batches):
            row = c * batches + b
            for i in range(k):
                bm[row, i] = 0.0
            for l in range(L):
                for i in range(k):
                    bm[row, i] += draws[c, b * L + l, i]
            for i in range(k):
                bm[row, i] = bm[row, i] / L
    scale = math.sqrt(nb)
    for i in range(k):
        err[i] = math.sqrt(_column_var(bm, i)) / scale
    # split R-hat: halves s = c (the first m draws of chain c) and C + c (its last m)
    m = n // 2
    S2 = 2 * C
    cm = np.empty((S2, k))
    var = np.empty((S2, k))
    for s in range(S2):
        c = s % C
        t0 = 0 if s < C else n - m
        for i in range(k):
            cm[s, i] = 0.0
        for t in range(m):
            for i in range(k):
                cm[s, i] += draws[c, t0 + t, i]
        for i in range(k):
            cm[s, i] = cm[s, i] / m
            var[s, i] = 0.0
        for t in range(m):
            for i in range(k):
                d = draws[c, t0 + t, i] - cm[s, i]
                var[s, i] += d * d
        for i in range(k):
            var[s, i] = var[s, i] / (m - 1)
    f = (m - 1) / m
    for i in range(k):
        w = 0.0
        for s in range(S2):
            w += var[s, i]
        w = w / S2
        between = m * _column_var(cm, i)
        if w > 1e-20:
            rh[i] = math.sqrt((f * w + between / m) / w)
        elif between > 1e-20:
            rh[i] = math.inf
        else:
            rh[i] = 1.0


def _final_summaries(draws: np.ndarray, batches: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean over every draw, :func:`_batch_stderr`, :func:`split_rhat`) of draws (chains, n, k):
    compiled (:func:`_summaries`) when k > 1, else numpy's (with one column numpy sums along the
    contiguous axis, pairwise, in another order)."""
    C, n, k = draws.shape
    if k < 2 or n < 4 or n // batches < 1 or C * batches < 2:
        return draws.reshape(-1, k).mean(axis=0), _batch_stderr(draws, batches), split_rhat(draws)
    mean, err, rh = np.empty(k), np.empty(k), np.empty(k)
    _summaries(draws, batches, mean, err, rh)
    return mean, err, rh
