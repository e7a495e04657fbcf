"""The mean-field update of a whole round, compiled (docs/model.md §2 and §7).

:func:`bapp.model.beliefs.mean_field_round` applies a round's outcomes path after path. Through
:func:`bapp.belief.posteriors` each path costs a dozen small numpy calls, about 0.1 ms, which a
500-robot round paid 500 times. :func:`_round_kernel` does the same arithmetic on one path after
another without leaving compiled code, and leaves to numpy the rare paths it declines.

Its results are those of numpy bit for bit on a machine where numpy's float64 ``log``, ``exp``,
``log1p`` and ``expm1`` are the C library's (x86-64 without AVX-512, where numpy has no
vectorised float64 versions of them): every operation is the same, on the same values, in the
same order, including numpy's ``logaddexp`` and its pairwise summation. The tests compare the two
routes on random rounds. This module is apart from :mod:`bapp.belief` so that importing the
belief (the runner's parent process does) does not load numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bapp.information import _posterior  # a posterior's fixed points at p = 0 and 1, and clipping
from bapp.model.scores import _block_sum  # numpy's pairwise summation of at most 128 values

#: longest path the compiled round takes (its distinct cells are found by a linear scan); a longer
#: one goes through :func:`bapp.belief.posteriors`
ROUND_KERNEL_MAX = 64  # at most 128, the longest sum _block_sum takes
_LOGE2 = 0.693147180559945309417232121458176568  # numpy's NPY_LOGE2


@njit(cache=True, nogil=True)
def _np_logaddexp(x, y):
    # numpy's npy_logaddexp, branch for branch
    if x == y:
        return x + _LOGE2
    tmp = x - y
    if tmp > 0:
        return x + math.log1p(math.exp(-tmp))
    if tmp <= 0:
        return y + math.log1p(math.exp(tmp))
    return tmp


@njit(cache=True, nogil=True)
def _round_kernel(flat_b, flat_lam, cells, offs, failed, gammas, per_path, j, touched, w):
    """Apply paths j, j + 1, ... of a round to ``flat_b`` in place, with the arithmetic of
    :func:`posteriors` operation for operation; returns ``(the first path not applied, w)``.

    Path k holds ``cells[offs[k]:offs[k + 1]]``; its distinct cells are appended to
    ``touched[w:]``. The kernel stops, leaving that path to the numpy route, at a path longer
    than :data:`ROUND_KERNEL_MAX`, one with a cell of zero survival (the route that multiplies
    the other cells out) and one whose outcome is impossible (the numpy route raises).
    """
    L = ROUND_KERNEL_MAX
    ucell = np.empty(L, dtype=np.int64)
    cnt = np.empty(L)
    la = np.empty(L)
    ls = np.empty(L)
    post = np.empty(L)
    npaths = offs.shape[0] - 1
    while j < npaths:
        o, e = offs[j], offs[j + 1]
        if e - o > L:
            return j, w
        if e == o:
            j += 1
            continue
        u = 0
        for t in range(o, e):
            c = cells[t]
            k = 0
            while k < u and ucell[k] != c:
                k += 1
            if k < u:
                cnt[k] += 1.0
            else:
                ucell[u] = c
                cnt[u] = 1.0
                u += 1
        g = gammas[j]
        lg = math.log1p(-g)
        for i in range(u):
            p = flat_b[ucell[i]]
            la[i] = cnt[i] * math.log1p(-flat_lam[ucell[i]])
            lb = 0.0 if per_path else cnt[i] * lg
            log_p = math.log(p)
            log_q = math.log1p(-p)
            oms = p * (-math.expm1(la[i])) + (1.0 - p) * (-math.expm1(lb))
            if oms <= 0.5:
                ls[i] = math.log1p(-oms)
                s = 1.0 - oms
            else:
                ls[i] = _np_logaddexp(log_p + la[i], log_q + lb)
                s = p * math.exp(la[i]) + (1.0 - p) * math.exp(lb)
            if ls[i] == -math.inf:
                return j, w  # a cell that cannot survive: posteriors() multiplies the others out
            if s > 1e-300:
                post[i] = p * math.exp(la[i]) / s
            else:
                post[i] = math.exp(log_p + la[i] - ls[i])
        log_S = (0.0 + _block_sum(ls, 0, u)) + (lg if per_path else 0.0)  # np.sum: 0 + the pairwise sum
        if failed[j]:
            one_minus_S = -math.expm1(log_S)
            if one_minus_S == 0.0:
                return j, w
            for i in range(u):
                p = flat_b[ucell[i]]
                post[i] = _posterior(p, p * (-math.expm1(la[i] + (log_S - ls[i]))) / one_minus_S)
        else:
            if log_S == -math.inf:
                return j, w
            for i in range(u):
                post[i] = _posterior(flat_b[ucell[i]], post[i])
        for i in range(u):
            if math.isnan(post[i]):
                return j, w
        for i in range(u):
            flat_b[ucell[i]] = post[i]
            touched[w + i] = ucell[i]
        w += u
        j += 1
    return j, w
