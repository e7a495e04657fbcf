"""The exact joint posterior over hazard layouts (SPEC sections 11-12).

The mean-field belief of :mod:`bapp.belief` keeps only per-cell marginals. :class:`JointBelief`
keeps every path outcome as a likelihood factor instead::

    P(X | O) ∝ prod_i p0_i^X_i (1 - p0_i)^(1 - X_i) * prod_k L_k(X)
    L_k(X) = S_k(X) if path k returned, 1 - S_k(X) if it failed

with ``S_k(X)`` the probability that path k returns given the layout X under the failure model
of SPEC section 10. Every failure model bapp knows makes ``log S_k`` linear in X::

    log S_k(X) = c_k + sum_{i in path k} [X_i la_ki + (1 - X_i) lb_ki]

(:data:`FAILURE_MODELS` maps a model name to the function giving ``la``, ``lb`` and ``c``), so a
factor is stored as those per-cell terms plus its outcome.

Cells with a prior of exactly 0 or 1 are constants; the other touched cells ("variables") fall
into connected components of the graph in which two cells are linked when some path holds both.
The posterior factorises over the components. :meth:`JointBelief.marginals` enumerates every
component of at most ``exact_max`` variables (all 2^k layouts, Gray-code order, in log space)
and runs a systematic-scan Gibbs sampler on the larger ones. The Gibbs marginal of a cell is the
Rao-Blackwellised average of its full conditional P(X_i = 1 | X_-i) over the kept sweeps, and
its Monte Carlo standard error comes from batch means (``stderr``).

Probabilities are P(hazard); logarithms are natural.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit
from scipy.special import expit

from bapp.belief import (ImpossibleOutcome, _check_belief, check_cells, check_lethality, check_malfunction,
                     visit_counts)

_MAX_TABLE = 1 << 23  # largest total size of one component's factor tables (doubles)
_MAX_DECIDE = 22  # largest component enumerated to decide whether an outcome is possible

__all__ = ["JointBelief", "FAILURE_MODELS", "log_survival_terms", "ImpossibleOutcome", "ConvergenceWarning",
           "RHAT_MAX", "split_rhat"]


# ---------------------------------------------------------------------------- failure models
def _per_step(lam: np.ndarray, n: np.ndarray, gamma: float):
    # every step fails with lambda_i on a hazard, with gamma on a safe cell
    with np.errstate(divide="ignore", under="ignore"):  # lambda = 1: -inf; subnormal lambda: underflow
        la = n * np.log1p(-lam)
    return la, n * math.log1p(-gamma), 0.0


def _per_path(lam: np.ndarray, n: np.ndarray, gamma: float):
    # one malfunction draw per deployment (factor 1 - gamma), hazard steps still fail with lambda_i
    with np.errstate(divide="ignore", under="ignore"):  # lambda = 1: -inf; subnormal lambda: underflow
        la = n * np.log1p(-lam)
    return la, np.zeros_like(la), math.log1p(-gamma)


#: failure model name -> f(lam, n, gamma) giving, per distinct cell of a path, the log survival of
#: its n visits if it is a hazard (la, may be -inf) and if it is safe (lb), and a constant c.
FAILURE_MODELS: dict[str, Callable] = {"per_step": _per_step, "per_path": _per_path}


def log_survival_terms(failure_model: str, lam, n, gamma: float):
    """``(la, lb, c)`` with log S(X) = c + sum_i [X_i la_i + (1 - X_i) lb_i] (SPEC section 10).

    lam, n: per distinct cell of the path (lethality, visit count); gamma: per-step (per_step)
    or per-deployment (per_path) malfunction probability. la and lb are float arrays, c a float.
    """
    try:
        fn = FAILURE_MODELS[failure_model]
    except KeyError:
        raise ValueError(f"failure_model={failure_model!r}: must be one of {', '.join(FAILURE_MODELS)}") from None
    la, lb, c = fn(np.asarray(lam, dtype=np.float64), np.asarray(n, dtype=np.float64), float(gamma))
    return np.asarray(la, dtype=np.float64), np.broadcast_to(np.asarray(lb, dtype=np.float64), np.shape(la)).copy(), float(c)


@dataclass(frozen=True)
class Factor:
    """One path outcome: distinct flat cells, their visit counts and survival terms."""

    cells: np.ndarray  # (m,) flat indices, first-visit order
    counts: np.ndarray  # (m,) steps spent in each cell
    lethality: np.ndarray  # (m,) lambda of each cell as given to observe
    malfunction: float  # gamma of the robot
    failed: bool
    failure_model: str
    la: np.ndarray  # (m,) log survival of the visits if the cell is a hazard
    lb: np.ndarray  # (m,) log survival of the visits if the cell is safe
    c: float  # constant term of log S


# ---------------------------------------------------------------------------- numba kernels
@njit(cache=True, nogil=True)
def _log1mexp(x):
    # log(1 - exp(x)) for x <= 0; -inf at x = 0
    if x >= 0.0:
        return -np.inf
    if x > -0.6931471805599453:
        return math.log(-math.expm1(x))
    return math.log1p(-math.exp(x))


@njit(cache=True, nogil=True)
def _factor_ll(fin, hard, failed):
    # log L of a factor from its finite log S part and its count of -inf terms
    if failed:
        if hard > 0:
            return 0.0
        return _log1mexp(fin)
    if hard > 0:
        return -np.inf
    return fin


@njit(cache=True, nogil=True)
def _factor_parts(X, f, fptr, fcell, fla, flb, fconst):
    """Factor f's log survival at the layout X: (the sum of its finite terms, the number of its
    terms that are -inf, i.e. of certain deaths)."""
    s = fconst[f]
    h = 0
    for e in range(fptr[f], fptr[f + 1]):
        v = fla[e] if X[fcell[e]] else flb[e]
        if v == -np.inf:
            h += 1
        else:
            s += v
    return s, h


@njit(cache=True, nogil=True)
def _resync(X, fptr, fcell, fla, flb, fconst, ffailed, fin, hard, ll):
    # every factor's log S parts and log L at the layout X; returns (sum of the finite log L,
    # number of factors with log L = -inf)
    m = fconst.shape[0]
    ninf = 0
    tot = 0.0
    for f in range(m):
        s, h = _factor_parts(X, f, fptr, fcell, fla, flb, fconst)
        fin[f] = s
        hard[f] = h
        ll[f] = _factor_ll(s, h, ffailed[f])
        if ll[f] == -np.inf:
            ninf += 1
        else:
            tot += ll[f]
    return tot, ninf


@njit(cache=True, nogil=True)
def _factor_tables(fptr, fla, flb, fconst, ffailed, fmult, toff):
    """log L of every factor at every layout of its own cells, as one flat table.

    Factor f occupies table[toff[f] : toff[f] + 2^b] (b = its variable count), indexed by the
    layout of its cells in entry order (bit j = its j-th cell).
    """
    m = fconst.shape[0]
    table = np.empty(toff[m])
    for f in range(m):
        b = fptr[f + 1] - fptr[f]
        n = 1 << b
        fin = np.empty(n)
        s = fconst[f]
        for e in range(fptr[f], fptr[f + 1]):
            s += flb[e]
        fin[0] = s
        for idx in range(1, n):
            j = 0
            while not (idx >> j) & 1:
                j += 1
            e = fptr[f] + j
            fin[idx] = fin[idx ^ (1 << j)] + (fla[e] - flb[e])  # la = -inf gives -inf (lb is finite)
        for idx in range(n):
            if ffailed[f]:
                v = _log1mexp(fin[idx]) if fin[idx] > -np.inf else 0.0
            else:
                v = fin[idx]
            table[toff[f] + idx] = v * fmult[f] if v > -np.inf else -np.inf
    return table


@njit(cache=True, nogil=True)
def _enumerate(lp1, lp0, cptr, cfac, cbit, table, toff):
    """Unnormalised log posterior of every layout of k variables, indexed by layout (bit i = X_i).

    The layouts are visited in Gray-code order; a flip of cell i changes the table index of
    every factor through it by one bit. The running sums are recomputed every 64 layouts.
    """
    k = lp1.shape[0]
    m = toff.shape[0] - 1
    N = 1 << k
    idx = np.zeros(m, dtype=np.int64)
    pri0 = 0.0
    for i in range(k):
        pri0 += lp0[i]
    logw = np.empty(N)
    pri = pri0
    tot = 0.0
    ninf = 0
    for f in range(m):
        v = table[toff[f]]
        if v == -np.inf:
            ninf += 1
        else:
            tot += v
    logw[0] = pri + tot if ninf == 0 else -np.inf
    g = 0
    for t in range(1, N):
        i = 0
        while not (t >> i) & 1:
            i += 1
        g ^= 1 << i
        new = (g >> i) & 1
        for e in range(cptr[i], cptr[i + 1]):
            f = cfac[e]
            idx[f] ^= cbit[e]
        if t & 63 == 0:
            pri = 0.0
            for j in range(k):
                pri += lp1[j] if (g >> j) & 1 else lp0[j]
            tot = 0.0
            ninf = 0
            for f in range(m):
                v = table[toff[f] + idx[f]]
                if v == -np.inf:
                    ninf += 1
                else:
                    tot += v
        else:
            pri += (lp1[i] - lp0[i]) if new else (lp0[i] - lp1[i])
            for e in range(cptr[i], cptr[i + 1]):
                f = cfac[e]
                old_v = table[toff[f] + (idx[f] ^ cbit[e])]
                new_v = table[toff[f] + idx[f]]
                if old_v == -np.inf:
                    ninf -= 1
                else:
                    tot -= old_v
                if new_v == -np.inf:
                    ninf += 1
                else:
                    tot += new_v
        logw[g] = pri + tot if ninf == 0 else -np.inf
    return logw


@njit(cache=True, nogil=True)
def _enum_marginals(logw, k):
    """Marginals P(X_i = 1) from the log weights of every layout; logw is overwritten by the
    normalised weights."""
    N = logw.shape[0]
    M = -np.inf
    for t in range(N):
        if logw[t] > M:
            M = logw[t]
    Z = 0.0
    for t in range(N):
        w = math.exp(logw[t] - M) if logw[t] > -np.inf else 0.0
        logw[t] = w
        Z += w
    for t in range(N):
        logw[t] /= Z
    out = np.zeros(k)
    for i in range(k):
        step = 1 << i
        s = 0.0
        for start in range(step, N, 2 * step):
            for t in range(start, start + step):
                s += logw[t]
        out[i] = s
    return out


@njit(cache=True, nogil=True)
def _resync_s(X, fptr, fcell, fla, flb, fconst, fin, hard, S, omS):
    # recompute every factor's log S parts, S and 1 - S from the layout X
    for f in range(fconst.shape[0]):
        s, h = _factor_parts(X, f, fptr, fcell, fla, flb, fconst)
        fin[f] = s
        hard[f] = h
        S[f] = math.exp(s) if h == 0 else 0.0
        omS[f] = -math.expm1(s) if h == 0 else 1.0


@njit(cache=True, nogil=True, inline="always")  # in the sampler's inner loop
def _times_ratio(prod, logacc, rho, fm, one):
    """(prod, logacc) after one factor's likelihood ratio rho (to the power fm unless ``one``):
    the product stays within 1e+-150, its overflow going to the log sum; a ratio beyond that
    range (or past overflow) goes to the log sum whole, so prod stays finite."""
    if one:
        t = rho
    elif fm == 2.0:  # two and three identical outcomes: products, not pow (a sixth of a sweep's time)
        t = rho * rho
    elif fm == 3.0:
        t = rho * rho * rho
    else:
        t = rho ** fm
    if 1e-150 < t < 1e150:
        prod *= t
        if prod > 1e150 or prod < 1e-150:
            logacc += math.log(prod)
            prod = 1.0
    else:
        logacc += fm * math.log(rho)
    return prod, logacc


@njit(cache=True, nogil=True)
def _gibbs(lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult, cptr, cfac, cla, clb,
           X0, burn_in, samples, thin, u, pis, soft_ok=True):
    """Systematic-scan Gibbs sampler over k variables, started at the layout X0.

    Fills pis (samples, k) with P(X_i = 1 | X_-i) at each cell's update in every kept sweep
    (their average is the Rao-Blackwellised marginal; the caller's buffer, so they are not
    copied) and returns (states, X): states (samples, k) the layout after each kept sweep, X
    the final layout. u holds (burn_in + samples * thin) * k uniforms in [0, 1).

    Each factor keeps its S and 1 - S; flipping cell i multiplies S by the entry's constant
    exp(la - lb) (or its inverse), so a conditional needs no exponential per factor. From the
    product of the factors' likelihood ratios and the cell's prior odds against a hazard, the
    conditional is prod / (prod + odds) at a safe cell and 1 / (1 + odds prod) at a hazard: no
    logarithm or exponential either, unless the product leaves 1e+-150 or the odds e+-300, where
    it is taken in logs. Entries with a -inf term (lethality 1) take the exact log-space route.
    A factor standing for fmult identical outcomes counts fmult times.

    A component with no -inf entry and only failures (every one _build makes, unless some
    lethality is 1) is "soft": no factor ever holds a certain death, so each entry's conditional
    and each flip's update take a short route with the same arithmetic as the general one (the
    same values, bit for bit; soft_ok=False forces the general route, for the tests).
    """
    hard_e, co, one, odds0, soft = _gibbs_consts(lp1, lp0, ffailed, fmult, cfac, cla, clb, soft_ok)
    return _gibbs_core(lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult, cptr, cfac, cla, clb,
                       hard_e, co, one, odds0, soft, X0, burn_in, samples, thin, u, pis)


@njit(cache=True, nogil=True)
def _gibbs_consts(lp1, lp0, ffailed, fmult, cfac, cla, clb, soft_ok=True):
    """The constants :func:`_gibbs` derives from a component before its sweeps: (hard_e, co,
    one, odds0, soft), the same for every call on that component, so a run computes them once
    (:meth:`JointBelief._run_gibbs`; they cost exp and expm1 four times per entry)."""
    k = lp1.shape[0]
    m = ffailed.shape[0]
    n_e = cla.shape[0]
    hard_e = np.zeros(n_e, dtype=np.bool_)
    # per entry, side by side: the S multiplier when the cell turns hazard (r_up), 1 - r_up, the
    # multiplier when it turns safe (r_dn), 1 - r_dn; column 2 * X_i is the one a flip away from X_i
    co = np.zeros((n_e, 4))
    one = np.empty(n_e, dtype=np.bool_)  # the entry's factor has multiplicity 1
    soft = soft_ok
    for f in range(m):
        if not ffailed[f]:
            soft = False
    for e in range(n_e):
        one[e] = fmult[cfac[e]] == 1.0
        if cla[e] == -np.inf or clb[e] == -np.inf:
            hard_e[e] = True
            soft = False
        else:
            dd = cla[e] - clb[e]
            co[e, 0] = math.exp(dd)
            co[e, 1] = -math.expm1(dd)
            co[e, 2] = math.exp(-dd)
            co[e, 3] = -math.expm1(-dd)
    # each cell's prior odds against a hazard, exp(lp0 - lp1) (0 where out of range: the
    # log-space route then)
    odds0 = np.zeros(k)
    for i in range(k):
        d0 = lp1[i] - lp0[i]
        if abs(d0) < 300.0:
            odds0[i] = math.exp(-d0)
    return hard_e, co, one, odds0, soft


@njit(cache=True, nogil=True)
def _gibbs_core(lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult, cptr, cfac, cla, clb,
                hard_e, co, one, odds0, soft, X0, burn_in, samples, thin, u, pis):
    """:func:`_gibbs`'s sweeps, from the constants of :func:`_gibbs_consts`."""
    k = lp1.shape[0]
    m = fconst.shape[0]
    X = X0.copy()
    fin = np.empty(m)
    hard = np.empty(m, dtype=np.int64)
    S = np.empty(m)
    omS = np.empty(m)
    _resync_s(X, fptr, fcell, fla, flb, fconst, fin, hard, S, omS)
    total = burn_in + samples * thin
    states = np.empty((samples, k), dtype=np.int8)
    kept = 0
    pos = 0
    for sweep in range(total):
        keep = sweep >= burn_in and (sweep - burn_in) % thin == thin - 1
        if sweep % 16 == 15:
            _resync_s(X, fptr, fcell, fla, flb, fconst, fin, hard, S, omS)
        for i in range(k):
            cur = X[i]
            # log P(alt) - log P(cur) over the factors, as a product plus a log remainder
            prod = 1.0
            logacc = 0.0
            inf_alt = 0
            inf_cur = 0
            j = 2 if cur else 0
            for e in range(cptr[i], cptr[i + 1]):
                f = cfac[e]
                if soft:
                    o = omS[f]
                    if o > 0.0:  # the general route's last branch below, without its tests
                        rho = (o + S[f] * co[e, j + 1]) / o
                        if rho <= 0.0:
                            inf_alt += 1
                            continue
                        prod, logacc = _times_ratio(prod, logacc, rho, fmult[f], one[e])
                        continue
                if hard_e[e] or hard[f] > 0 or (ffailed[f] and omS[f] <= 0.0):
                    vcur = cla[e] if cur else clb[e]
                    valt = clb[e] if cur else cla[e]
                    fw = fin[f]
                    hw = hard[f]
                    if vcur == -np.inf:
                        hw -= 1
                    else:
                        fw -= vcur
                    lcur = _factor_ll(fin[f], hard[f], ffailed[f])
                    if valt == -np.inf:
                        lalt = _factor_ll(fw, hw + 1, ffailed[f])
                    else:
                        lalt = _factor_ll(fw + valt, hw, ffailed[f])
                    if lalt == -np.inf:
                        inf_alt += 1
                    if lcur == -np.inf:
                        inf_cur += 1
                    if lalt > -np.inf and lcur > -np.inf:
                        logacc += (lalt - lcur) * fmult[f]
                    continue
                if ffailed[f]:
                    rho = (omS[f] + S[f] * co[e, j + 1]) / omS[f]
                else:
                    rho = co[e, j]
                if rho <= 0.0:
                    inf_alt += 1
                    continue
                prod, logacc = _times_ratio(prod, logacc, rho, fmult[f], one[e])
            if inf_alt > 0:  # the other value is impossible (both impossible: stay)
                pi = float(cur)
            elif inf_cur > 0:
                pi = float(1 - cur)
            elif logacc == 0.0 and odds0[i] > 0.0:
                # L(alt) / L(cur) = prod: the logistic of log odds + log prod, without a
                # logarithm or an exponential (prod and odds0 both within 1e+-150 and e+-300)
                if cur == 0:
                    pi = prod / (prod + odds0[i])
                else:
                    pi = 1.0 / (1.0 + odds0[i] * prod)
            else:
                lr = logacc + math.log(prod)  # log L(alt) - log L(cur)
                d = lp1[i] - lp0[i]
                d += lr if cur == 0 else -lr
                if d >= 0.0:
                    pi = 1.0 / (1.0 + math.exp(-d))
                else:
                    ed = math.exp(d)
                    pi = ed / (1.0 + ed)
            new = 1 if u[pos] < pi else 0
            pos += 1
            if keep:
                pis[kept, i] = pi
            if new != cur:
                X[i] = new
                jn = 0 if new else 2
                if soft:  # the general update below without its -inf bookkeeping (hard[f] stays 0);
                    # written out here: as a shared helper it cost 4-16 % of the kernel (measured)
                    for e in range(cptr[i], cptr[i + 1]):
                        f = cfac[e]
                        fin[f] -= cla[e] if cur else clb[e]
                        fin[f] += cla[e] if new else clb[e]
                        omr = co[e, jn + 1]
                        if omr >= 0.0:
                            omS[f] += S[f] * omr
                            S[f] *= co[e, jn]
                        elif -(S[f] * omr) <= 0.5 * omS[f]:
                            # S grows, and 1 - S falls by S (r - 1) to at least half of it: the
                            # difference then scales the rounding of its terms by at most 3, so
                            # no exponential is needed either (exp and expm1 here took a tenth
                            # of the sampler's time); a larger fall is taken afresh from fin
                            omS[f] += S[f] * omr
                            S[f] *= co[e, jn]
                        else:
                            S[f] = math.exp(fin[f])
                            omS[f] = -math.expm1(fin[f])
                    continue
                for e in range(cptr[i], cptr[i + 1]):
                    f = cfac[e]
                    old_v = cla[e] if cur else clb[e]
                    new_v = cla[e] if new else clb[e]
                    if old_v == -np.inf:
                        hard[f] -= 1
                    else:
                        fin[f] -= old_v
                    if new_v == -np.inf:
                        hard[f] += 1
                    else:
                        fin[f] += new_v
                    if hard[f] == 0:
                        omr = co[e, jn + 1] if not hard_e[e] else -1.0
                        if omr >= 0.0:
                            # S shrinks by the entry's factor: 1 - S grows by S (1 - r), a sum of
                            # non-negative terms, so no exponential is needed (the resync every
                            # 16 sweeps bounds the rounding this accumulates)
                            omS[f] += S[f] * omr
                            S[f] *= co[e, jn]
                        elif not hard_e[e] and -(S[f] * omr) <= 0.5 * omS[f]:
                            # S grows by the entry's factor and 1 - S falls by S (r - 1) to at
                            # least half of it (the soft route's rule, the same arithmetic)
                            omS[f] += S[f] * omr
                            S[f] *= co[e, jn]
                        else:
                            S[f] = math.exp(fin[f])
                            omS[f] = -math.expm1(fin[f])
                    else:
                        S[f] = 0.0
                        omS[f] = 1.0
        if keep:
            for i in range(k):
                states[kept, i] = X[i]
            kept += 1
    return states, X


