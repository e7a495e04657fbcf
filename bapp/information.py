"""Expected information of a path: the planning objectives of docs/model.md §4.

For a path with distinct cells U the outcome (returned / failed) splits every belief p_i into
the two posteriors of :mod:`bapp.belief`, p_i^0 (returned, probability S) and p_i^1 (failed,
probability 1 - S). An objective is the expected drop of a per-cell entropy over U:

* ``shannon``   sum_i H(p_i) - S H(p_i^0) - (1 - S) H(p_i^1)            (Std-ITP)
* ``be_prior``  the same Shannon formula on the Prelec-distorted belief w(p_i; alpha):
                every p_i is replaced by w(p_i) before S and the posteriors are formed
* ``be_literal`` sum_i H_B(p_i) - S H_B(p_i^0) - (1 - S) H_B(p_i^1) with the true posteriors

At alpha = 1 both behavioral objectives are ``shannon`` exactly.

Every objective follows the failure model of the world (docs/model.md §10). ``per_step``: a safe
cell is survived with 1 - gamma per step, b_i = (1 - gamma)^n_i. ``per_path``: the robot
malfunctions at most once per deployment, so b_i = 1 and S = (1 - gamma) prod_i s_i. The
posteriors keep the same form in S and s_i, and so does the closed form of :func:`_finish_sa`
(its derivation uses only p_i a_i + (1 - p_i) b_i = s_i), so one set of kernels serves both:
the tables carry the per-step safe-cell survival and ``log_path``, the log of the factor the
failure model puts on S as a whole (0 for per_step, ln(1 - gamma) for per_path).

The numbers are computed by numba kernels (one implementation of the formula, shared by
:func:`path_gain`, :func:`path_gains` and the beam search of :mod:`bapp.model.search`); the tests
check them against brute-force Bayes over every hazard layout.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from numba import njit

from bapp import entropy as _entropy
from bapp._scratch import Reusable
from bapp._split import run_parts
from bapp.belief import _check_belief, check_cells, check_failure_model, check_lethality, check_malfunction

OBJECTIVES = ("shannon", "be_prior", "be_literal")
_ENT_SHANNON = 0
_ENT_BEHAVIORAL = 1


# ---------------------------------------------------------------------------- scalar kernels
@njit(cache=True, nogil=True)
def _h(p):
    if p <= 0.0 or p >= 1.0:
        return 0.0
    return -(p * math.log(p) + (1.0 - p) * math.log1p(-p))


_LN2 = math.log(2.0)


@njit(cache=True, nogil=True)
def _neg_w_log_w(nl, alpha, beta):
    # -w ln w with w = exp(-beta (-ln q)^alpha), given nl = -ln q: equals w * beta * nl^alpha
    if nl <= 0.0 or nl == math.inf:
        return 0.0
    if math.isinf(beta):  # alpha above ~1937: beta overflowed; the equal form stays exact
        t = _LN2 * (nl / _LN2) ** alpha
    else:
        t = beta * nl ** alpha
    return math.exp(-t) * t if t < math.inf else 0.0


@njit(cache=True, nogil=True)
def _hb(p, alpha, beta):
    # -ln(1 - p) from log1p: from the rounded 1 - p it would lose the digits of a small p
    if p <= 0.0 or p >= 1.0:
        return 0.0
    return _neg_w_log_w(-math.log(p), alpha, beta) + _neg_w_log_w(-math.log1p(-p), alpha, beta)


@njit(cache=True, nogil=True)
def _ent(p, code, alpha, beta):
    if code == 0:
        return _h(p)
    return _hb(p, alpha, beta)


@njit(cache=True, nogil=True)
def _clip01(x):
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit(cache=True, nogil=True)
def _posterior(pc, x):
    """A posterior x of belief pc: exactly pc where pc is 0 or 1 (as in bapp.belief), else x clipped.

    At pc = 1 the formulas give 1 - 1 ulp, which Shannon entropy turns into ~1e-15 nats
    but the behavioral entropy into a large value (0.29 nats at alpha = 0.25).
    """
    if pc <= 0.0:
        return 0.0
    if pc >= 1.0:
        return 1.0
    return _clip01(x)


# ---------------------------------------------------------------------------- cell tables
@dataclass(frozen=True)
class CellTables:
    """Per-cell quantities of one (belief, lethality, gamma, objective, alpha), flat arrays.

    ``p`` is the belief the formula runs on (the Prelec-distorted one for ``be_prior``);
    ``log1m_lam`` = ln(1 - lambda); ``log1m_gamma`` = ln of the survival of one step on a safe
    cell (ln(1 - gamma) for per_step, 0 for per_path); ``log_path`` = ln of the factor on S of
    the whole path (0 for per_step, ln(1 - gamma) for per_path); ``log_s1``, ``ent_p``, ``ent_p0`` are ln s_i, the entropy
    of p_i and of its return posterior for a single visit (the common, self-avoiding case);
    ``r`` = a_i / s_i, ``q`` = b_i / s_i and ``cterm`` = p r ln p + (1 - p) q ln(1 - p) feed the
    closed form of the Shannon objective for self-avoiding paths (see :func:`_finish_sa`).
    """

    p: np.ndarray
    log1m_lam: np.ndarray
    log1m_gamma: float
    log_s1: np.ndarray
    ent_p: np.ndarray
    ent_p0: np.ndarray
    r: np.ndarray
    q: np.ndarray
    cterm: np.ndarray
    ent_code: int
    alpha: float
    beta: float
    log_path: float = 0.0
    failure_model: str = "per_step"


@njit(cache=True, nogil=True)
def _log_survival(pc, la, lb):
    """``(ln s, s)`` of a cell's survival s = pc e^la + (1 - pc) e^lb, without cancellation.

    Where s >= 1/2 its complement pc (1 - e^la) + (1 - pc)(1 - e^lb) is formed with expm1 and
    ln s = log1p(-complement) stays exact near 1; below, s is the sum itself (non-negative terms),
    so a small survival keeps its relative precision instead of being 1 - (a number near 1).
    """
    oms = pc * (-math.expm1(la)) + (1.0 - pc) * (-math.expm1(lb))
    if oms <= 0.5:
        return math.log1p(-oms), 1.0 - oms
    s = pc * math.exp(la) + (1.0 - pc) * math.exp(lb)
    return (math.log(s) if s > 0.0 else -math.inf), s


@njit(cache=True, nogil=True)
def _prelec_into(p, alpha, beta, out, cells=None):
    """out = bapp.entropy.prelec(p, alpha) for a validated p, with numpy's operations in its
    order: -ln w = beta (-ln p)^alpha (ln 2 ((-ln p) / ln 2)^alpha once beta overflowed), 0 where
    -ln p <= 0 and inf where it is inf, then w = exp(-(-ln w)).

    numpy 2 takes a power of 1/2 as a square root and of 2 as a product (the C library's pow
    differs from both in the last bit now and then); so does this loop. ``cells``: only these
    cells (every cell when None)."""
    for i in range(p.shape[0] if cells is None else cells.shape[0]):
        c = i if cells is None else cells[i]
        nl = -math.log(p[c]) if p[c] > 0.0 else math.inf
        if nl <= 0.0:
            nlw = 0.0
        elif nl == math.inf:
            nlw = math.inf
        elif math.isfinite(beta):
            if alpha == 0.5:
                nlw = beta * math.sqrt(nl)
            elif alpha == 2.0:
                nlw = beta * (nl * nl)
            else:
                nlw = beta * nl ** alpha
        else:
            nlw = _LN2 * (nl / _LN2) ** alpha
        out[c] = math.exp(-nlw)


@njit(cache=True, nogil=True)
def _fill_tables(p, log1m_lam, log1m_gamma, code, alpha, beta, log_s1, ent_p, ent_p0, r, q, cterm, cells=None):
    # per cell: _log_survival, _ent(p), _ent of the return posterior and the closed form's term,
    # with the same operations on the same values; what does not change from cell to cell is
    # taken once: the terms of gamma, those of a lethality equal to the previous cell's, and
    # ln p and ln(1 - p), which the entropy and cterm share. cells: only these (None: all)
    b = math.exp(log1m_gamma)
    omb = -math.expm1(log1m_gamma)
    la_prev = math.nan
    oma = 0.0
    a = 0.0
    for i in range(p.shape[0] if cells is None else cells.shape[0]):
        c = i if cells is None else cells[i]
        la = log1m_lam[c]
        if la != la_prev:  # never true for NaN, which validation refuses
            oma = -math.expm1(la)
            a = math.exp(la)
            la_prev = la
        pc = p[c]
        lp = math.log(pc) if pc > 0.0 else 0.0
        lq = math.log1p(-pc) if pc < 1.0 else 0.0
        # _log_survival(pc, la, log1m_gamma)
        oms = pc * oma + (1.0 - pc) * omb
        if oms <= 0.5:
            log_s1[c] = math.log1p(-oms)
            s = 1.0 - oms
        else:
            s = pc * a + (1.0 - pc) * b
            log_s1[c] = math.log(s) if s > 0.0 else -math.inf
        # _ent(pc): _h or _hb, from the logs above
        if pc <= 0.0 or pc >= 1.0:
            ent_p[c] = 0.0
        elif code == 0:
            ent_p[c] = -(pc * lp + (1.0 - pc) * lq)
        else:
            ent_p[c] = _neg_w_log_w(-lp, alpha, beta) + _neg_w_log_w(-lq, alpha, beta)
        if s > 0.0:
            ent_p0[c] = _ent(_posterior(pc, pc * a / s), code, alpha, beta)
            r[c] = a / s
            q[c] = b / s
        else:
            ent_p0[c] = 0.0
            r[c] = 0.0
            q[c] = 0.0
        cterm[c] = pc * r[c] * lp + (1.0 - pc) * q[c] * lq


def cell_tables(belief, lethality, malfunction, objective: str = "shannon", alpha: float = 1.0,
                failure_model: str = "per_step") -> CellTables:
    """Validate the inputs of an objective and precompute its per-cell tables."""
    b = _check_belief(belief)
    lam = check_lethality(lethality, b.shape)
    gamma = check_malfunction(malfunction)
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; got {objective!r}")
    a = float(_entropy.check_alpha(alpha))
    check_failure_model(failure_model)
    return _tables_unchecked(b.ravel(), lam.ravel(), gamma, objective, a, failure_model)


def _log1m_lam(lam_flat) -> np.ndarray:
    # ln(1 - lambda) per cell; divide: lambda = 1 gives -inf; under: a subnormal lambda gives a
    # subnormal log, which numpy (2.4 and later) reports as an underflow in log1p
    with np.errstate(divide="ignore", under="ignore"):
        return np.log1p(-np.ascontiguousarray(lam_flat, dtype=np.float64))


#: Prelec's beta by alpha, as prelec_beta gives it (a numpy call per table otherwise: 7 us)
_BETA: dict = {}


def _key_terms(gamma, objective, alpha, failure_model):
    """What a table's key (malfunction, objective, alpha, failure model) sets before its loops:
    (prelec, code, alpha, beta, ln(1 - gamma) per step, log_path). prelec: p is weighted
    (be_prior at alpha != 1); code: the entropy of be_literal at alpha != 1, else Shannon's."""
    beta = _BETA.get(alpha)
    if beta is None:
        beta = _BETA.setdefault(alpha, float(_entropy.prelec_beta(alpha)))
    code = _ENT_BEHAVIORAL if (objective == "be_literal" and alpha != 1.0) else _ENT_SHANNON
    if failure_model == "per_path":  # safe cells never fail; S as a whole carries the malfunction
        log1m_gamma, log_path = 0.0, math.log1p(-gamma)
    else:
        log1m_gamma, log_path = math.log1p(-gamma), 0.0
    return objective == "be_prior" and alpha != 1.0, code, float(alpha), beta, log1m_gamma, log_path


