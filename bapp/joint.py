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
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from .belief import (ImpossibleOutcome, _check_belief, check_cells, check_lethality, check_malfunction,
                     visit_counts)

_MAX_TABLE = 1 << 23  # largest total size of one component's factor tables (doubles)
_MAX_DECIDE = 22  # largest component enumerated to decide whether an outcome is possible

__all__ = ["JointBelief", "FAILURE_MODELS", "log_survival_terms", "ImpossibleOutcome"]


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


@njit(cache=True, nogil=True)
def _gibbs(lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult, cptr, cfac, cla, clb,
           X0, burn_in, samples, thin, u):
    """Systematic-scan Gibbs sampler over k variables, started at the layout X0.

    Returns (pis, states, X): pis (samples, k) holds P(X_i = 1 | X_-i) at each cell's update in
    every kept sweep (their average is the Rao-Blackwellised marginal), states (samples, k) the
    layout after each kept sweep, X the final layout. u holds (burn_in + samples * thin) * k
    uniforms in [0, 1).

    Each factor keeps its S and 1 - S; flipping cell i multiplies S by the entry's constant
    exp(la - lb) (or its inverse), so a conditional needs one exponential per cell, not per
    factor. Entries with a -inf term (lethality 1) take the exact log-space route. A factor
    standing for fmult identical outcomes counts fmult times.
    """
    k = lp1.shape[0]
    m = fconst.shape[0]
    n_e = cla.shape[0]
    hard_e = np.zeros(n_e, dtype=np.bool_)
    up_r = np.zeros(n_e)  # S multiplier when the cell turns hazard
    up_1mr = np.zeros(n_e)  # 1 - up_r
    dn_r = np.zeros(n_e)  # S multiplier when the cell turns safe
    dn_1mr = np.zeros(n_e)
    for e in range(n_e):
        if cla[e] == -np.inf or clb[e] == -np.inf:
            hard_e[e] = True
        else:
            dd = cla[e] - clb[e]
            up_r[e] = math.exp(dd)
            up_1mr[e] = -math.expm1(dd)
            dn_r[e] = math.exp(-dd)
            dn_1mr[e] = -math.expm1(-dd)
    X = X0.copy()
    fin = np.empty(m)
    hard = np.empty(m, dtype=np.int64)
    S = np.empty(m)
    omS = np.empty(m)
    _resync_s(X, fptr, fcell, fla, flb, fconst, fin, hard, S, omS)
    total = burn_in + samples * thin
    pis = np.empty((samples, k))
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
            for e in range(cptr[i], cptr[i + 1]):
                f = cfac[e]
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
                if cur:
                    r = dn_r[e]
                    omr = dn_1mr[e]
                else:
                    r = up_r[e]
                    omr = up_1mr[e]
                if ffailed[f]:
                    rho = (omS[f] + S[f] * omr) / omS[f]
                else:
                    rho = r
                if rho <= 0.0:
                    inf_alt += 1
                    continue
                prod *= rho if fmult[f] == 1.0 else rho ** fmult[f]
                if prod > 1e150 or prod < 1e-150:
                    logacc += math.log(prod)
                    prod = 1.0
            lr = logacc + math.log(prod)  # log L(alt) - log L(cur)
            d = lp1[i] - lp0[i]
            if inf_alt > 0 and inf_cur > 0:
                pi = float(cur)
            else:
                if inf_alt > 0:
                    pi = float(cur)
                elif inf_cur > 0:
                    pi = float(1 - cur)
                else:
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
                        S[f] = math.exp(fin[f])
                        omS[f] = -math.expm1(fin[f])
                    else:
                        S[f] = 0.0
                        omS[f] = 1.0
        if keep:
            for i in range(k):
                states[kept, i] = X[i]
            kept += 1
    return pis, states, X


# ---------------------------------------------------------------------------- components
@dataclass
class _Component:
    cells: np.ndarray  # (k,) flat indices of the variables
    arrays: tuple  # kernel inputs: lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult, cptr, cfac, cla, clb
    exact: bool
    weights: np.ndarray | None = None  # exact: log weights, then normalised weights, per layout (bit i = X_i)
    states: np.ndarray | None = None  # gibbs: (samples, k) kept layouts


