"""Shannon entropy, Prelec probability weighting and behavioral entropy of binary beliefs.

All functions are vectorised over numpy arrays (any shape), use natural logarithms (nats),
are exact at p = 0 and p = 1 (``0 ln 0 = 0``) and never emit numpy warnings. Inputs are
never mutated. Scalars in give numpy float64 scalars out.

Reference: docs/model.md §3; the behavioral entropy is the paper's eq. (1) with M = 2 outcomes.
"""

from __future__ import annotations

import math

import numpy as np

LN2 = math.log(2.0)


def _probabilities(p, name: str = "p") -> np.ndarray:
    arr = np.asarray(p, dtype=np.float64)
    if arr.size and not np.all((arr >= 0.0) & (arr <= 1.0)):  # also rejects NaN
        bad = arr[~((arr >= 0.0) & (arr <= 1.0))].ravel()[0]
        raise ValueError(f"{name} must be probabilities in [0, 1]; got {bad!r}")
    return arr


def check_alpha(alpha, name: str = "alpha") -> np.ndarray:
    a = np.asarray(alpha, dtype=np.float64)
    if a.size == 0 or not np.all(np.isfinite(a) & (a > 0.0)):
        raise ValueError(f"{name} must be a finite number > 0; got {alpha!r}")
    return a


def prelec_beta(alpha) -> np.ndarray | float:
    """beta = (ln M)^(1 - alpha) with M = 2, so that w(1/2) = 1/2 for every alpha.

    +inf for alpha above about 1937 (overflow); users of beta then take the equal form
    beta (-ln p)^alpha = ln 2 ((-ln p) / ln 2)^alpha, which stays finite or goes to 0 / inf.
    """
    with np.errstate(over="ignore"):
        return np.exp((1.0 - np.asarray(alpha, dtype=np.float64)) * math.log(LN2))


def _scalar(out: np.ndarray):
    return out[()] if out.ndim == 0 else out


def _neg_log(p: np.ndarray) -> np.ndarray:
    """-ln p with -ln 0 = +inf, without warnings."""
    out = np.full(p.shape, np.inf)
    np.log(p, out=out, where=p > 0)
    np.negative(out, out=out, where=p > 0)
    return out


def _xlogx(x: np.ndarray) -> np.ndarray:
    out = np.zeros(x.shape)
    pos = x > 0
    with np.errstate(under="ignore"):
        np.log(x, out=out, where=pos)
        np.multiply(out, x, out=out, where=pos)
    return out


def shannon(p):
    """Binary Shannon entropy H(p) = -p ln p - (1 - p) ln(1 - p), in nats."""
    p = _probabilities(p)
    return _scalar(0.0 - (_xlogx(p) + _xlogx(1.0 - p)))


def _neg_log1m(p: np.ndarray) -> np.ndarray:
    """-ln(1 - p) with -ln 0 = +inf, without warnings: log1p keeps it exact for small p, where
    forming 1 - p first would round away all but the leading digits of p."""
    out = np.full(p.shape, np.inf)
    with np.errstate(under="ignore"):
        np.log1p(-p, out=out, where=p < 1)
    np.negative(out, out=out, where=p < 1)
    return out


def _prelec_log(p: np.ndarray, alpha: np.ndarray, nl: np.ndarray | None = None):
    """Return (w(p), -ln w(p)) of the Prelec weighting; -ln w = beta (-ln p)^alpha.

    ``nl``: -ln p when the caller has it more exactly than from p (p = 1 - x with x small).
    """
    beta = prelec_beta(alpha)
    if nl is None:
        nl = _neg_log(p)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        neg_log_w = beta * np.power(nl, alpha)
        # huge alpha: beta = inf and (-ln p)^alpha = 0 give inf * 0 = NaN; the equal form is exact
        neg_log_w = np.where(np.isfinite(beta), neg_log_w, LN2 * np.power(nl / LN2, alpha))
        # exact ends, decided on -ln p (not on p, which may have rounded to 1 while -ln p > 0)
        neg_log_w = np.where(nl <= 0.0, 0.0, np.where(nl == np.inf, np.inf, neg_log_w))
        w = np.exp(-neg_log_w)
    return w, neg_log_w


def prelec(p, alpha):
    """Prelec weighting w(p; alpha) = exp(-beta (-ln p)^alpha), beta = (ln 2)^(1 - alpha).

    w(0) = 0, w(1) = 1, w(0.5) = 0.5 for every alpha > 0; alpha = 1 is the identity.
    """
    p = _probabilities(p)
    a = check_alpha(alpha)
    w, _ = _prelec_log(p, a)
    return _scalar(np.asarray(w, dtype=np.float64))


def behavioral(p, alpha):
    """Behavioral entropy of a binary belief, H_B = -w(p) ln w(p) - w(1-p) ln w(1-p) (nats).

    Not renormalised (w(p) + w(1-p) need not be 1); alpha = 1 gives Shannon exactly.
    """
    p = _probabilities(p)
    a = check_alpha(alpha)
    total = np.zeros(np.broadcast_shapes(p.shape, a.shape))
    # w(1 - p) from -ln(1 - p) = -log1p(-p), not from the rounded 1 - p (docs/model.md §3)
    for q, nl in ((p, _neg_log(p)), (1.0 - p, _neg_log1m(p))):
        w, nlw = _prelec_log(q, a, nl)
        with np.errstate(invalid="ignore", under="ignore"):
            term = w * nlw  # -w ln w; 0 * inf at q = 0 is handled below
        total = total + np.where(w > 0.0, term, 0.0)
    return _scalar(total)
