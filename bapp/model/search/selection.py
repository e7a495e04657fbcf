"""Candidate selection of one beam step: the numba kernels that pick the W kept candidates.

A step keeps the best W candidates by score, one per duplicate (same cells as a multiset, same
last cell), breaking ties (scores within ``tie_rel`` of the step's largest |score|) by the random
keys of the step (:func:`_keys_start`, :func:`_keys_step`). :func:`_select` is the reference;
:func:`_select_fast` and :func:`_select_live` choose the same candidates with a rank by counting
(:func:`_by_score`) or a heap (:func:`_sift_down`, :func:`_pop_until`, :func:`_group_rest`). The
incremental beam first brackets each candidate's series score (:func:`_score_error`,
:func:`_bracket`) and scores only those whose bracket reaches the last kept tie group
(:func:`_floor_of_top`, :func:`_repeats`, :func:`_prune`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bapp.model import pcg
from bapp.information import SERIES_EPS



@njit(cache=True, nogil=True)
def _select(c_score, c_hash, n_c, tie_rel, noise_t, c_key, sel, sel_hash, W):
    """The candidates a beam step keeps: indices into ``sel[:n]`` and their hashes into
    ``sel_hash[:n]``; returns n (at most W).

    Ties: sorted best first, a candidate within ``tie_rel`` x (the step's largest |score|) of
    its group's leader joins the group; groups keep their order, and inside a group the
    planner's random keys ``noise_t`` decide. Relative, because long paths have gains of 1e-10
    nats where an absolute tolerance would merge real differences. A candidate whose cell set
    (hash) is already kept is dropped.
    """
    scale = 0.0
    for j in range(n_c):
        a = abs(c_score[j])
        if a > scale:
            scale = a
    tol = tie_rel * scale
    by_score = np.argsort(-c_score[:n_c])
    group = 0
    leader = c_score[by_score[0]]
    for jj in range(n_c):
        j = by_score[jj]
        if leader - c_score[j] > tol:
            group += 1
            leader = c_score[j]
        c_key[j] = group + noise_t[j % noise_t.shape[0]] * 0.5
    order = np.argsort(c_key[:n_c])
    n_new = 0
    for jj in range(n_c):
        j = order[jj]
        h = c_hash[j]
        dup = False
        for qq in range(n_new):
            if sel_hash[qq] == h:
                dup = True
                break
        if dup:
            continue
        sel[n_new] = j
        sel_hash[n_new] = h
        n_new += 1
        if n_new == W:
            break
    return n_new


_RANK_MAX = 128  # up to this many candidates, _by_score ranks them by counting (no branches)


@njit(cache=True, nogil=True)
def _by_score(c_score, live, n, order, vals):
    """``order[:n]``: the candidates ``live[:n]`` (n <= :data:`_RANK_MAX`) by score, highest
    first (equal scores in any order: the selection does not depend on it). Each one's place is
    the number of higher scores plus the equal ones before it: n^2 comparisons in loops the
    compiler vectorises, cheaper at these sizes than a sort whose comparisons the processor
    cannot predict. Returns False when a score is NaN."""
    for jj in range(n):
        v = c_score[live[jj]]
        if v != v:
            return False
        vals[jj] = v
    for a in range(n):
        v = vals[a]
        above = 0
        for b in range(n):
            above += vals[b] > v
        for b in range(a):
            above += vals[b] == v
        order[above] = live[a]
    return True


@njit(cache=True, nogil=True)
def _select_fast(c_score, c_hash, n_c, tie_rel, noise_t, c_key, sel, sel_hash, W, band=-1.0):
    """:func:`_select` with less sorting: the same kept candidates in the same order.

    _select sorts every candidate by key = group + noise / 2, i.e. by tie group (groups in
    score order), then by noise inside a group, and keeps the first W distinct hashes. Here the
    candidates are walked in score order one tie group at a time (a group is complete when
    the next score is more than the tolerance below its leader, so which candidates form a
    group depends only on the scores, as in _select), a group of two or more is ordered by its
    keys (the same numbers), duplicates are found in a small hash table, and it stops at the
    W-th kept candidate.

    ``band`` >= 0 guards scores that carry an error: every grouping decision it takes (a
    candidate within the tolerance of its group's leader, the first one past it) must clear the
    tolerance by more than ``band``, else it returns -1 and keeps nothing. When every score is
    within band / 4 of the one another kernel would compute, a result other than -1 is then
    the one that kernel's scores give (see _beam_kernel_inc). A negative band checks nothing.
    """
    live = np.empty(n_c, dtype=np.int64)
    for j in range(n_c):
        live[j] = j
    work = _select_scratch(n_c, W)
    return _select_live(c_score, c_hash, live, n_c, tie_rel, noise_t, c_key, sel, sel_hash, W, band, work, 1)


@njit(cache=True, nogil=True)
def _select_scratch(n_c, W):
    """Scratch of :func:`_select_live` for up to n_c candidates: their order and scores, a tie
    group, the kept hashes' table (kept index by slot, and the stamp that marks a slot filled,
    so one scratch serves every step without clearing) and the heap."""
    size = 16
    while size < 4 * W:
        size *= 2
    return (np.empty(n_c, dtype=np.int64), np.empty(n_c), np.empty(n_c, dtype=np.int64),
            np.empty(size, dtype=np.int64), np.zeros(size, dtype=np.int64), np.empty(n_c, dtype=np.int64))


@njit(cache=True, nogil=True)
def _sift_down(hp, n, i, c_score):
    """Restore the max-heap of candidate indices ``hp[:n]`` (by score) below position i."""
    j = hp[i]
    v = c_score[j]
    while True:
        child = 2 * i + 1
        if child >= n:
            break
        if child + 1 < n and c_score[hp[child + 1]] > c_score[hp[child]]:
            child += 1
        if not c_score[hp[child]] > v:
            break
        hp[i] = hp[child]
        i = child
    hp[i] = j


@njit(cache=True, nogil=True)
def _pop_until(hp, c_score, order, filled, n_c, upto):
    """Move the heap's best entries to ``order[filled:upto]`` (the heap holds the n_c - filled
    candidates not yet in ``order``); returns the new ``filled``."""
    while filled < upto and filled < n_c:
        order[filled] = hp[0]
        filled += 1
        n_heap = n_c - filled
        if n_heap > 0:
            hp[0] = hp[n_heap]
            _sift_down(hp, n_heap, 0, c_score)
    return filled


@njit(cache=True, nogil=True)
def _group_rest(hp, c_score, order, filled, n_c, leader, tol):
    """Move every candidate still on the heap that belongs to the tie group of ``leader`` (within
    ``tol`` below it) to ``order[filled:]``, in one pass over the heap instead of one sift-down
    each, and make a heap of the others again; returns the new ``filled``. The group's members
    are then ordered by their keys, so the order they are moved in does not matter."""
    n_heap = n_c - filled
    keep = 0
    for i in range(n_heap):
        j = hp[i]
        if leader - c_score[j] > tol:
            hp[keep] = j
            keep += 1
        else:
            order[filled] = j
            filled += 1
    for i in range(keep // 2 - 1, -1, -1):
        _sift_down(hp, keep, i, c_score)
    return filled


@njit(cache=True, nogil=True)
def _bucket_by_key(gbuf, n_g, c_key, group):
    """Reorder ``gbuf[:n_g]`` by bucket of key: the keys of one tie group are group + u / 2 with
    u uniform in [0, 1), so n_g equal buckets hold about one each, and the insertion sort that
    follows has almost nothing to move (numpy's sort of a few hundred keys cost more than the
    rest of the step's selection). Stable; only the buckets' order, the sort decides."""
    count = np.zeros(n_g + 1, dtype=np.int64)
    where = np.empty(n_g, dtype=np.int64)
    for jj in range(n_g):
        b = int((c_key[gbuf[jj]] - group) * (2.0 * n_g))
        b = min(max(b, 0), n_g - 1)
        where[jj] = b
        count[b + 1] += 1
    for b in range(n_g):
        count[b + 1] += count[b]
    sub = gbuf[:n_g].copy()
    for jj in range(n_g):
        b = where[jj]
        gbuf[count[b]] = sub[jj]
        count[b] += 1


@njit(cache=True, nogil=True)
def _select_live(c_score, c_hash, live, n_live, tie_rel, noise_t, c_key, sel, sel_hash, W, band, work, tag):
    """:func:`_select_fast` among the candidates ``live[:n_live]`` only: the others' scores are
    not read. It keeps what _select_fast over all of them keeps when every other candidate is
    certainly in a tie group after the last one kept (see :func:`_prune`). ``work``: a
    :func:`_select_scratch` for at least n_live candidates; ``tag``: a number this scratch has
    not been given before."""
    n_c = n_live
    scale = 0.0
    for jj in range(n_c):
        a = abs(c_score[live[jj]])
        if a > scale:
            scale = a
    tol = tie_rel * scale
    order, vals, gbuf, table, stamp, hp = work
    # the candidates in score order: ranked at once when few; else off a max-heap as the walk
    # reaches them (many ties, as on a map still at its prior, keep hundreds live, and the
    # walk stops after the W-th kept). A NaN score goes the heap's way, as it always did.
    if n_c <= _RANK_MAX and _by_score(c_score, live, n_c, order, vals):
        filled = n_c
    else:
        for jj in range(n_c):
            hp[jj] = live[jj]
        for i in range(n_c // 2 - 1, -1, -1):
            _sift_down(hp, n_c, i, c_score)
        filled = 0
    mask = table.shape[0] - 1
    n_noise = noise_t.shape[0]
    pos = 0
    n_new = 0
    group = 0
    while pos < n_c and n_new < W:
        if pos >= filled:
            filled = _pop_until(hp, c_score, order, filled, n_c, pos + 1)
        leader = c_score[order[pos]]
        n_g = 0
        while pos < n_c:
            if pos >= filled:
                if n_g >= 32:  # a large group off the heap: take the rest of it in one pass
                    filled = _group_rest(hp, c_score, order, filled, n_c, leader, tol)
                if pos >= filled:
                    filled = _pop_until(hp, c_score, order, filled, n_c, pos + 1)
            if leader - c_score[order[pos]] > tol:
                break
            if tol - (leader - c_score[order[pos]]) < band:
                return -1  # a member too near the edge of its group
            gbuf[n_g] = order[pos]
            n_g += 1
            pos += 1
        if pos < n_c and pos >= filled:
            filled = _pop_until(hp, c_score, order, filled, n_c, pos + 1)
        if pos < n_c and (leader - c_score[order[pos]]) - tol < band:
            return -1  # the first candidate past the group too near its edge
        for jj in range(n_g):
            j = gbuf[jj]
            c_key[j] = group + noise_t[j if j < n_noise else j % n_noise] * 0.5
        if n_g > 16:  # a large group (a map still at its prior ties hundreds): bucket its keys first
            _bucket_by_key(gbuf, n_g, c_key, group)
        for jj in range(1, n_g):  # insertion sort (after the buckets, moves within a bucket only)
            j = gbuf[jj]
            kj = c_key[j]
            ii = jj - 1
            while ii >= 0 and c_key[gbuf[ii]] > kj:
                gbuf[ii + 1] = gbuf[ii]
                ii -= 1
            gbuf[ii + 1] = j
        for jj in range(n_g):
            j = gbuf[jj]
            h = c_hash[j]
            slot = (h ^ (h >> 29)) & mask
            dup = False
            while stamp[slot] == tag:
                if sel_hash[table[slot]] == h:
                    dup = True
                    break
                slot = (slot + 1) & mask
            if dup:
                continue
            stamp[slot] = tag
            table[slot] = n_new
            sel[n_new] = j
            sel_hash[n_new] = h
            n_new += 1
            if n_new == W:
                break
        group += 1
    return n_new


@njit(cache=True, nogil=True)
def _keys_start(noise, stream):
    """The tie-break key source of a beam search: the drawn (T, N) block ``noise`` when
    ``stream`` is empty; else ``stream`` is the planner's PCG64 state (:func:`bapp.model.pcg.stream_state`)
    at the block's start, and ``noise`` one (1, N) row of scratch. Returns the running state
    (stream state at the current step's row, increment, the jump of N draws), or nothing."""
    if stream.shape[0] == 0:
        return np.empty(0, dtype=np.uint64)
    out = np.empty(8, dtype=np.uint64)
    out[0], out[1], out[2], out[3] = stream[0], stream[1], stream[2], stream[3]
    out[4], out[5], out[6], out[7] = pcg.jump(stream[2], stream[3], noise.shape[1])
    return out


@njit(cache=True, nogil=True)
def _keys_step(keys, noise, t, n_c):
    """Step t's tie-break keys, of which its n_c candidates read the first n_c: row t of the
    drawn block, or those n_c made from the stream (the doubles the block would hold there),
    the state then moved to row t + 1."""
    if keys.shape[0] == 0:
        return noise[t]
    row = noise[0]
    pcg.fill(keys[0], keys[1], keys[2], keys[3], n_c, row)
    keys[0], keys[1] = pcg.apply_jump(keys[0], keys[1], keys[4], keys[5], keys[6], keys[7])
    return row


_U = 2.0 ** -53  # unit roundoff of a double


@njit(cache=True, nogil=True)
def _score_error(S, s, s0, sc, n):
    """A bound on how far a series score ``s`` of an n-cell path (survival S, sums s0 of H(p^0)
    and sc of cterm) can be from the closed form :func:`bapp.information._finish_sa` computes.

    The closed form adds terms of at most S (t + 1), S (t + 1) and S (|s0| + |sc|) in magnitude
    (by (1 - x) |ln(1 - x)| <= x and p r + (1 - p) q = 1), with a few ulp each and n + 8 roundings
    in a row at most: 8 (n + 8) u times their sum bounds its rounding, with room to spare. The
    series leaves out at most SERIES_EPS of its value and rounds positive terms (100 u of it)."""
    return 8.0 * (n + 8) * _U * S * (2.0 * n + abs(s0) + abs(sc)) + (SERIES_EPS + 100.0 * _U) * abs(s)


_BRACKET_TERMS = 8  # the series' terms k = 1 .. 8 make a candidate's bracket (see _bracket)


@njit(cache=True, nogil=True)
def _bracket(S, x, lin, coef_a, ia, coef_b, ib, s0, sc, n, lo, hi, j):
    """``lo[j] <= closed form <= hi[j]`` for a candidate the series may score (x = S max(r, q)
    < 0.75): the series' first :data:`_BRACKET_TERMS` terms, S lin + sum_k S^k (coef_a[ia] +
    coef_b[ib])[k - 2] for k <= 8 (every term is >= 0, so a lower bound), the remainder bound of
    :func:`bapp.information._series_gain` from k = 9 on, and twice the error bound
    :func:`_score_error` between series and closed form. Eight terms: on fig3 missions (maps
    near their prior, x often near 1/2) two terms left three quarters of the candidates in
    reach of the beam; eight cost about half a series and rule out most of them."""
    a = S * lin
    Sk = S
    for m in range(_BRACKET_TERMS - 1):
        Sk *= S
        a += Sk * (coef_a[ia, m] + coef_b[ib, m])
    x3 = x * x * x
    x9 = x3 * x3 * x3
    tail = 1.001 * n * x9 / (72.0 * (1.0 - x))
    e = 2.0 * _score_error(S, abs(a) + tail, s0, sc, n)
    lo[j] = a - e
    hi[j] = a + tail + e


@njit(cache=True, nogil=True)
def _count_at_least(a, n, v):
    """How many of a[:n] are >= v (a branch-free loop)."""
    k = 0
    for i in range(n):
        k += a[i] >= v
    return k


@njit(cache=True, nogil=True)
def _floor_of_top(a, n, k):
    """A value theta with at least k of a[:n] >= theta, at most 1/4096 of their range below the
    k-th largest (k <= n, the values finite): bisection on the value, each step a count
    that the processor need not predict, instead of a selection whose every comparison it
    mispredicts half the time."""
    lo = a[0]
    hi = a[0]
    for i in range(1, n):
        if a[i] < lo:
            lo = a[i]
        if a[i] > hi:
            hi = a[i]
    if _count_at_least(a, n, hi) >= k:
        return hi
    for _ in range(12):  # count(a >= lo) >= k > count(a >= hi) throughout
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        if _count_at_least(a, n, mid) >= k:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def _repeats(c_hash, c_parent, n_c, shared, table, stamp, tag):
    """How many candidates of a step repeat the cell set (hash) of an earlier one, looking only
    at children of ``shared`` parents (no other candidate can repeat a set); ``table`` slots
    stamped with ``tag`` are filled."""
    mask = table.shape[0] - 1
    n = 0
    for j in range(n_c):
        if not shared[c_parent[j]]:
            continue
        h = c_hash[j]
        sl = (h ^ (h >> 29)) & mask
        while stamp[sl] == tag and table[sl] != h:
            sl = (sl + 1) & mask
        if stamp[sl] == tag:
            n += 1
        else:
            stamp[sl] = tag
            table[sl] = h
    return n


@njit(cache=True, nogil=True)
def _prune(c_lo, c_hi, n_c, W, tie_rel, live, dups):
    """The candidates of a step that may be kept, into ``live``; returns how many.

    With D candidates whose cell set (hash) repeats another's, at least W distinct cell sets
    have a lower bound at or above theta, a value at most the (W + D)-th largest lower bound,
    so the leader of the last tie group the selection keeps is at or above theta too (else
    those W would all sit in earlier groups and fill the beam first). A candidate whose upper
    bound is more than the tie tolerance below theta is then in a later group than every kept
    one: no score of it is needed, and the selection over the rest keeps what it would keep
    over all (:func:`_select_live`). The tolerance is taken from the largest upper bound, which
    is at least the step's largest score.

    ``dups`` is at least D (see :func:`_beam_inc`)."""
    k = W + dups
    if k >= n_c:
        for j in range(n_c):
            live[j] = j
        return n_c
    top = 0.0
    odd = 0
    for j in range(n_c):
        odd += not (math.isfinite(c_lo[j]) and not math.isnan(c_hi[j]))
        top = max(top, c_hi[j])
    if odd > 0:  # a bound that is not a number: nothing to go by
        for j in range(n_c):
            live[j] = j
        return n_c
    theta = _floor_of_top(c_lo, n_c, k)
    cut = (theta - tie_rel * top * (1.0 + 1e-12)) - 1e-15 * abs(theta)
    n = 0
    for j in range(n_c):  # without a branch: write j, keep it when it may be kept
        live[n] = j
        n += not c_hi[j] < cut
    return n
