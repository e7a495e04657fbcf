"""The numba kernels of the joint belief: factor tables, exact enumeration, the Gibbs sampler.

The exact route builds each component's factor tables (:func:`_factor_tables`) and walks all
2^k layouts in Gray-code order in log space (:func:`_enumerate`, :func:`_enum_marginals`). The
sampled route is a systematic-scan Gibbs sampler (:func:`_gibbs`: its constants
:func:`_gibbs_consts`, then the sweeps :func:`_gibbs_core`) that keeps each factor's log
survival up to date as one cell flips (:func:`_resync`, :func:`_resync_s`, :func:`_times_ratio`).

The kernels share one flat layout of a component's factors (``fptr``, ``fcell``, ``fla``, ``flb``,
``fconst``, ``ffailed``, ``fmult``) and of the factors of each cell (``cptr``, ``cfac``, ``cla``,
``clb``), which :meth:`bapp.joint.JointBelief._build` makes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit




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