def _tables_unchecked(p_flat, lam_flat, gamma, objective, alpha, failure_model="per_step",
                      log1m_lam=None, out=None, cells=None) -> CellTables:
    """The tables of :func:`cell_tables` on validated flat inputs; ``log1m_lam``, when given, is
    ``_log1m_lam(lam_flat)`` (a caller with many tables on one lethality takes it once).
    ``out``: a C-contiguous (6, cells) array that receives p, log_s1, ent_p0, r, q and cterm
    (the rows the batch kernel reads), which the tables are then views of. ``cells`` (with
    ``out``): an int64 array of the only cells computed; the others are left as they were, so
    such tables are for a reader that reads nothing else (the batch kernel)."""
    if cells is not None and out is None:
        raise ValueError("cells needs out: tables of some cells only are written into a caller's rows")
    prelec, code, _, beta, log1m_gamma, log_path = _key_terms(gamma, objective, alpha, failure_model)
    if out is not None:
        p = out[0]
        if prelec:
            _prelec_into(np.ascontiguousarray(p_flat, dtype=np.float64), alpha, beta, p, cells)
        else:
            p[:] = p_flat
    elif prelec:
        p = np.empty(len(p_flat))
        _prelec_into(np.ascontiguousarray(p_flat, dtype=np.float64), alpha, beta, p)
    else:
        p = np.ascontiguousarray(p_flat, dtype=np.float64)
    if log1m_lam is None:
        log1m_lam = _log1m_lam(lam_flat)
    n = p.shape[0]
    ent_p = np.empty(n)
    if out is not None:
        log_s1, ent_p0, r, q, cterm = out[1], out[2], out[3], out[4], out[5]
    else:
        log_s1, ent_p0 = np.empty(n), np.empty(n)
        r, q, cterm = np.empty(n), np.empty(n), np.empty(n)
    _fill_tables(p, log1m_lam, log1m_gamma, code, alpha, beta, log_s1, ent_p, ent_p0, r, q, cterm, cells)
    return CellTables(p, log1m_lam, log1m_gamma, log_s1, ent_p, ent_p0, r, q, cterm, code, alpha, beta,
                      log_path, failure_model)


