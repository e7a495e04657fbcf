"""The Bayes update of the hazard belief map from one path outcome (docs/model.md §2).

A robot walks a path and either returns or does not; where it failed is unknown. For each
distinct cell i of the path, visited n_i times, with lethality lambda_i and per-step
malfunction gamma::

    a_i = (1 - lambda_i)^n_i        survival of the visits if the cell is a hazard
    b_i = (1 - gamma)^n_i           survival of the visits if it is safe
    s_i = p_i a_i + (1 - p_i) b_i   marginal survival of the visits
    S   = prod_i s_i                P(return)

    returned: p_i <- p_i a_i / s_i
    failed:   p_i <- p_i (1 - a_i prod_{j != i} s_j) / (1 - S)

Under the ``per_path`` failure model (docs/model.md §10) the robot malfunctions at most once per
deployment, with probability gamma: then b_i = 1 and S = (1 - gamma) prod_i s_i, and the failed
branch uses ``S a_i / s_i`` for the survival of the path given a hazard at i.

Only these marginals are kept (mean-field), cells off the path are untouched. The failure
branch is evaluated in log space with ``expm1``/``log1p`` so that ``1 - S`` and
``1 - a_i prod_{j!=i} s_j`` keep full relative precision when S is close to 1, and s_i is
formed without cancellation when it is far below 1 (:func:`_survival`), so a return of tiny
but positive probability is never refused as impossible.
"""

from __future__ import annotations

import numpy as np


class ImpossibleOutcome(ValueError):
    """The observed outcome has probability zero under the current belief."""


def _check_belief(belief) -> np.ndarray:
    b = np.asarray(belief, dtype=np.float64)
    if b.ndim != 2 or b.size == 0:
        raise ValueError(f"belief must be a non-empty 2-D array; got shape {b.shape}")
    if not np.all((b >= 0.0) & (b <= 1.0)):
        raise ValueError("belief must hold probabilities in [0, 1] (found a value outside or NaN)")
    return b


def check_cells(cells, shape) -> np.ndarray:
    """Validate a path given as an int array (k, 2) of (row, col); return flat indices (k,)."""
    c = np.asarray(cells)
    if c.ndim != 2 or c.shape[1] != 2:
        raise ValueError(f"cells must be an int array of shape (k, 2); got shape {c.shape}")
    if c.shape[0] == 0:
        raise ValueError("cells must hold at least one cell (the path is empty)")
    if not np.issubdtype(c.dtype, np.integer):
        if not np.all(np.isfinite(c)) or not np.all(c == np.round(c)):
            raise ValueError("cells must be integer (row, col) pairs")
        c = c.astype(np.int64)
    rows, cols = shape
    r, q = c[:, 0], c[:, 1]
    if r.min() < 0 or r.max() >= rows or q.min() < 0 or q.max() >= cols:
        raise ValueError(f"cells must lie inside the {rows}x{cols} grid; got a cell outside it")
    return (r.astype(np.int64) * cols + q.astype(np.int64))


def check_lethality(lethality, shape) -> np.ndarray:
    """Scalar or per-cell lethality in [0, 1]; returned as a float array of `shape`."""
    lam = np.asarray(lethality, dtype=np.float64)
    if lam.ndim == 0:
        lam = np.full(shape, float(lam))
    elif lam.shape != tuple(shape):
        raise ValueError(f"lethality must be a scalar or shaped like belief {tuple(shape)}; got {lam.shape}")
    if not np.all((lam >= 0.0) & (lam <= 1.0)):
        raise ValueError("lethality must be in [0, 1]")
    return lam


def check_malfunction(malfunction) -> float:
    g = float(malfunction) if np.ndim(malfunction) == 0 else None
    if g is None or not (0.0 <= g < 1.0):
        raise ValueError(f"malfunction must be a per-step probability in [0, 1); got {malfunction!r}")
    return g


#: how a robot malfunctions (docs/model.md §1 and §10): each step with probability gamma, or at
#: most once per deployment
FAILURE_MODELS = ("per_step", "per_path")


def check_failure_model(failure_model) -> str:
    if failure_model not in FAILURE_MODELS:
        raise ValueError(f"failure_model must be one of {', '.join(FAILURE_MODELS)}; got {failure_model!r}")
    return failure_model


