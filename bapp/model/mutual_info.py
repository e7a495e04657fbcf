"""The mutual_info objective: I(X; Z) of a path outcome Z under the joint posterior (docs/model.md §11).

For a path with distinct cells visited n_i times, the return probability given a layout X is
S(X) (docs/model.md §1 and §10), and the outcome Z is a coin with that probability. Then

    I(X; Z) = H(Z) - E_X[H(Z | X)] = h(E[S(X)]) - E[h(S(X))],   h(s) = -s ln s - (1-s) ln(1-s)

in nats. Both expectations are averages over layouts drawn from the joint posterior
(:meth:`bapp.joint.JointBelief.sample`); given the samples the estimate is computed exactly.

:func:`beam_search_mi` is the beam search of :mod:`bapp.model.search` (same moves, duplicate
removal and tie-breaking by the planner's random keys) scoring partial paths by this
estimate; the running log S of every sample is carried along each partial path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bapp.belief import check_cells, check_lethality, check_malfunction
from bapp.joint import log_survival_terms
from bapp.model.search import TIE_REL, Grid, _advance, _can_step, _hash_keys, _select, _step_arrays, beam_setup


@njit(cache=True, nogil=True)
def _h(s):
    if s <= 0.0 or s >= 1.0:
        return 0.0
    return -(s * math.log(s) + (1.0 - s) * math.log1p(-s))


@njit(cache=True, nogil=True)
def _mi_of(log_s):
    n = log_s.shape[0]
    mean = 0.0
    cond = 0.0
    for j in range(n):
        s = math.exp(log_s[j])
        mean += s
        cond += _h(s)
    return _h(mean / n) - cond / n


def _step_terms(samples: np.ndarray, lam: np.ndarray, gamma: float, failure_model: str):
    """Per sample and cell, the log survival of one step onto the cell; and the constant."""
    la, lb, c = log_survival_terms(failure_model, lam, np.ones(lam.size), gamma)
    x = np.asarray(samples, dtype=bool)
    return np.ascontiguousarray(np.where(x, la[None, :], lb[None, :])), c


def mutual_info(samples, cells, lethality, malfunction, failure_model: str = "per_step") -> float:
    """I(X; Z) in nats of the outcome of the path `cells`, estimated on posterior samples.

    samples : (n, rows, cols) or (n, rows*cols) bool layouts from the joint posterior.
    cells : (k, 2) int (row, col) in path order (a repeated cell is a revisit).
    lethality : scalar or (rows, cols) array; malfunction : the robot's gamma.
    """
    x = np.asarray(samples)
    n = x.shape[0]
    shape = x.shape[1:] if x.ndim == 3 else None
    if shape is None:
        raise ValueError(f"samples must have shape (n, rows, cols); got {x.shape}")
    flat = check_cells(cells, shape)
    lam = check_lethality(lethality, shape).ravel()
    gamma = check_malfunction(malfunction)
    terms, c = _step_terms(x.reshape(n, -1), lam, gamma, failure_model)
    log_s = c + terms[:, flat].sum(axis=1)
    return float(_mi_of(log_s))


@njit(cache=True, nogil=True)
def _beam_mi_kernel(T, W, revisit, tie_rel, first, nbrs, allowed, noise, hkeys, terms, c0):
    n_s = terms.shape[0]
    K = nbrs.shape[1]
    max_cand = max(W * K, first.shape[0])
    beam = np.empty((W, T), dtype=np.int64)
    beam_hash = np.empty(W, dtype=np.int64)
    beam_score = np.empty(W)
    beam_ls = np.empty((W, n_s))
    nb_beam, nb_hash, c_parent, c_cell, c_hash, c_score, c_key, sel = _step_arrays(W, T, max_cand)
    c_ls = np.empty((max_cand, n_s))
    n_beam = 0
    length = 0
    for t in range(T):
        n_c = 0
        if t == 0:
            for j in range(first.shape[0]):
                c = first[j]
                for s in range(n_s):
                    c_ls[n_c, s] = c0 + terms[s, c]
                c_parent[n_c] = -1
                c_cell[n_c] = c
                c_hash[n_c] = hkeys[0, c] + hkeys[1, c]
                c_score[n_c] = _mi_of(c_ls[n_c])
                n_c += 1
        else:
            for b in range(n_beam):
                last = beam[b, t - 1]
                for k in range(K):
                    c = nbrs[last, k]
                    if not _can_step(beam, b, t, c, allowed, revisit):
                        continue
                    for s in range(n_s):
                        c_ls[n_c, s] = beam_ls[b, s] + terms[s, c]
                    c_parent[n_c] = b
                    c_cell[n_c] = c
                    c_hash[n_c] = beam_hash[b] - hkeys[1, last] + hkeys[0, c] + hkeys[1, c]
                    c_score[n_c] = _mi_of(c_ls[n_c])
                    n_c += 1
        if n_c == 0:
            break
        n_new = _select(c_score, c_hash, n_c, tie_rel, noise[t], c_key, sel, nb_hash, W)
        _advance(sel, n_new, t, c_parent, c_cell, c_score, beam, beam_hash, beam_score, nb_beam, nb_hash)
        for kept in range(n_new):
            for s in range(n_s):
                beam_ls[kept, s] = c_ls[sel[kept], s]
        n_beam = n_new
        length = t + 1
    if n_beam == 0:
        return np.empty(0, dtype=np.int64), 0.0
    return beam[0, :length].copy(), beam_score[0]


def beam_search_mi(grid: Grid, samples: np.ndarray, lethality: np.ndarray, malfunction: float, base: int,
                   allowed: np.ndarray, T: int, beam_width: int, rng: np.random.Generator,
                   allow_revisit: bool = False, failure_model: str = "per_step"):
    """Best path (flat cells, length <= T) by estimated I(X; Z), and that estimate (nats).

    samples : (n, cells) bool posterior layouts; lethality : (cells,) flat lethality map;
    `allowed` the flat mask of :func:`bapp.model.search.allowed_cells`. Draws the same tie-breaking
    keys from `rng` as :func:`bapp.model.search.beam_search`.
    """
    setup = beam_setup(grid, allowed, base, T, beam_width, rng)
    if setup is None:
        return np.empty(0, dtype=np.int64), 0.0
    first, nbrs, noise, _ = setup
    terms, c = _step_terms(samples, np.asarray(lethality, dtype=np.float64), float(malfunction), failure_model)
    path, score = _beam_mi_kernel(int(T), int(beam_width), bool(allow_revisit), TIE_REL, first, nbrs, allowed,
                                  noise, _hash_keys(grid), terms, float(c))
    return path, float(score)