class JointBelief:
    """Exact posterior over hazard layouts given every path outcome so far (SPEC section 11).

    Parameters
    ----------
    prior : (rows, cols) array of initial P(hazard) in [0, 1]; cells at exactly 0 or 1 stay fixed.
    exact_max : components of at most this many variable cells are enumerated exactly.
    samples, burn_in, thin : Gibbs sweeps kept per round, discarded at the start, and the spacing
        of kept sweeps, for larger components.
    batches : number of batches of the batch-means standard error.
    tolerance, max_samples : the chain keeps adding rounds of ``samples`` sweeps while a cell's
        standard error exceeds ``tolerance``, up to ``max_samples`` kept sweeps.

    Attributes after :meth:`marginals`: ``is_exact`` (every component was enumerated) and
    ``stderr`` ((rows, cols) Monte Carlo standard error, 0 where exact).
    """

    def __init__(self, prior, *, exact_max: int = 20, samples: int = 500, burn_in: int = 50, thin: int = 1,
                 batches: int = 20, tolerance: float = 0.003, max_samples: int = 20000):
        p0 = _check_belief(prior).copy()
        p0.setflags(write=False)
        for key, v, lo in (("exact_max", exact_max, 0), ("samples", samples, 2), ("burn_in", burn_in, 0),
                           ("thin", thin, 1), ("batches", batches, 2)):
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < lo:
                raise ValueError(f"{key}={v!r}: must be an integer >= {lo}")
        if exact_max > 26:
            raise ValueError(f"exact_max={exact_max}: must be <= 26 (2^exact_max layouts are enumerated)")
        if batches > samples:
            raise ValueError(f"batches={batches}: must be <= samples={samples}")
        if not isinstance(max_samples, (int, np.integer)) or max_samples < samples:
            raise ValueError(f"max_samples={max_samples!r}: must be an integer >= samples={samples}")
        if not (isinstance(tolerance, (int, float)) and tolerance >= 0 and math.isfinite(tolerance)):
            raise ValueError(f"tolerance={tolerance!r}: must be a finite number >= 0")
        self.prior = p0
        self.exact_max = int(exact_max)
        self.samples = int(samples)
        self.burn_in = int(burn_in)
        self.thin = int(thin)
        self.batches = int(batches)
        self.tolerance = float(tolerance)
        self.max_samples = int(max_samples)
        self.factors: list[Factor] = []
        self.is_exact = True
        self.stderr = np.zeros(p0.shape)
        self._components: list[_Component] | None = None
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

        Outcomes with the same cells, terms and outcome are merged into one factor with a
        multiplicity; terms of constant cells are folded into the factor's constant. Returns the
        list of components, or None when some factor has probability zero for every layout.
        """
        p0 = self.prior.ravel()
        variable = (p0 > 0.0) & (p0 < 1.0)
        fixed = p0 == 1.0
        parent = np.arange(p0.size)

        def find(a):
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        merged: dict = {}
        for f in factors:
            var = variable[f.cells]
            const = f.c
            if not var.all():
                v = np.where(fixed[f.cells[~var]], f.la[~var], f.lb[~var])
                if np.any(v == -np.inf):
                    if not f.failed:
                        return None
                    continue  # S = 0 for every layout: the failure is certain (L = 1)
                const += float(v.sum())
            vc = f.cells[var]
            if vc.size == 0:
                if f.failed and const >= 0.0:
                    return None
                continue
            order = np.argsort(vc)
            vc, la, lb = vc[order], f.la[var][order], f.lb[var][order]
            key = (vc.tobytes(), la.tobytes(), lb.tobytes(), const, f.failed)
            if key in merged:
                merged[key][0] += 1
                continue
            merged[key] = [1, vc, la, lb, const, f.failed]
            r0 = find(int(vc[0]))
            for c in vc[1:]:
                rc = find(int(c))
                if rc != r0:
                    lo, hi = min(r0, rc), max(r0, rc)
                    parent[hi] = lo
                    r0 = lo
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
            p = p0[cells]
            lp1, lp0 = np.log(p), np.log1p(-p)
            comp = _Component(cells, (lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult,
                                      cptr, fac_of_entry[order], fla[order], flb[order]), exact)
            if exact:
                toff = np.zeros(len(fs) + 1, dtype=np.int64)
                np.cumsum(np.left_shift(1, sizes), out=toff[1:])
                if toff[-1] > _MAX_TABLE:
                    comp.exact = False  # the factor tables would not fit: sampled instead
                else:
                    table = _factor_tables(fptr, fla, flb, fconst, ffailed, fmult, toff)
                    logw = _enumerate(lp1, lp0, cptr, fac_of_entry[order], bit[order], table, toff)
                    if not np.any(logw > -np.inf):
                        return None
                    comp.weights = logw
            comps.append(comp)
        return comps

    def marginals(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Posterior P(X = 1 | all outcomes) per cell, shaped like the prior (a new array).

        Untouched cells keep their prior. Components larger than ``exact_max`` are sampled with
        ``rng`` (a ``numpy.random.Generator``; None means a generator seeded with 0, so the
        result is always reproducible). Sets ``is_exact`` and ``stderr``.
        """
        if rng is None:
            rng = np.random.default_rng(0)
        elif not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        comps = self._build(self.factors)
        if comps is None:  # observe refuses impossible outcomes, so this cannot be reached
            raise ImpossibleOutcome("the outcomes so far have probability zero")
        out = self.prior.copy().ravel()
        err = np.zeros(out.size)
        exact_all = True
        for comp in comps:
            if comp.exact:
                w = comp.weights
                out[comp.cells] = _enum_marginals(w, comp.cells.size)
            else:
                exact_all = False
                mean, se, states = self._run_gibbs(comp, rng)
                comp.states = states
                out[comp.cells] = mean
                err[comp.cells] = se
        # exact fixed points of constants and clipping against rounding
        p0 = self.prior.ravel()
        out = np.where(p0 == 0.0, 0.0, np.where(p0 == 1.0, 1.0, np.clip(out, 0.0, 1.0)))
        self._components = comps
        self.is_exact = exact_all
        self.stderr = err.reshape(self.prior.shape)
        return out.reshape(self.prior.shape)

    def _run_gibbs(self, comp: _Component, rng: np.random.Generator):
        """Run the chain of one component; return (marginals (k,), stderr (k,), states).

        After ``burn_in`` sweeps the chain keeps ``samples`` sweeps (every ``thin``-th), then
        continues by further ``samples`` sweeps while the largest batch-means standard error
        exceeds ``tolerance``, up to ``max_samples`` kept sweeps in all.
        """
        k = comp.cells.size
        X = self._start(comp)
        burn = self.burn_in
        pis, states = [], []
        kept = 0
        while True:
            u = rng.random((burn + self.samples * self.thin) * k)
            pi, st, X = _gibbs(*comp.arrays, X, burn, self.samples, self.thin, u)
            pis.append(pi)
            states.append(st)
            kept += self.samples
            burn = 0
            allpi = pis[0] if len(pis) == 1 else np.concatenate(pis)
            err = _batch_stderr(allpi, self.batches)
            if err.max() <= self.tolerance or kept + self.samples > self.max_samples:
                break
        return allpi.mean(axis=0), err, np.concatenate(states) if len(states) > 1 else states[0]

    @staticmethod
    def _start(comp: _Component) -> np.ndarray:
        """A layout of positive probability: all safe, or all hazards but the proven-safe cells."""
        lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed = comp.arrays[:8]
        k = lp1.size
        proven = np.zeros(k, dtype=bool)
        for f in range(fconst.size):
            if not ffailed[f]:
                e = slice(fptr[f], fptr[f + 1])
                proven[fcell[e][fla[e] == -np.inf]] = True
        for X in (np.zeros(k, np.int8), (~proven).astype(np.int8)):
            fin, hard, ll = np.empty(fconst.size), np.empty(fconst.size, np.int64), np.empty(fconst.size)
            _, ninf = _resync(X, fptr, fcell, fla, flb, fconst, ffailed, fin, hard, ll)
            if ninf == 0:
                return X
        raise ImpossibleOutcome("no start layout of positive probability found for the Gibbs sampler")

    # ------------------------------------------------------------------ joint samples
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n layouts drawn from the posterior, as a (n, rows, cols) bool array.

        Components enumerated exactly are sampled exactly; a Gibbs component contributes kept
        chain states of the last :meth:`marginals` call (drawn uniformly with replacement);
        untouched cells are independent draws from the prior and constants keep their value.
        Calls :meth:`marginals` first when an outcome arrived since the last call.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        if self._components is None:
            self.marginals(rng)
        p0 = self.prior.ravel()
        out = rng.random((n, p0.size)) < p0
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


def _batch_stderr(x: np.ndarray, batches: int) -> np.ndarray:
    """Batch-means standard error of the column means of x (n, k): n split into equal batches."""
    n = x.shape[0] // batches * batches
    means = x[:n].reshape(batches, -1, x.shape[1]).mean(axis=1)
    return means.std(axis=0, ddof=1) / math.sqrt(batches)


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