def visit_counts(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct cells of a path (first-visit order) and how many steps each one gets."""
    uniq, first, counts = np.unique(flat, return_index=True, return_counts=True)
    order = np.argsort(first)
    return uniq[order], counts[order]


def _survival(p, log_a, log_b):
    """``(log s_i, p_i a_i / s_i)`` of s_i = p_i a_i + (1 - p_i) b_i, with full relative precision.

    Both forms below add non-negative terms, so neither cancels. Where s_i >= 1/2 its
    complement 1 - s_i = p_i (1 - a_i) + (1 - p_i)(1 - b_i) is formed with ``expm1`` and
    ``log s_i = log1p(-(1 - s_i))`` keeps the precision a return's posterior and the failure
    branch's ``1 - S`` need when S is close to 1. Where s_i < 1/2 the sum itself is formed in
    log space (``logaddexp``), so that a tiny survival (a likely hazard under lethality near 1)
    stays exact instead of coming out as 1 - (a rounded number close to 1), or 0: the old
    single route lost every digit below about 1e-16 and called a possible return impossible.
    """
    with np.errstate(divide="ignore", invalid="ignore", under="ignore"):
        log_p, log_q = np.log(p), np.log1p(-p)
        oms = p * (-np.expm1(log_a)) + (1.0 - p) * (-np.expm1(log_b))
        big = oms <= 0.5
        log_s = np.where(big, np.log1p(-oms), np.logaddexp(log_p + log_a, log_q + log_b))
        # the return posterior p a / s: directly where s is a normal number, else in log space
        s = np.where(big, 1.0 - oms, p * np.exp(log_a) + (1.0 - p) * np.exp(log_b))
        direct = p * np.exp(log_a) / s
        post0 = np.where(s > 1e-300, direct, np.exp(log_p + log_a - log_s))
    return log_s, post0


def posteriors(p, lam, gamma, n, failure_model="per_step"):
    """Per-cell survival terms and both posteriors for distinct cells (all 1-D arrays).

    Returns ``(log_s, log_S, post_returned, post_failed)``; a posterior is NaN where its
    outcome is impossible (S = 0 for a return, S = 1 for a failure). Under ``per_path``,
    ``log_S`` includes the path's own survival ``log(1 - gamma)``.
    """
    per_path = failure_model == "per_path"
    with np.errstate(divide="ignore", invalid="ignore", under="ignore"):
        log_a = n * np.log1p(-lam)  # -inf when lam == 1
        log_b = np.zeros_like(n) if per_path else n * np.log1p(-gamma)
        path = float(np.log1p(-gamma)) if per_path else 0.0  # survival of the malfunction draw
        log_s, post0 = _survival(p, log_a, log_b)
        log_S = float(np.sum(log_s)) + path
        # 1 - a_i * prod_{j != i} s_j, computed as -expm1(log a_i + log S - log s_i) when s_i > 0;
        # when s_i == 0 the product over the others is taken explicitly.
        log_others = log_S - log_s
        zero = log_s == -np.inf
        if np.any(zero):
            others = np.array([np.sum(np.delete(log_s, i)) + path for i in range(len(log_s))])
            log_others = np.where(zero, others, log_others)
        not_a_others = -np.expm1(log_a + log_others)
        one_minus_S = -np.expm1(log_S)
        post1 = p * not_a_others / one_minus_S
    # a return is impossible only when log S = -inf: S itself may underflow while possible
    impossible_return = log_S == -np.inf
    if one_minus_S == 0.0:
        post1 = np.full_like(p, np.nan)
    # exact fixed points and clipping against rounding
    post0 = np.where(p == 0.0, 0.0, np.where(p == 1.0, 1.0, np.clip(post0, 0.0, 1.0)))
    post1 = np.where(p == 0.0, 0.0, np.where(p == 1.0, 1.0, np.clip(post1, 0.0, 1.0)))
    if impossible_return:
        post0[:] = np.nan
    if one_minus_S == 0.0:
        post1[:] = np.nan
    return log_s, log_S, post0, post1


def update(belief, cells, failed, lethality, malfunction, failure_model="per_step") -> np.ndarray:
    """Exact marginal posterior of the belief map after one path outcome.

    Parameters
    ----------
    belief : (rows, cols) array of P(hazard) in [0, 1].
    cells : (k, 2) int array of (row, col) in path order; a repeated cell is a revisit.
    failed : bool, True if the robot did not return.
    lethality : scalar or (rows, cols) array in [0, 1], P(fail | step on a hazard).
    malfunction : the robot's gamma in [0, 1): its failure probability per step on a safe
        cell (``per_step``), or once per deployment (``per_path``).
    failure_model : ``per_step`` (docs/model.md §1) or ``per_path`` (docs/model.md §10).


    Returns
    -------
    numpy.ndarray
        A new array shaped like ``belief``; cells off the path keep their value.

    Raises
    ------
    ImpossibleOutcome
        When the outcome has probability zero (e.g. a return over a cell known to be a
        lethality-1 hazard).
    """
    b = _check_belief(belief)
    flat = check_cells(cells, b.shape)
    lam_map = check_lethality(lethality, b.shape)
    gamma = check_malfunction(malfunction)
    check_failure_model(failure_model)
    if not isinstance(failed, (bool, np.bool_)):
        raise ValueError(f"failed must be a bool; got {failed!r}")
    uniq, n = visit_counts(flat)
    p = b.ravel()[uniq]
    lam = lam_map.ravel()[uniq]
    _, log_S, post0, post1 = posteriors(p, lam, gamma, n.astype(np.float64), failure_model)
    new = b.copy()
    post = post1 if failed else post0
    if np.isnan(post).any():
        what = "failure" if failed else "return"
        raise ImpossibleOutcome(
            f"a {what} has probability zero under this belief (P(return) = {np.exp(log_S):.3g})"
        )
    new.ravel()[uniq] = post
    return new


def logloss(belief, truth) -> float:
    """Mean log loss of a belief map against the true layout (docs/model.md §12), in nats.

    belief : array of P(hazard); truth : 0/1 (or bool) array of the same shape.
    Returns mean over cells of -(X ln B + (1 - X) ln(1 - B)), with B clipped to
    [1e-12, 1 - 1e-12] so that a confident wrong cell costs about 27.6 nats, not infinity.
    """
    b = np.asarray(belief, dtype=np.float64)
    x = np.asarray(truth, dtype=np.float64)
    if b.shape != x.shape:
        raise ValueError(f"belief and truth must have the same shape; got {b.shape} and {x.shape}")
    b = np.clip(b, 1e-12, 1.0 - 1e-12)
    return float(np.mean(-(x * np.log(b) + (1.0 - x) * np.log1p(-b))))
