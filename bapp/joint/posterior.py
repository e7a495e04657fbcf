"""The joint belief itself: :class:`JointBelief`, its components, and when to sample.

An outcome becomes a :class:`~bapp.joint.factors.Factor`; the touched cells fall into connected
components, each enumerated exactly (at most ``exact_max`` variables) or sampled by Gibbs chains
until the diagnostics of :mod:`bapp.joint.diagnostics` say they have converged, with a
:class:`ConvergenceWarning` when they stop at their sweep limit first. The memory limits of the
sampler (``_DIAG_MAX``, ``_BUF_MAX``) and the sweep kernel it calls (``_sweeps``) are names of this
module, looked up here at call time, so a test that replaces them (or ``_final_summaries``)
patches this module. ``bapp.joint`` does not re-export the limits and ``_sweeps``: a patch of
``bapp.joint._DIAG_MAX`` fails instead of changing nothing.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from bapp.belief import (ImpossibleOutcome, _check_belief, check_cells, check_lethality, check_malfunction,
                         visit_counts)
from bapp.joint.diagnostics import RHAT_MAX, _Diagnostics, _batch_stderr, _final_summaries, split_rhat
from bapp.joint.factors import Factor, _factor_ll_py, log_survival_terms
from bapp.joint.kernels import _enum_marginals, _enumerate, _factor_tables, _gibbs_consts, _gibbs_core, _resync

_MAX_TABLE = 1 << 23  # largest total size of one component's factor tables (doubles)
_MAX_DECIDE = 22  # largest component enumerated to decide whether an outcome is possible

#: what JointBelief._run_gibbs calls for each chain's sweeps: a name of its own, so that a test can
#: wrap it without touching the global _gibbs compiles against
_sweeps = _gibbs_core

#: largest chains x kept sweeps x cells for which _run_gibbs keeps running sums (two arrays of
#: that many doubles beside the draws); larger components compute the diagnostics directly
_DIAG_MAX = 1 << 22
#: largest chains x kept sweeps x cells of the draws buffer allocated at once (8 MB x 8)
_BUF_MAX = 1 << 23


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


class ConvergenceWarning(UserWarning):
    """The Gibbs chains of a joint belief stopped at their sweep limit before they converged."""


class JointBelief:
    """Exact posterior over hazard layouts given every path outcome so far.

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


    Notes
    -----
    After :meth:`marginals`: ``is_exact`` is true when every component was enumerated;
    ``stderr`` is the (rows, cols) Monte Carlo standard error, 0 where exact; ``rhat`` the
    (rows, cols) split R-hat of the sampled cells, 1 where exact; and ``converged`` is true
    when every sampled component met both thresholds before the sweep limit (a
    :class:`ConvergenceWarning` says when one did not).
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
