"""The failure models and the likelihood factor of one path outcome.

Every failure model bapp knows makes the log survival of a path linear in the layout X: a
constant ``c`` plus, per visited cell, ``la`` when it holds a hazard and ``lb`` when it is safe.
:data:`FAILURE_MODELS` maps a model's name to the function giving those terms,
:func:`log_survival_terms` checks its inputs and calls it, and a :class:`Factor` stores them
with the outcome; :func:`_factor_ll_py` is its log likelihood at one layout (the reference the
kernels are checked against, and the feasibility test of a new outcome).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bapp.joint.kernels import _log1mexp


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
    """``(la, lb, c)`` with log S(X) = c + sum_i [X_i la_i + (1 - X_i) lb_i].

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
