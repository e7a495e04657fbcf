"""Brute-force references: exact Bayes over every hazard layout of a path's distinct cells.

Written independently of bapp's formulas (enumeration, no closed forms) so that the tests
check the model, not a copy of the code.
"""

import itertools

import numpy as np

from bapp.entropy import behavioral, prelec, shannon


def layouts_posterior(p, lam, gamma, n, failure_model="per_step"):
    """P(return) and the marginal posteriors after a return / a failure, by enumeration.

    p, lam: per distinct cell; n: visits per distinct cell. ``per_path``: gamma is one draw
    for the whole deployment instead of one per step on a safe cell.
    """
    m = len(p)
    S = 0.0
    post0 = np.zeros(m)
    post1 = np.zeros(m)
    for x in itertools.product((0, 1), repeat=m):
        x = np.array(x)
        prior = np.prod(np.where(x == 1, p, 1 - p))
        # survive each visit: hazard cells with prob 1 - lam, safe cells with 1 - gamma
        survive = (1 - gamma) if failure_model == "per_path" else 1.0
        for i in range(m):
            for _ in range(int(n[i])):
                if x[i]:
                    survive *= 1 - lam[i]
                elif failure_model == "per_step":
                    survive *= 1 - gamma
        S += prior * survive
        post0 += prior * survive * x
        post1 += prior * (1 - survive) * x
    post0 = post0 / S if S > 0 else post0 * np.nan
    post1 = post1 / (1 - S) if S < 1 else post1 * np.nan
    # a certain cell stays certain; the division above can leave 1 - 1 ulp, which behavioral
    # entropy (unlike Shannon's) turns into a visible error
    certain = (np.asarray(p) == 0.0) | (np.asarray(p) == 1.0)
    post0 = np.where(certain & ~np.isnan(post0), p, post0)
    post1 = np.where(certain & ~np.isnan(post1), p, post1)
    return S, post0, post1


def expected_drop(p, lam, gamma, n, objective, alpha, failure_model="per_step"):
    """Expected drop of the objective's per-cell entropy over the path's distinct cells,
    with S and the posteriors by enumeration under `failure_model`."""
    if objective == "be_prior":
        q = prelec(np.asarray(p, float), alpha)
        ent = shannon
    elif objective == "be_literal":
        q = np.asarray(p, float)
        ent = lambda v: behavioral(v, alpha)  # noqa: E731
    else:
        q = np.asarray(p, float)
        ent = shannon
    S, p0, p1 = layouts_posterior(q, lam, gamma, n, failure_model)
    drop = np.sum(ent(q))
    if S > 0:
        drop -= S * np.sum(ent(p0))
    if S < 1:
        drop -= (1 - S) * np.sum(ent(p1))
    return float(drop)


def distinct_counts(flat):
    seen = {}
    for c in flat:
        seen[int(c)] = seen.get(int(c), 0) + 1
    cells = list(seen)
    return np.array(cells), np.array([seen[c] for c in cells])