#: what JointBelief._run_gibbs calls for each chain's sweeps: a name of its own, so that a test can
#: wrap it without touching the global _gibbs compiles against
_sweeps = _gibbs_core


# ---------------------------------------------------------------------------- components
@dataclass
class _Component:
    cells: np.ndarray  # (k,) flat indices of the variables
    arrays: tuple  # kernel inputs: lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult, cptr, cfac, cla, clb
    exact: bool
    key: bytes = b""  # identifies the component's posterior (cells, prior terms, factors): see _build
    weights: np.ndarray | None = None  # exact: log weights, then normalised weights, per layout (bit i = X_i)
    states: np.ndarray | None = None  # gibbs: (draws, k) kept layouts of every chain
    result: tuple | None = None  # (marginals, stderr, rhat) once computed


#: a sampled component counts as converged when every cell's split R-hat is at most this (the
#: threshold Vehtari et al. 2021 recommend) and its standard error is at most the tolerance
RHAT_MAX = 1.01


class ConvergenceWarning(UserWarning):
    """The Gibbs chains of a joint belief stopped at their sweep limit before they converged."""


class JointBelief:
    """Exact posterior over hazard layouts given every path outcome so far (SPEC section 11).

    Parameters
    ----------
    prior : (rows, cols) array of initial P(hazard) in [0, 1]; cells at exactly 0 or 1 stay fixed.
    exact_max : components of at most this many variable cells are enumerated exactly.
    samples, burn_in, thin : Gibbs sweeps kept per round of the sampler over all chains (split
        evenly between them), discarded at the start of each chain, and the spacing of kept sweeps,
        for larger components.
    batches : number of batch means behind the standard error (split evenly between the chains).
    tolerance, max_samples : the chains keep adding rounds of ``samples`` sweeps while a cell's
        standard error exceeds ``tolerance`` or its split R-hat exceeds :data:`RHAT_MAX`, up to
        ``max_samples`` kept sweeps over all chains.
    chains : number of independent Gibbs chains (their split R-hat is the convergence diagnostic).

    Attributes after :meth:`marginals`: ``is_exact`` (every component was enumerated), ``stderr``
    ((rows, cols) Monte Carlo standard error, 0 where exact), ``rhat`` ((rows, cols) split R-hat
    of the sampled cells, 1 where exact) and ``converged`` (every sampled component met
    both thresholds before the sweep limit; a :class:`ConvergenceWarning` says when one did not).
    """

    def __init__(self, prior, *, exact_max: int = 20, samples: int = 500, burn_in: int = 50, thin: int = 1,
                 batches: int = 20, tolerance: float = 0.003, max_samples: int = 20000, chains: int = 4):
        p0 = _check_belief(prior).copy()
        p0.setflags(write=False)
        for key, v, lo in (("exact_max", exact_max, 0), ("samples", samples, 2), ("burn_in", burn_in, 0),
                           ("thin", thin, 1), ("batches", batches, 2), ("chains", chains, 1)):
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < lo:
                raise ValueError(f"{key}={v!r}: must be an integer >= {lo}")
        if exact_max > 26:
            raise ValueError(f"exact_max={exact_max}: must be <= 26 (2^exact_max layouts are enumerated)")
        if batches > samples:
            raise ValueError(f"batches={batches}: must be <= samples={samples}")
        if samples // chains < max(4, -(-batches // chains)):
            raise ValueError(f"samples={samples}: must give each of the chains={chains} at least "
                             f"{max(4, -(-batches // chains))} kept sweeps (samples >= {chains * max(4, -(-batches // chains))})")
        if not isinstance(max_samples, (int, np.integer)) or isinstance(max_samples, bool) or max_samples < samples:
            raise ValueError(f"max_samples={max_samples!r}: must be an integer >= samples={samples}")
        if not (isinstance(tolerance, (int, float)) and not isinstance(tolerance, bool) and tolerance >= 0
                and math.isfinite(tolerance)):
            raise ValueError(f"tolerance={tolerance!r}: must be a finite number >= 0")
        self.prior = p0
        self.exact_max = int(exact_max)
        self.samples = int(samples)
        self.burn_in = int(burn_in)
        self.thin = int(thin)
        self.batches = int(batches)
        self.tolerance = float(tolerance)
        self.max_samples = int(max_samples)
        self.chains = int(chains)
        self.factors: list[Factor] = []
        self.is_exact = True
        self.converged = True
        self.stderr = np.zeros(p0.shape)
        self.rhat = np.ones(p0.shape)
        self._components: list[_Component] | None = None
        self._independent: tuple[np.ndarray, np.ndarray] | None = None  # cells only returns touched, their P
        # the previous call's components by key (a component no outcome touched since is not redone)
        self._done: dict[bytes, _Component] = {}
        # each chain's last state per flat cell (-1: never sampled): the next call's chains start there
        self._last = np.full((self.chains, p0.size), -1, dtype=np.int8)
        self._warned = False
        self._scratch: dict[str, np.ndarray] = {}  # _run_gibbs's buffers, kept between calls (see _buffer)
        # feasibility witnesses (see _feasible): cells proven safe, and whether every factor so
        # far has positive likelihood at the all-safe and at the all-hazard witness layout
        self._proven = np.zeros(p0.size, dtype=bool)
        self._safe_ok = True
        self._hazard_ok = True

    # ------------------------------------------------------------------ observations
    def observe(self, cells, failed, lethality, malfunction, failure_model: str = "per_step") -> None:
        """Add the outcome of one path as a likelihood factor.

        cells : (k, 2) int array of (row, col) in path order; a repeated cell is a revisit.
        failed : bool, True if the robot did not return.
        lethality : scalar or array shaped like the prior, P(fail | step on a hazard).
        malfunction : the robot's gamma (per step for per_step, per deployment for per_path).

        Raises :class:`bapp.belief.ImpossibleOutcome` (and keeps the belief unchanged) when the
        outcome has probability zero given the outcomes so far.
        """
        shape = self.prior.shape
        flat = check_cells(cells, shape)
        lam_map = check_lethality(lethality, shape)
        gamma = check_malfunction(malfunction)
        if not isinstance(failed, (bool, np.bool_)):
            raise ValueError(f"failed must be a bool; got {failed!r}")
        uniq, n = visit_counts(flat)
        lam = lam_map.ravel()[uniq].copy()
        la, lb, c = log_survival_terms(failure_model, lam, n, gamma)
        for a in (uniq, n, lam, la, lb):
            a.setflags(write=False)
        fac = Factor(uniq, n, lam, gamma, bool(failed), failure_model, la, lb, c)
        witness = self._feasible(fac)
        if witness is None:
            what = "failure" if failed else "return"
            p_return = 1.0 if failed else 0.0
            raise ImpossibleOutcome(
                f"a {what} has probability zero under this belief (P(return) = {p_return:.3g})"
            )
        self.factors.append(fac)
        self._proven, self._safe_ok, self._hazard_ok = witness
        self._components = None

    def _feasible(self, fac: Factor):
        """Does some layout have positive posterior probability once `fac` is added?

        Two witness layouts are tried: every variable safe (it explains every return, and every
        failure when gamma > 0), and every variable a hazard except the cells a return through a
        lethality-1 hazard proved safe (it explains zero-malfunction failures). When neither
        fits, the components are enumerated to decide (up to :data:`_MAX_DECIDE` cells; a
        larger component in that case is refused).
        Returns the new witness state ``(proven, safe_ok, hazard_ok)``, or None if impossible.
        """
        p0 = self.prior.ravel()
        proven = self._proven
        if not fac.failed and np.any(fac.la == -np.inf):
            proven = proven.copy()
            proven[fac.cells[fac.la == -np.inf]] = True
        safe = (p0 == 1.0).astype(np.int8)
        hazard = np.where(p0 == 0.0, 0, np.where(p0 == 1.0, 1, np.where(proven, 0, 1))).astype(np.int8)
        safe_ok = self._safe_ok and _factor_ll_py(fac, safe) > -np.inf
        if proven is self._proven:
            hazard_ok = self._hazard_ok and _factor_ll_py(fac, hazard) > -np.inf
        else:  # the hazard witness changed: check every factor again
            hazard_ok = all(_factor_ll_py(f, hazard) > -np.inf for f in self.factors + [fac])
        if safe_ok or hazard_ok:
            return proven, safe_ok, hazard_ok
        if self._build(self.factors + [fac], force_exact=True) is None:
            return None
        return proven, safe_ok, hazard_ok

    # ------------------------------------------------------------------ marginals
    def _build(self, factors: list[Factor], force_exact: bool = False):
        """Split the variables into components and build the kernel arrays of each.

        A return's likelihood S(X) = exp(c + sum_i [X_i la_i + (1 - X_i) lb_i]) is a product of
        per-cell terms: it is folded into the prior of its cells and links none of them. A
        lethality-1 return proves its cells safe (constants 0). Only failures, 1 - S(X), couple
        cells; identical failures are merged into one factor with a multiplicity, and terms of
        constant cells are folded into a factor's constant. Returns ``(components, (cells, P))``
        with the cells no failure touched and their exact posterior, or None when some factor has
        probability zero for every layout.
        """
        p0 = self.prior.ravel()
        size = p0.size
        fixed = p0 == 1.0
        proven = np.zeros(size, dtype=bool)
        t1 = np.zeros(size)  # sum of the returns' log S terms of a cell if a hazard
        t0 = np.zeros(size)  # ... if safe
        touched = np.zeros(size, dtype=bool)
        for f in factors:
            if not f.failed:
                proven[f.cells[f.la == -np.inf]] = True
        if np.any(proven & fixed):
            return None  # a return over a certain lethality-1 hazard
        variable = (p0 > 0.0) & (p0 < 1.0) & ~proven
        for f in factors:
            if not f.failed:
                var = variable[f.cells]
                np.add.at(t1, f.cells[var], f.la[var])
                np.add.at(t0, f.cells[var], f.lb[var])
                touched[f.cells[var]] = True
        parent = np.arange(size)

        def find(a):
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        merged: dict = {}
        in_failure = np.zeros(size, dtype=bool)
        for f in factors:
            if not f.failed:
                continue
            var = variable[f.cells]
            const = f.c
            if not var.all():
                v = np.where(fixed[f.cells[~var]], f.la[~var], f.lb[~var])
                if np.any(v == -np.inf):
                    continue  # S = 0 for every layout: the failure is certain (L = 1)
                const += float(v.sum())
            vc = f.cells[var]
            if vc.size == 0:
                if const >= 0.0:
                    return None
                continue
            order = np.argsort(vc)
            vc, la, lb = vc[order], f.la[var][order], f.lb[var][order]
            key = (vc.tobytes(), la.tobytes(), lb.tobytes(), const)
            if key in merged:
                merged[key][0] += 1
                continue
            merged[key] = [1, vc, la, lb, const, True]
            in_failure[vc] = True
            r0 = find(int(vc[0]))
            for c in vc[1:]:
                rc = find(int(c))
                if rc != r0:
                    lo, hi = min(r0, rc), max(r0, rc)
                    parent[hi] = lo
                    r0 = lo
        with np.errstate(divide="ignore"):
            lp1_all, lp0_all = np.log(p0) + t1, np.log1p(-p0) + t0
        # cells that only returns touched: independent, P = sigmoid(lp1 - lp0) exactly,
        # and cells a lethality-1 return proved safe: P = 0
        ind = np.flatnonzero((touched & ~in_failure) | (proven & (p0 > 0.0)))
        ind_p = np.where(proven[ind], 0.0, expit(lp1_all[ind] - lp0_all[ind]))
        by_root: dict[int, list] = {}
        for entry in merged.values():
            by_root.setdefault(find(int(entry[1][0])), []).append(entry)
        comps = []
        for root in sorted(by_root):
            fs = by_root[root]
            cells = np.unique(np.concatenate([e[1] for e in fs]))
            k = cells.size
            exact = force_exact or k <= self.exact_max
            if force_exact and k > _MAX_DECIDE:
                return None  # too large to decide; treated as impossible
            sizes = np.array([e[1].size for e in fs], dtype=np.int64)
            fptr = np.zeros(len(fs) + 1, dtype=np.int64)
            np.cumsum(sizes, out=fptr[1:])
            fcell = np.searchsorted(cells, np.concatenate([e[1] for e in fs])).astype(np.int64)
            fla = np.concatenate([e[2] for e in fs])
            flb = np.concatenate([e[3] for e in fs])
            fconst = np.array([e[4] for e in fs], dtype=np.float64)
            ffailed = np.array([e[5] for e in fs], dtype=np.bool_)
            fmult = np.array([e[0] for e in fs], dtype=np.float64)
            fac_of_entry = np.repeat(np.arange(len(fs), dtype=np.int64), sizes)
            bit = np.left_shift(1, np.arange(fcell.size) - np.repeat(fptr[:-1], sizes)).astype(np.int64)
            order = np.argsort(fcell, kind="stable")
            cptr = np.zeros(k + 1, dtype=np.int64)
            np.cumsum(np.bincount(fcell, minlength=k), out=cptr[1:])
            lp1, lp0 = lp1_all[cells], lp0_all[cells]
            arrays = (lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult,
                      cptr, fac_of_entry[order], fla[order], flb[order])
            key = b"|".join(a.tobytes() for a in (cells, lp1, lp0, fptr, fcell, fla, flb, fconst, fmult))
            comp = _Component(cells, arrays, exact, key)
            if exact:
                toff = np.zeros(len(fs) + 1, dtype=np.int64)
                np.cumsum(np.left_shift(1, sizes), out=toff[1:])
                if toff[-1] > _MAX_TABLE:
                    comp.exact = False  # the factor tables would not fit: sampled instead
                elif not force_exact and key in self._done and self._done[key].exact:
                    comp.weights, comp.result = self._done[key].weights, self._done[key].result
                else:
                    table = _factor_tables(fptr, fla, flb, fconst, ffailed, fmult, toff)
                    logw = _enumerate(lp1, lp0, cptr, fac_of_entry[order], bit[order], table, toff)
                    if not np.any(logw > -np.inf):
                        return None
                    comp.weights = logw
            comps.append(comp)
        return comps, (ind, ind_p)

    def marginals(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Posterior P(X = 1 | all outcomes) per cell, shaped like the prior (a new array).

        Untouched cells keep their prior. Components larger than ``exact_max`` are sampled with
        ``rng`` (a ``numpy.random.Generator``; None means a generator seeded with 0, so the
        result is always reproducible). A component no outcome changed since the previous call
        keeps its previous result (its posterior is the same). Sets ``is_exact``, ``stderr``,
        ``rhat`` and ``converged``; warns (:class:`ConvergenceWarning`, once per belief) when a
        sampled component did not converge.
        """
        if rng is None:
            rng = np.random.default_rng(0)
        elif not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        built = self._build(self.factors)
        if built is None:  # observe refuses impossible outcomes, so this cannot be reached
            raise ImpossibleOutcome("the outcomes so far have probability zero")
        comps, (ind, ind_p) = built
        out = self.prior.copy().ravel()
        out[ind] = ind_p
        err = np.zeros(out.size)
        rhat = np.ones(out.size)
        exact_all = True
        converged = True
        worst = None
        for comp in comps:
            if comp.exact:
                if comp.result is None:
                    comp.result = (_enum_marginals(comp.weights, comp.cells.size),)
                out[comp.cells] = comp.result[0]
                continue
            exact_all = False
            prev = self._done.get(comp.key)
            if prev is not None and not prev.exact:
                comp.states, comp.result = prev.states, prev.result
            else:
                comp.result = self._run_gibbs(comp, rng)
            mean, se, rh, ok = comp.result
            out[comp.cells] = mean
            err[comp.cells] = se
            rhat[comp.cells] = rh
            if not ok:
                converged = False
                if worst is None or rh.max() > worst[1]:
                    worst = (comp.cells.size, float(rh.max()), float(se.max()))
        # exact fixed points of constants and clipping against rounding
        p0 = self.prior.ravel()
        out = np.where(p0 == 0.0, 0.0, np.where(p0 == 1.0, 1.0, np.clip(out, 0.0, 1.0)))
        self._components = comps
        self._independent = (ind, ind_p)
        self._done = {c.key: c for c in comps}
        self.is_exact = exact_all
        self.converged = converged
        self.stderr = err.reshape(self.prior.shape)
        self.rhat = rhat.reshape(self.prior.shape)
        if worst is not None and not self._warned:
            self._warned = True
            warnings.warn(
                f"joint belief: the Gibbs chains of a {worst[0]}-cell component stopped at "
                f"belief.max_samples={self.max_samples} before converging (split R-hat {worst[1]:.3f}, "
                f"allowed <= {RHAT_MAX}; largest standard error {worst[2]:.3g}, belief.tolerance={self.tolerance:g}); "
                "rows show it in joint_rhat and joint_converged", ConvergenceWarning, stacklevel=2)
        return out.reshape(self.prior.shape)

    def _run_gibbs(self, comp: _Component, rng: np.random.Generator):
        """Run the chains of one component; return (marginals (k,), stderr (k,), rhat (k,), converged).

        Every chain discards ``burn_in`` sweeps (a fifth of it when it resumes from its state at
        the previous posterior, a draw of a posterior one outcome away), then the chains keep ``samples`` sweeps between
        them (every ``thin``-th), and continue by further ``samples`` sweeps while the largest
        standard error exceeds ``tolerance`` or the largest split R-hat exceeds :data:`RHAT_MAX`,
        up to ``max_samples`` kept sweeps in all. The marginal is the mean over every chain's
        kept sweeps; the standard error comes from batch means, each batch inside one chain.
        """
        k = comp.cells.size
        C = self.chains
        per = self.samples // C
        starts, warm = self._starts(comp, rng)
        # the sampler's per-entry constants, once for the run (each call of _gibbs would redo them)
        lp1, lp0, _, _, _, _, _, ffailed, fmult, _, cfac, cla, clb = comp.arrays
        consts = _gibbs_consts(lp1, lp0, ffailed, fmult, cfac, cla, clb, True)
        # a chain resuming from the previous posterior's draw discards a fifth of burn_in
        burns = [self.burn_in // 5 if w else self.burn_in for w in warm]
        rows = self.max_samples // C + per  # the most kept sweeps one chain can reach
        # every chain's kept conditionals: allocated once when that is at most _BUF_MAX doubles
        # (np.empty touches no page before it is written), else grown by doubling
        buf = self._buffer("draws", (C, rows if C * rows * k <= _BUF_MAX else per, k))
        u = np.empty((self.burn_in + per * self.thin) * k)  # each chain call's uniforms
        states = []
        n = 0  # kept sweeps per chain so far
        bpc = max(2, -(-self.batches // C))  # batches per chain
        # the stopping rule asks after every round; running sums answer in O(k) what the
        # diagnostics over every draw so far would (see _Diagnostics), unless too close to call
        diag = None
        if C * (rows + 1) * k <= _DIAG_MAX:  # prefix rows: one more
            diag = _Diagnostics(C, k, rows + 1, (self._buffer("sums", (C, rows + 1, k)),
                                                 self._buffer("squares", (C, rows + 1, k))))
        while True:
            if n + per > buf.shape[1]:
                grown = np.empty((C, 2 * buf.shape[1], k))
                grown[:, :n] = buf[:, :n]
                buf = grown
            for c in range(C):
                uc = u[:(burns[c] + per * self.thin) * k]
                rng.random(out=uc)
                st, starts[c] = _sweeps(*comp.arrays, *consts, starts[c], burns[c], per, self.thin, uc,
                                        buf[c, n:n + per])
                states.append(st)
            if diag is not None:
                diag.add(buf[:, n:n + per])
            n += per
            kept = n * C
            burns = [0] * C
            stop = diag.decide(self.tolerance, bpc) if diag is not None else None
            if stop is None:
                draws = buf[:, :n]  # (C, n, k)
                stop = bool(_batch_stderr(draws, bpc).max() <= self.tolerance and split_rhat(draws).max() <= RHAT_MAX)
            if stop:
                break
            if kept + per * C > self.max_samples:
                break
        draws = buf[:, :n]  # (C, n, k)
        mean, err, rh = _final_summaries(draws, bpc)
        ok = bool(err.max() <= self.tolerance and rh.max() <= RHAT_MAX)
        for c in range(C):
            self._last[c, comp.cells] = starts[c]
        comp.states = np.concatenate(states)
        return mean, err, rh, ok

    def _buffer(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """An uninitialised float array of this shape, the same memory on every call with this name.

        Each round of a trial samples its components afresh; new arrays of the sweep limit's size
        (16 MB each at 10x10) come from the kernel as zeroed pages on every call, and zeroing them
        cost more than the arithmetic around the sampler (measured on the meanfield preset).
        """
        size = math.prod(shape)
        flat = self._scratch.get(name)
        if flat is None or flat.size < size:
            flat = self._scratch[name] = np.empty(size)
        return flat[:size].reshape(shape)

    def _starts(self, comp: _Component, rng: np.random.Generator) -> tuple[list[np.ndarray], list[bool]]:
        """Each chain's first layout, and whether it resumes: where the chain was at the previous
        call (cells it had not seen take the witness's value), when that has positive probability;
        else a witness.

        Witnesses (layouts of positive probability) are all safe, and all hazards but the cells
        proven safe; on a first call the chains alternate between the two that fit, so they start
        far apart and the split R-hat can see a chain that stays in one mode.
        """
        lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed = comp.arrays[:8]
        k = lp1.size
        m = fconst.size
        fin, hard, ll = np.empty(m), np.empty(m, np.int64), np.empty(m)

        def feasible(X):
            if np.any((X == 1) & (lp1 == -np.inf)) or np.any((X == 0) & (lp0 == -np.inf)):
                return False
            _, ninf = _resync(X, fptr, fcell, fla, flb, fconst, ffailed, fin, hard, ll)
            return ninf == 0

        witnesses = [X for X in (np.zeros(k, np.int8), np.ones(k, np.int8)) if feasible(X)]
        if not witnesses:
            raise ImpossibleOutcome("no start layout of positive probability found for the Gibbs sampler")
        out, warm = [], []
        for c in range(self.chains):
            w = witnesses[c % len(witnesses)]
            last = self._last[c, comp.cells]
            X = np.where(last >= 0, last, w).astype(np.int8)
            warm.append(bool((last >= 0).any()) and feasible(X))
            out.append(X if warm[-1] else w.copy())
        return out, warm

    # ------------------------------------------------------------------ joint samples
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n layouts drawn from the posterior, as a (n, rows, cols) bool array.

        Components enumerated exactly are sampled exactly, and so are the cells only returns
        touched (independent given the outcomes); a Gibbs component contributes kept chain states
        of the last :meth:`marginals` call (drawn uniformly with replacement, over every chain);
        untouched cells are independent draws from the prior and constants keep their value.
        Calls :meth:`marginals` first when an outcome arrived since the last call.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        if self._components is None:
            self.marginals(rng)
        p = self.prior.copy().ravel()
        ind, ind_p = self._independent
        p[ind] = ind_p
        out = rng.random((n, p.size)) < p
        for comp in self._components:
            k = comp.cells.size
            if comp.exact:
                cdf = np.cumsum(comp.weights)
                t = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), cdf.size - 1)
                bits = ((t[:, None] >> np.arange(k)[None, :]) & 1).astype(bool)
            else:
                bits = comp.states[rng.integers(0, comp.states.shape[0], size=n)].astype(bool)
            out[:, comp.cells] = bits
        return out.reshape((n,) + self.prior.shape)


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
#: largest chains x kept sweeps x cells for which _run_gibbs keeps running sums (two arrays of
#: that many doubles beside the draws); larger components compute the diagnostics directly
_DIAG_MAX = 1 << 22
#: largest chains x kept sweeps x cells of the draws buffer allocated at once (8 MB x 8)
_BUF_MAX = 1 << 23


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


def _factor_ll_py(f: Factor, X: np.ndarray) -> float:
    """log L of factor f at the flat layout X (int 0/1 over all cells)."""
    x = X[f.cells].astype(bool)
    terms = np.where(x, f.la, f.lb)
    if np.any(terms == -np.inf):
        return 0.0 if f.failed else -np.inf
    log_S = f.c + float(np.sum(terms))
    if not f.failed:
        return log_S
    return float(_log1mexp(log_S))