@njit(cache=True, nogil=True)
def _stack_into(p_flat, log1m_lam, prelec, codes, alphas, betas, log1m_gammas, keys, tabs, cells):
    """The tables of keys ``keys`` (indices into the per-key arrays and rows of ``tabs``) at
    ``cells``, as _tables_unchecked(out=tabs[g], cells=cells) writes them, in one call."""
    ent_p = np.empty(p_flat.shape[0])
    for i in range(keys.shape[0]):
        g = keys[i]
        p = tabs[g, 0]
        if prelec[g]:
            _prelec_into(p_flat, alphas[g], betas[g], p, cells)
        else:
            for c in range(p_flat.shape[0]):
                p[c] = p_flat[c]
        _fill_tables(p, log1m_lam, log1m_gammas[g], codes[g], alphas[g], betas[g], tabs[g, 1], ent_p, tabs[g, 2],
                     tabs[g, 3], tabs[g, 4], tabs[g, 5], cells)


class TableCache:
    """Cell tables of one belief for every (gamma, objective, alpha, failure model) asked, shared by threads.

    The robots of a team round plan on one belief array: its tables are computed once, on
    first request, under a lock, and ln(1 - lambda) once for all of them. A request with
    another belief or lethality array (by identity: callers build a new array rather than
    editing one) starts the cache afresh. :meth:`stacked` gives a round's tables as the one
    array the batch kernel reads, computed in place, on several threads.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._for: tuple = (None, None)
        self._tables: dict = {}
        self._log1m = None
        self._stack = Reusable()  # the memory stacked() fills

    def _reset(self, belief, lethality):
        # under the lock: the cache of this (belief, lethality)
        b, lam = self._for
        if b is not belief or lam is not lethality:
            self._for = (belief, lethality)
            self._tables = {}
            self._log1m = None
        if self._log1m is None:
            self._log1m = _log1m_lam(lethality)
        return self._log1m

    def get(self, belief, lethality, malfunction, objective, alpha, failure_model="per_step") -> CellTables:
        with self._lock:
            l1 = self._reset(belief, lethality)
            key = (malfunction, objective, alpha, failure_model)
            if key not in self._tables:
                self._tables[key] = _tables_unchecked(belief, lethality, malfunction, objective, alpha, failure_model,
                                                      log1m_lam=l1)
            return self._tables[key]

    def stacked(self, belief, lethality, keys, threads: int = 1, cells=None):
        """The tables of ``keys`` ((malfunction, objective, alpha, failure model) each, no
        repeats) as the batch kernel reads them: ``(tabs, log_paths)`` with tabs[g] the rows p,
        log_s1, ent_p0, r, q, cterm of key g, shape (len(keys), 6, cells).

        A table not cached yet is computed straight into its rows (and cached as views of
        them), on up to ``threads`` threads (numpy and a kernel that release the GIL); a cached
        one is copied in. The values are those :meth:`get` returns, whichever thread made them.
        ``cells`` (an int64 array): the tables not cached are computed at these cells only, for
        a kernel that reads no other (a team round's robots reach a twelfth of their window),
        and are not cached.
        """
        n = len(belief)
        log_paths = np.empty(len(keys))
        with self._lock:
            l1 = self._reset(belief, lethality)
            have = [self._tables.get(k) for k in keys]
        # the last round's buffer once its tables are gone (bapp._scratch: no fresh pages a round)
        tabs = self._stack.take((len(keys), 6, n), np.float64)
        for g, t in enumerate(have):
            if t is not None:
                for j, row in enumerate((t.p, t.log_s1, t.ent_p0, t.r, t.q, t.cterm)):
                    tabs[g, j] = row
                log_paths[g] = t.log_path
        todo = [g for g, t in enumerate(have) if t is None]
        if cells is not None:  # not cached: one compiled call per thread, no per-key Python
            terms = [_key_terms(*k) for k in keys]
            arrays = [np.array([t[j] for t in terms], dtype=dt)
                      for j, dt in enumerate((np.bool_, np.int64, np.float64, np.float64, np.float64))]
            for g in todo:
                log_paths[g] = terms[g][5]
            p_flat = np.ascontiguousarray(belief, dtype=np.float64)
            parts = np.array_split(np.asarray(todo, dtype=np.int64), max(1, min(int(threads), len(todo))))

            def run(part):
                _stack_into(p_flat, l1, *arrays, part, tabs, cells)

            run_parts(lambda j: run(parts[j]), len(parts))
            return tabs, log_paths

        def make(g):
            return _tables_unchecked(belief, lethality, *keys[g], log1m_lam=l1, out=tabs[g], cells=cells)

        if int(threads) >= 2 and len(todo) >= 2:  # the keys dealt out in turn, one share a thread
            share = min(int(threads), len(todo))
            made = [None] * len(todo)

            def deal(j):
                for i in range(j, len(todo), share):
                    made[i] = make(todo[i])

            run_parts(deal, share)
        else:
            made = [make(g) for g in todo]
        with self._lock:
            same = self._for[0] is belief and self._for[1] is lethality
            for g, t in zip(todo, made):
                log_paths[g] = t.log_path
                if same and cells is None:  # tables of some cells only are not for get()
                    self._tables.setdefault(keys[g], t)
        return tabs, log_paths


# ---------------------------------------------------------------------------- path kernels
@njit(cache=True, nogil=True)
def _log1m(x):
    """ln(1 - x) for 0 <= x < 1: a short series for small x, else log1p.

    For x < 2^-13 the series -x - x^2/2 - x^3/3 - x^4/4 leaves out less than x^5/5, a
    relative 4e-17, at a fraction of the cost of log1p; with the rounding of its evaluation
    it is within 1.9 ulp of ln(1 - x) (measured against long double), libm's log1p 0.8.
    """
    if x < 1.220703125e-04:
        return -x * (1.0 + x * (0.5 + x * (0.3333333333333333 + x * 0.25)))
    return math.log1p(-x)


@njit(cache=True, nogil=True)
def _finish_sa(path, length, log_S, sum_ent_p0, sum_cterm, p, r, q):
    """Shannon objective of a self-avoiding path from its running sums.

    With u_i = 1 - r_i S and v_i = 1 - q_i S the failure posterior is p_i u_i / (1 - S) and
    p_i u_i + (1 - p_i) v_i = 1 - S, which turns the objective into

        sum_i [p_i u_i ln u_i + (1 - p_i) v_i ln v_i] - m (1 - S) ln(1 - S)
            - S (sum_i H(p_i^0) + sum_i cterm_i)

    (the H(p_i) terms cancel): two logarithms per cell, and the sums over cells of
    H(p_i^0) and cterm_i extend by one term when the beam appends a cell.
    """
    if log_S == -math.inf or log_S == 0.0:
        return 0.0  # a certain failure or a certain return carries no information
    S = math.exp(log_S)
    acc_u = 0.0  # two sums, not one: the two chains of additions run side by side
    acc_v = 0.0
    for j in range(length):
        c = path[j]
        x = r[c] * S
        y = q[c] * S
        pc = p[c]
        if x < 1.0:
            acc_u += pc * (1.0 - x) * _log1m(x)
        if y < 1.0:
            acc_v += (1.0 - pc) * (1.0 - y) * _log1m(y)
    if S < 0.5:  # 1 - S is then exact to rounding, and ln(1 - S) is the series when S is small
        D = 1.0 - S
        ln_D = _log1m(S)
    else:  # S near 1: expm1 keeps the relative precision of 1 - S
        D = -math.expm1(log_S)
        ln_D = math.log(D)
    gain = (acc_u + acc_v) - length * D * ln_D - S * (sum_ent_p0 + sum_cterm)
    # the expected drop of Shannon entropy is never negative; only rounding can make it so
    return gain if gain > 0.0 else 0.0


# ---------------------------------------------------------------------------- incremental form
# The beam search appends one cell to a partial path, and the closed form above then loops over
# every cell again, because each term depends on the S of the whole path. Expanding it in S
# removes that loop. With f(x) = (1 - x) ln(1 - x) = -x + sum_{k>=2} x^k / (k (k - 1)) and the
# identity p_i r_i + (1 - p_i) q_i = 1, the objective of :func:`_finish_sa` is
#
#     S sum_i KL_i + sum_{k>=2} S^k / (k (k - 1)) sum_i e_k(i),   e_k = p r^k + (1 - p) q^k - 1,
#
# where KL_i = -(H(p_i^0) + cterm_i) >= 0 and e_k >= 0 (Jensen: the p-weighted mean of r and q is
# 1). Every term is non-negative, so no cancellation, and the sums over cells of e_k/(k (k - 1))
# are coefficients that extend by one row when a cell is appended: O(SERIES_TERMS) per candidate
# whatever the path length. The series converges like x^k / k^2 with x = S max_i max(r_i, q_i) <= 1;
# a candidate whose remainder bound (below) is not below SERIES_EPS of its value is scored by the
# closed form instead, so the series is used only where it agrees with the closed form to
# rounding. Only the Shannon form (shannon, be_prior) has this expansion: the behavioral entropy
# of be_literal puts each posterior inside a Prelec function, which has no such power sums.
SERIES_TERMS = 30  # k = 2 .. 31 (_series_gain takes 2, 4, 6, 10, 14, 22 or 30 of them)
SERIES_EPS = 1e-15  # largest remainder bound, relative to the value, the series may leave out
_RHO_MAX = 1e6  # a cell with max(r, q) above this never takes the series (its powers would overflow)


@njit(cache=True, nogil=True)
def _series_row(pc, rc, qc, out):
    """out[j] = e_{j+2} / ((j + 2)(j + 1)) of one cell; returns max(r, q) (inf: no series).

    e_k = p u_k(r - 1) + (1 - p) u_k(q - 1) with u_k(d) = (1 + d)^k - 1 - k d (the k d terms
    cancel by the identity), from u_1 = 0, u_{k+1} = (1 + d) u_k + k d^2: no cancellation
    when r and q are near 1 (a cell the outcome says little about).
    """
    rho = rc if rc > qc else qc
    if not rho <= _RHO_MAX:
        for j in range(SERIES_TERMS):
            out[j] = 0.0
        return math.inf
    dr = rc - 1.0
    dq = qc - 1.0
    ur = 0.0
    uq = 0.0
    wr = pc
    wq = 1.0 - pc
    for k in range(1, SERIES_TERMS + 1):
        ur = (1.0 + dr) * ur + k * (dr * dr)
        uq = (1.0 + dq) * uq + k * (dq * dq)
        e = 0.0
        if wr > 0.0:
            e += wr * ur
        if wq > 0.0:
            e += wq * uq
        out[k - 1] = e / ((k + 1) * k)
    return rho


@njit(cache=True, nogil=True, fastmath={"contract"})
def _series_gain(S, lin, coef_a, ia, coef_b, ib, length, rho):
    """The objective from the expansion: S lin + sum_k S^k (coef_a[ia] + coef_b[ib])[k - 2], or -1.0
    when the expansion cannot vouch for it (rows by index: a row view per candidate costs more
    than the sum).

    With x = S rho, the terms from k = P on sum to at most length x^P / (P (P - 1) (1 - x)); the
    fewest terms are taken (P = 4, 6, 8, 12, 16, 24 or 32) that keep this below SERIES_EPS of the first two
    terms (a lower bound of the value, every term being >= 0). Late in a path S is small and two
    to six terms suffice. Fused multiply-adds are allowed here only: this value ranks the beam's
    candidates, the score a plan reports is the closed form's.
    """
    x = S * rho
    if not x < 0.75:
        return -1.0
    S2 = S * S
    g_low = S * lin + S2 * (coef_a[ia, 0] + coef_b[ib, 0])
    if not g_low > 0.0:
        return -1.0
    lim = SERIES_EPS * g_low * (1.0 - x) / length
    x2 = x * x
    x4 = x2 * x2
    if x4 <= 12.0 * lim:
        n = 2
    elif x4 * x2 <= 30.0 * lim:
        n = 4
    else:
        x8 = x4 * x4
        if x8 <= 56.0 * lim:
            n = 6
        elif x8 * x4 <= 132.0 * lim:
            n = 10
        else:
            x16 = x8 * x8
            if x16 <= 240.0 * lim:
                n = 14
            elif x16 * x8 <= 552.0 * lim:
                n = 22
            elif x16 * x16 <= 992.0 * lim:
                n = 30
            else:
                return -1.0
    # even and odd powers in two chains: half the latency of one Horner chain
    acc_e = 0.0
    acc_o = 0.0
    for j in range(n - 2, -1, -2):
        acc_e = acc_e * S2 + (coef_a[ia, j] + coef_b[ib, j])
        acc_o = acc_o * S2 + (coef_a[ia, j + 1] + coef_b[ib, j + 1])
    return S * lin + S2 * (acc_e + S * acc_o)


@njit(cache=True, nogil=True)
def _closed_form(path, length, log_path, log_s1, ent_p0, cterm, p, r, q):
    """:func:`_finish_sa` of a self-avoiding path given whole (the beam search extends the sums instead)."""
    log_S = 0.0
    s0 = 0.0
    sc = 0.0
    for j in range(length):
        c = path[j]
        log_S += log_s1[c]
        s0 += ent_p0[c]
        sc += cterm[c]
    return _finish_sa(path, length, log_S + log_path, s0, sc, p, r, q)


@njit(cache=True, nogil=True)
def _self_avoiding(path, length, seen, tag):
    """Whether path[:length] visits no cell twice; marks its cells ``tag`` in ``seen``."""
    for j in range(length):
        c = path[j]
        if seen[c] == tag:
            return False
        seen[c] = tag
    return True


_SHORT = 48  # paths up to this long are checked for repeats pairwise, without scratch over cells


@njit(cache=True, nogil=True)
def _self_avoiding_short(path, length):
    """Whether path[:length] visits no cell twice, by comparing every pair."""
    for j in range(1, length):
        c = path[j]
        for k in range(j):
            if path[k] == c:
                return False
    return True


@njit(cache=True, nogil=True)
def _score_path(path, length, p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm,
                code, alpha, beta, stamp, count, distinct, tag, closed_form=True):
    """Objective of path[:length] (flat cell indices, revisits allowed).

    ``stamp``/``count`` are scratch arrays over cells, ``distinct`` a scratch array of
    length >= length; ``tag`` must differ from every value already in ``stamp``.
    """
    m = 0
    for j in range(length):
        c = path[j]
        if stamp[c] != tag:
            stamp[c] = tag
            count[c] = 1
            distinct[m] = c
            m += 1
        else:
            count[c] += 1
    if code == 0 and m == length and closed_form:
        return _closed_form(path, length, log_path, log_s1, ent_p0, cterm, p, r, q)
    # log S and the number of cells whose survival is zero
    log_S = log_path
    n_zero = 0
    for k in range(m):
        c = distinct[k]
        if count[c] == 1:
            ls = log_s1[c]
        else:
            n_i = count[c]
            ls, _ = _log_survival(p[c], n_i * log1m_lam[c], n_i * log1m_gamma)
        if ls == -math.inf:
            n_zero += 1
        else:
            log_S += ls
    if n_zero > 0:
        S = 0.0
        one_m_S = 1.0
    else:
        S = math.exp(log_S)
        one_m_S = -math.expm1(log_S)
    gain = 0.0
    for k in range(m):
        c = distinct[k]
        n_i = count[c]
        pc = p[c]
        la = n_i * log1m_lam[c]
        if n_i == 1:
            ls = log_s1[c]
            e0 = ent_p0[c]
        else:
            ls, s = _log_survival(pc, la, n_i * log1m_gamma)
            e0 = _ent(_posterior(pc, pc * math.exp(la) / s), code, alpha, beta) if s > 0.0 else 0.0
        g = ent_p[c]
        if S > 0.0:
            g -= S * e0
        if one_m_S > 0.0:
            # log of prod_{j != i} s_j
            if ls == -math.inf:
                lo = log_S if n_zero == 1 else -math.inf
            elif n_zero > 0:
                lo = -math.inf
            else:
                lo = log_S - ls
            p1 = _posterior(pc, pc * (-math.expm1(la + lo)) / one_m_S)
            g -= one_m_S * _ent(p1, code, alpha, beta)
        gain += g
    return gain


@njit(cache=True, nogil=True)
def _score_batch(paths, lengths, p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm, code, alpha, beta):
    n_paths = paths.shape[0]
    n_cells = p.shape[0]
    out = np.empty(n_paths)
    # scratch arrays over cells, allocated on first use: a batch of one self-avoiding path
    # (the selection score of a plan) then costs nothing that grows with the map
    stamp = np.empty(0, dtype=np.int64)
    count = np.empty(0, dtype=np.int64)
    distinct = np.empty(paths.shape[1], dtype=np.int64)
    seen = np.empty(0, dtype=np.int64)
    for i in range(n_paths):
        path = paths[i]
        length = lengths[i]
        # the common case straight to the closed form: the same arithmetic as inside
        # _score_path, but this loop runs about 1.6x faster without the general case inline
        if code == 0:
            if length <= _SHORT:
                sa = _self_avoiding_short(path, length)
            else:
                if seen.shape[0] == 0:
                    seen = np.full(n_cells, -1, dtype=np.int64)
                sa = _self_avoiding(path, length, seen, i)
            if sa:
                out[i] = _closed_form(path, length, log_path, log_s1, ent_p0, cterm, p, r, q)
                continue
        if stamp.shape[0] == 0:
            stamp = np.full(n_cells, -1, dtype=np.int64)
            count = np.zeros(n_cells, dtype=np.int64)
        out[i] = _score_path(path, length, p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm,
                             code, alpha, beta, stamp, count, distinct, i)
    return out


def score_flat(tables: CellTables, paths: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Objective of many paths given as flat cell indices (N, L) with their lengths (N,).

    No validation: the fast entry point for planners that build their own paths.
    """
    t = tables
    return _score_batch(paths, lengths, t.p, t.log1m_lam, t.log1m_gamma, t.log_path, t.log_s1, t.ent_p, t.ent_p0,
                        t.r, t.q, t.cterm, t.ent_code, t.alpha, t.beta)


# ---------------------------------------------------------------------------- public API
def path_gain(belief, cells, lethality, malfunction, objective: str = "shannon", alpha: float = 1.0,
              failure_model: str = "per_step") -> float:
    """Expected information (nats) of one path under `objective` (docs/model.md §4).

    Parameters
    ----------
    belief : (rows, cols) array of P(hazard).
    cells : (k, 2) int array of (row, col) in path order, k >= 1 (repeats are revisits).
    lethality : scalar or (rows, cols) array in [0, 1].
    malfunction : the robot's gamma in [0, 1): per step on a safe cell (``per_step``) or once
        per deployment (``per_path``).
    objective : ``shannon``, ``be_prior`` or ``be_literal``.
    alpha : Prelec parameter (> 0) of the behavioral objectives.
    failure_model : ``per_step`` (docs/model.md §1) or ``per_path`` (docs/model.md §10).
    """
    b = _check_belief(belief)
    flat = check_cells(cells, b.shape)
    tables = cell_tables(b, lethality, malfunction, objective, alpha, failure_model)
    return float(score_flat(tables, flat[None, :], np.array([flat.shape[0]], dtype=np.int64))[0])


def path_gains(belief, paths, lethality, malfunction, objective: str = "shannon", alpha: float = 1.0,
               lengths=None, failure_model: str = "per_step") -> np.ndarray:
    """Batched :func:`path_gain`: `paths` is an int array (N, L, 2); `lengths` (N,) optional.

    Cells past a path's length are ignored (they may hold any in-grid value). One call scores
    every candidate; there is no Python loop over paths.
    """
    b = _check_belief(belief)
    arr = np.asarray(paths)
    if arr.ndim != 3 or arr.shape[2] != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"paths must be an int array of shape (N, L, 2) with N, L >= 1; got {arr.shape}")
    n, L, _ = arr.shape
    flat = check_cells(arr.reshape(-1, 2), b.shape).reshape(n, L)
    if lengths is None:
        lens = np.full(n, L, dtype=np.int64)
    else:
        lens = np.asarray(lengths)
        if lens.shape != (n,) or not np.issubdtype(lens.dtype, np.integer) or lens.min() < 1 or lens.max() > L:
            raise ValueError(f"lengths must be N={n} integers in [1, {L}]")
        lens = lens.astype(np.int64)
    tables = cell_tables(b, lethality, malfunction, objective, alpha, failure_model)
    return score_flat(tables, np.ascontiguousarray(flat, dtype=np.int64), lens)
