"""The beam search: its numba kernels and the Python drivers that call them.

:func:`beam_search` (one robot) and :func:`_sweep_batch` (every alpha of every robot of a
round, in one call that holds no lock) run the full-path reference kernel :func:`_beam_kernel`
or the incremental one :func:`_beam_kernel_inc` (each candidate scored from its parent's
running state), as the switches of :mod:`bapp.model.search.switches` say. :func:`beam_setup`
makes the start cells and tie-break keys every beam search starts from; :func:`_hash_keys` the
keys of the duplicate test; :func:`_choose` the alpha sweep's choice per robot.

The kernels share their scratch layouts (:func:`_step_arrays`, :func:`_inc_scratch`,
:func:`_beam_work`), which is why they stay in one module.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bapp.model import pcg
from bapp.information import SERIES_TERMS, CellTables, _closed_form, _finish_sa, _score_path, _series_gain, _series_row
from bapp.model.search.switches import CLOSED_FORM, INCREMENTAL, LAZY_KEYS, PRUNE, RESCORED, TIE_REL
from bapp.model.search.grid import Grid, _start_cells_into, start_cells
from bapp.model.search.selection import (_bracket, _keys_start, _keys_step, _prune, _repeats, _score_error, _select,
                                         _select_fast, _select_live, _select_scratch)


_HASH_KEYS = np.random.default_rng(0x5EED_BA99).integers(1, 2**63 - 1, size=(2, 1 << 16), dtype=np.int64)


# ---------------------------------------------------------------------------- beam search
@njit(cache=True, nogil=True)
def _step_arrays(W, T, max_cand):
    """Scratch of one beam step: the next beam's cells and hashes, the candidates' parent,
    cell, hash, score and sort key, and the indices of the kept ones."""
    return (np.empty((W, T), dtype=np.int64), np.empty(W, dtype=np.int64), np.empty(max_cand, dtype=np.int64),
            np.empty(max_cand, dtype=np.int64), np.empty(max_cand, dtype=np.int64), np.empty(max_cand),
            np.empty(max_cand), np.empty(W, dtype=np.int64))


@njit(cache=True, nogil=True)
def _can_step(beam, b, t, c, allowed, revisit):
    """Whether beam entry b (t cells long) may step into cell c: in the map, in the region,
    and, unless revisits are allowed, not on the path already."""
    if c < 0 or not allowed[c]:
        return False
    if not revisit:
        for j in range(t):
            if beam[b, j] == c:
                return False
    return True


@njit(cache=True, nogil=True)
def _advance(sel, n_new, t, c_parent, c_cell, c_score, beam, beam_hash, beam_score, nb_beam, nb_hash):
    """Make the kept candidates ``sel[:n_new]`` (hashes in ``nb_hash``) the beam: each is its
    parent's t cells plus its own cell."""
    for kept in range(n_new):
        j = sel[kept]
        par = c_parent[j]
        for qq in range(t):
            nb_beam[kept, qq] = beam[par, qq]
        nb_beam[kept, t] = c_cell[j]
    for b in range(n_new):
        for qq in range(t + 1):
            beam[b, qq] = nb_beam[b, qq]
        beam_hash[b] = nb_hash[b]
        beam_score[b] = c_score[sel[b]]


@njit(cache=True, nogil=True)
def _rescore(beam, t, n_c, c_parent, c_cell, st, log_s1, ent_p0, cterm, p, r, q, c_score, buf):
    """The closed form of every candidate of step t >= 1 (parent beam entry, cell), from the
    parents' running sums: the scores the reference kernel gives them, bit for bit."""
    for j in range(n_c):
        b = c_parent[j]
        c = c_cell[j]
        for k in range(t):
            buf[k] = beam[b, k]
        buf[t] = c
        l_s = st[b, 0] + log_s1[c]
        if l_s == -math.inf or l_s == 0.0:
            c_score[j] = 0.0
        else:
            c_score[j] = _finish_sa(buf, t + 1, l_s, st[b, 1] + ent_p0[c], st[b, 2] + cterm[c], p, r, q)


@njit(cache=True, nogil=True)
def _beam_kernel_inc(T, W, tie_rel, first, nbrs, allowed, noise, stream, hkeys, p, log_path, log_s1, ent_p0, r, q,
                     cterm, counts, prune=True):
    """:func:`_beam_kernel` for self-avoiding Shannon-form objectives, each candidate scored from
    its parent's running state (log S, the sums of H(p^0) and cterm, max(r, q) and the series
    coefficients of bapp.information._series_gain); a candidate the series cannot score to
    SERIES_EPS gets the closed form over its path, as in the reference kernel. The returned
    score is the closed form of the best path from the same running sums as the reference's.

    With ``prune``, a step that makes more candidates than the beam keeps brackets each one
    first (:func:`_bracket`) and computes the series only for those :func:`_prune` cannot rule
    out: the same selection, with the series of about a quarter of the candidates on the bench's
    TID plan. ``counts``
    (four entries, see :data:`RESCORED`) gathers the diagnostics."""
    scratch = _inc_scratch(p.shape[0], T, W, nbrs.shape[1], first.shape[0])
    return _beam_inc(T, W, tie_rel, first, nbrs, allowed, noise, stream, hkeys, p, log_path, log_s1, ent_p0, r, q,
                     cterm, counts, scratch, prune)


@njit(cache=True, nogil=True)
def _inc_scratch(n_cells, T, W, K, n_first):
    """The scratch of :func:`_beam_inc` for searches of up to n_first start cells.

    Per cell: each cell's series row slot (-1: none), the path marks (tags below the counter
    never match again), the running tag counter, and the rows (coefficients, max(r, q), s_c and
    the cell of each). A search leaves the slots and marks as it found them, so one scratch
    serves every search of a batch without an O(cells) reset each (a 500-robot round on a
    large map: 3,500 searches of a 36,000-cell window). Then the per-search arrays
    (:func:`_beam_work`), made once: the 30-odd arrays a search used to allocate were half of
    such a round's kernel time, and their allocations did not shorten on two threads (measured)."""
    cap = min(n_cells, W * K * T + n_first)
    return (np.full(n_cells, -1, dtype=np.int32), np.full(n_cells, -1, dtype=np.int64), np.zeros(1, dtype=np.int64),
            np.empty((cap, SERIES_TERMS)), np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int64),
            _beam_work(T, W, K, n_first))


@njit(cache=True, nogil=True)
def _beam_work(T, W, K, n_first):
    """The arrays one beam search of :func:`_beam_inc` works in, for up to n_first start cells:
    the beam and the next one (cells, hashes, running state, series coefficients), the
    candidates (_step_arrays, the two-pass brackets, _select_scratch), and the tables of the
    parents' and children's cell sets. A search sets every value it reads; the stamped tables,
    c_wait and shared, which it reads before it sets them, it clears first."""
    M = SERIES_TERMS
    max_cand = max(W * K, n_first)
    size_set = 16
    while size_set < 2 * W:
        size_set *= 2
    size_child = 16
    while size_child < 2 * max_cand:
        size_child *= 2
    nb_beam, nb_hash, c_parent, c_cell, c_hash, c_score, c_key, sel = _step_arrays(W, T, max_cand)
    return (np.empty((W, T), dtype=np.int64), np.empty(W, dtype=np.int64), nb_beam, nb_hash, c_parent, c_cell,
            c_hash, c_score, c_key, sel, np.empty((W, 4)), np.empty((W, M)), np.empty((W, 4)), np.empty((W, M)),
            np.empty(1, dtype=np.int64), np.empty(T, dtype=np.int64), np.empty(max_cand), np.empty(max_cand),
            np.zeros(max_cand, dtype=np.bool_), np.empty(max_cand), np.empty(max_cand),
            np.empty(max_cand, dtype=np.int64), _select_scratch(max_cand, W), np.empty(size_set, dtype=np.int64),
            np.empty(size_set, dtype=np.int64), np.zeros(size_set, dtype=np.int64), np.zeros(W, dtype=np.bool_),
            np.empty(size_child, dtype=np.int64), np.zeros(size_child, dtype=np.int64))


@njit(cache=True, nogil=True)
def _beam_inc(T, W, tie_rel, first, nbrs, allowed, noise, stream, hkeys, p, log_path, log_s1, ent_p0, r, q,
              cterm, counts, scratch, prune):
    """:func:`_beam_kernel_inc` in the caller's scratch (:func:`_inc_scratch`, made for at
    least ``first.shape[0]`` start cells and these T and W); ``prune``: as :data:`PRUNE`."""
    if counts.shape[0] < 4:  # the kernel writes four counters (numba does not check bounds)
        raise ValueError("counts must hold 4 entries (see bapp.model.search.RESCORED)")
    M = SERIES_TERMS
    K = nbrs.shape[1]
    # series rows of the cells met, filled on first use (slot -1: not yet); no more cells can be
    # met than candidates are made. s_cell: s_c = exp(ln s_c) of each row's cell
    slot, on_path, tag_box, rows, rhos, s_cell, row_cell, work = scratch
    (beam, beam_hash, nb_beam, nb_hash, c_parent, c_cell, c_hash, c_score, c_key, sel,
     st, coef, nst, ncoef, buf, buf_path, c_lo, c_hi, c_wait, c_S, c_rho, live, sel_work,
     set_hash, set_first, set_stamp, shared, child_hash, child_stamp) = work
    # st, nst: the running state per beam entry, and the next beam's (log S, sum H(p^0), sum
    # cterm, max(r, q)); coef, ncoef: their series coefficients. Two-pass scoring (_bracket,
    # _prune): each candidate's bracket, whether its series is still to come (with its S and
    # max(r, q) for it), the candidates that may be kept, and a table of the parents' cell sets
    # (a slot stamped with the step is filled): the stamps and flags start cleared
    c_wait[:] = False
    set_stamp[:] = 0
    shared[:] = False
    child_stamp[:] = 0
    sel_work[4][:] = 0
    n_rows = 0
    tag = tag_box[0]
    set_mask = set_hash.shape[0] - 1
    keys = _keys_start(noise, stream)
    n_beam = 0
    length = 0
    next_try = 0  # the first step that may score in two passes again (the order of work only)
    for t in range(T):
        n_c = 0
        err = 0.0  # the largest error bound of a series score of this step (closed forms: 0)
        defer = False
        if t == 0:
            for j in range(first.shape[0]):
                c = first[j]
                buf[0] = c
                c_parent[n_c] = -1
                c_cell[n_c] = c
                c_hash[n_c] = hkeys[0, c] + hkeys[1, c]
                c_score[n_c] = _finish_sa(buf, 1, log_path + log_s1[c], ent_p0[c], cterm[c], p, r, q)
                n_c += 1
        else:
            # more candidates than the beam keeps can be made: score them in two passes, a
            # cheap bracket of each first, the series only for those that may be kept
            defer = prune and n_beam * K > W and t >= next_try
            # two candidates have the same cell set only when they add the same cell to parents
            # with the same cells: the parents' sets go into a table (a slot stamped with the
            # step is filled, so it is never cleared), and only the children of parents that
            # share a set are looked at for repeats (_repeats)
            shares = 0
            for b in range(n_beam):
                last = beam[b, t - 1]
                h = beam_hash[b] - hkeys[1, last]  # the parent's cell set
                if defer:
                    shared[b] = False
                    sl = (h ^ (h >> 29)) & set_mask
                    while set_stamp[sl] == t and set_hash[sl] != h:
                        sl = (sl + 1) & set_mask
                    if set_stamp[sl] == t:
                        shared[b] = True
                        shared[set_first[sl]] = True
                        shares += 1
                    else:
                        set_stamp[sl] = t
                        set_hash[sl] = h
                        set_first[sl] = b
                ls_b = st[b, 0]
                rho_b = st[b, 3]
                S_b = math.exp(ls_b)
                tag += 1  # the parent's cells, marked: a revisit is one look-up, not a scan of the path
                for j in range(t):
                    on_path[beam[b, j]] = tag
                s0_b = st[b, 1]
                sc_b = st[b, 2]
                for k in range(K):
                    c = nbrs[last, k]
                    if c < 0 or not allowed[c] or on_path[c] == tag:
                        continue
                    sl = slot[c]
                    if sl < 0:
                        rhos[n_rows] = _series_row(p[c], r[c], q[c], rows[n_rows])
                        s_cell[n_rows] = math.exp(log_s1[c])
                        row_cell[n_rows] = c
                        slot[c] = n_rows
                        sl = n_rows
                        n_rows += 1
                    l_s = ls_b + log_s1[c]
                    s0 = s0_b + ent_p0[c]
                    sc = sc_b + cterm[c]
                    wait = False
                    if l_s == -math.inf or l_s == 0.0:
                        s = 0.0  # as the closed form: a certain failure or return tells nothing
                    else:
                        rho = rhos[sl]
                        if rho_b > rho:
                            rho = rho_b
                        # S of the candidate as S_parent s_c: within 2 ulp of exp(log S), and
                        # one product instead of an exp (the closed form below takes exp(log S))
                        S_c = S_b * s_cell[sl]
                        x = S_c * rho
                        if defer and x < 0.75:  # the series may score it: bracket it for now
                            c_S[n_c] = S_c
                            c_rho[n_c] = rho
                            _bracket(S_c, x, -(s0 + sc), coef, b, rows, sl, s0, sc, t + 1, c_lo, c_hi, n_c)
                            wait = True
                            s = math.nan
                        else:
                            s = _series_gain(S_c, -(s0 + sc), coef, b, rows, sl, t + 1, rho)
                            if s < 0.0:  # the series cannot vouch for this one: the closed form
                                beam[b, t] = c
                                s = _finish_sa(beam[b], t + 1, l_s, s0, sc, p, r, q)
                            else:
                                e = _score_error(S_c, s, s0, sc, t + 1)
                                if e > err:
                                    err = e
                    if defer:
                        c_wait[n_c] = wait
                        if not wait:  # the closed form (x >= 0.75: no series)
                            c_lo[n_c] = s
                            c_hi[n_c] = s
                    c_parent[n_c] = b
                    c_cell[n_c] = c
                    c_hash[n_c] = h + hkeys[0, c] + hkeys[1, c]
                    c_score[n_c] = s
                    n_c += 1
        if n_c == 0:
            break
        n_live = n_c
        if defer:
            dups = 0
            if shares > 0:
                dups = _repeats(c_hash, c_parent, n_c, shared, child_hash, child_stamp, t)
            n_live = _prune(c_lo, c_hi, n_c, W, tie_rel, live, dups)
            if 4 * n_live > 3 * n_c:  # it ruled out less than a quarter: score the next steps at once
                next_try = t + 4
            for jj in range(n_live):  # the series for the candidates that may be kept
                j = live[jj]
                if not c_wait[j]:
                    continue
                b = c_parent[j]
                c = c_cell[j]
                sl = slot[c]
                s0 = st[b, 1] + ent_p0[c]
                sc = st[b, 2] + cterm[c]
                S_c = c_S[j]
                s = _series_gain(S_c, -(s0 + sc), coef, b, rows, sl, t + 1, c_rho[j])
                if s < 0.0:
                    for qq in range(t):
                        buf_path[qq] = beam[b, qq]
                    buf_path[t] = c
                    s = _finish_sa(buf_path, t + 1, st[b, 0] + log_s1[c], s0, sc, p, r, q)
                else:
                    e = _score_error(S_c, s, s0, sc, t + 1)
                    if e > err:
                        err = e
                c_score[j] = s
        else:
            for j in range(n_c):
                live[j] = j
        noise_t = _keys_step(keys, noise, t, n_c)
        n_new = _select_live(c_score, c_hash, live, n_live, tie_rel, noise_t, c_key, sel, nb_hash, W, 4.0 * err,
                             sel_work, t + 1)
        counts[0] += 1
        counts[2] += n_c
        counts[3] += n_live
        if n_new < 0:
            counts[1] += 1
            counts[3] += n_c - n_live
            # a grouping decision is closer to the tie tolerance than the series can vouch for:
            # this step's candidates get the closed form, the reference kernel's own scores
            _rescore(beam, t, n_c, c_parent, c_cell, st, log_s1, ent_p0, cterm, p, r, q, c_score, buf_path)
            n_new = _select_fast(c_score, c_hash, n_c, tie_rel, noise_t, c_key, sel, nb_hash, W)
        # the kept candidates' state: their parent's plus their cell's
        for kept in range(n_new):
            j = sel[kept]
            c = c_cell[j]
            sl = slot[c]
            if sl < 0:  # a first cell (t = 0) has no row yet
                rhos[n_rows] = _series_row(p[c], r[c], q[c], rows[n_rows])
                s_cell[n_rows] = math.exp(log_s1[c])
                row_cell[n_rows] = c
                slot[c] = n_rows
                sl = n_rows
                n_rows += 1
            par = c_parent[j]
            if par < 0:
                nst[kept, 0] = log_path + log_s1[c]
                nst[kept, 1] = ent_p0[c]
                nst[kept, 2] = cterm[c]
                nst[kept, 3] = rhos[sl]
                for m in range(M):
                    ncoef[kept, m] = rows[sl, m]
            else:
                nst[kept, 0] = st[par, 0] + log_s1[c]
                nst[kept, 1] = st[par, 1] + ent_p0[c]
                nst[kept, 2] = st[par, 2] + cterm[c]
                nst[kept, 3] = max(st[par, 3], rhos[sl])
                for m in range(M):
                    ncoef[kept, m] = coef[par, m] + rows[sl, m]
        for kept in range(n_new):  # the next beam's cells and hashes (_advance without copying back)
            j = sel[kept]
            par = c_parent[j]
            for qq in range(t):
                nb_beam[kept, qq] = beam[par, qq]
            nb_beam[kept, t] = c_cell[j]
        # the next beam's arrays become the beam's, and the old ones the next scratch
        beam, nb_beam = nb_beam, beam
        beam_hash, nb_hash = nb_hash, beam_hash
        st, nst = nst, st
        coef, ncoef = ncoef, coef
        n_beam = n_new
        length = t + 1
    for i in range(n_rows):  # the scratch as it was found
        slot[row_cell[i]] = -1
    tag_box[0] = tag
    if n_beam == 0:
        return np.empty(0, dtype=np.int64), 0.0
    # the beam is sorted best first; its score as the reference kernel computes it
    best = beam[0, :length].copy()
    return best, _finish_sa(best, length, st[0, 0], st[0, 1], st[0, 2], p, r, q)


@njit(cache=True, nogil=True)
def _beam_kernel(T, W, revisit, tie_rel, closed_form, first, nbrs, allowed, noise, stream, hkeys,
                 p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm, code, alpha, beta):
    n_cells = p.shape[0]
    K = nbrs.shape[1]
    max_cand = max(W * K, first.shape[0])
    beam = np.empty((W, T), dtype=np.int64)
    beam_hash = np.empty(W, dtype=np.int64)
    beam_score = np.empty(W)
    # running sums of the self-avoiding Shannon closed form, per beam entry and candidate
    fast = closed_form and code == 0 and not revisit
    beam_sums = np.zeros((W, 3))
    c_sums = np.zeros((max(W * K, first.shape[0]), 3))
    nb_beam, nb_hash, c_parent, c_cell, c_hash, c_score, c_key, sel = _step_arrays(W, T, max_cand)
    buf = np.empty(T, dtype=np.int64)
    # scratch over cells for the general formula only: the closed form needs none
    n_scratch = 1 if fast else n_cells
    stamp = np.full(n_scratch, -1, dtype=np.int64)
    count = np.zeros(n_scratch, dtype=np.int64)
    distinct = np.empty(T, dtype=np.int64)
    keys = _keys_start(noise, stream)
    tag = 0
    n_beam = 0
    length = 0
    for t in range(T):
        n_c = 0
        if t == 0:
            for j in range(first.shape[0]):
                c = first[j]
                buf[0] = c
                if fast:
                    # log S starts from the failure model's factor on the whole path (0 for per_step)
                    l_s = log_path + log_s1[c]
                    c_sums[n_c, 0] = l_s
                    c_sums[n_c, 1] = ent_p0[c]
                    c_sums[n_c, 2] = cterm[c]
                    s = _finish_sa(buf, 1, l_s, ent_p0[c], cterm[c], p, r, q)
                else:
                    s = _score_path(buf, 1, p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm,
                                    code, alpha, beta, stamp, count, distinct, tag, closed_form)
                    tag += 1
                c_parent[n_c] = -1
                c_cell[n_c] = c
                c_hash[n_c] = hkeys[0, c] + hkeys[1, c]
                c_score[n_c] = s
                n_c += 1
        else:
            for b in range(n_beam):
                last = beam[b, t - 1]
                for k in range(K):
                    c = nbrs[last, k]
                    if not _can_step(beam, b, t, c, allowed, revisit):
                        continue
                    for j in range(t):
                        buf[j] = beam[b, j]
                    buf[t] = c
                    if fast:
                        l_s = beam_sums[b, 0] + log_s1[c]
                        s0 = beam_sums[b, 1] + ent_p0[c]
                        sc = beam_sums[b, 2] + cterm[c]
                        c_sums[n_c, 0] = l_s
                        c_sums[n_c, 1] = s0
                        c_sums[n_c, 2] = sc
                        s = _finish_sa(buf, t + 1, l_s, s0, sc, p, r, q)
                    else:
                        s = _score_path(buf, t + 1, p, log1m_lam, log1m_gamma, log_path, log_s1, ent_p, ent_p0, r, q, cterm,
                                        code, alpha, beta, stamp, count, distinct, tag, closed_form)
                        tag += 1
                    c_parent[n_c] = b
                    c_cell[n_c] = c
                    c_hash[n_c] = beam_hash[b] - hkeys[1, last] + hkeys[0, c] + hkeys[1, c]
                    c_score[n_c] = s
                    n_c += 1
        if n_c == 0:
            break
        n_new = _select(c_score, c_hash, n_c, tie_rel, _keys_step(keys, noise, t, n_c), c_key, sel, nb_hash, W)
        _advance(sel, n_new, t, c_parent, c_cell, c_score, beam, beam_hash, beam_score, nb_beam, nb_hash)
        for kept in range(n_new):
            for q3 in range(3):
                beam_sums[kept, q3] = c_sums[sel[kept], q3]
        n_beam = n_new
        length = t + 1
    if n_beam == 0:
        return np.empty(0, dtype=np.int64), 0.0
    # the beam is sorted best first
    return beam[0, :length].copy(), beam_score[0]


@njit(cache=True, nogil=True)
def _sweep_batch(T, W, tie_rel, nbrs, hkeys, allowed, base, cols, tabs, log_paths, own_tab, sh_tab, stream, offsets,
                 paths, lengths, own, gain, counts, prune=True, starts=None, n_starts=None):
    """Every alpha's beam search of robots i = 0 .. R - 1 of a round (one region ``allowed[i]``
    each) and the Shannon gain of each path: what :meth:`bapp.model.planners.SweepPlanner.plan`
    does for one robot, in one call that holds no lock.

    Tables by index into ``tabs`` (G, 6, cells: p, log_s1, ent_p0, r, q, cterm) and
    ``log_paths`` (G,): search k of robot i under ``own_tab[i, k]``, its gain under
    ``sh_tab[i]``. Robot i's searches take their tie-break keys from the stream ``stream``
    (:func:`bapp.model.pcg.stream_state`) from draw ``offsets[i]`` on, one (T, N) block each in
    order, as its own planner would draw them (none for an empty region). Writes path k of
    robot i to ``paths[i, k, :lengths[i, k]]``, its own score to ``own[i, k]`` and its gain to
    ``gain[i, k]`` (0 for an empty path): the numbers beam_search and shannon_gain return.
    ``starts``, ``n_starts``: robot i's start cells ``starts[i, :n_starts[i]]`` when known
    (:func:`known_starts`); else the kernel finds them in ``allowed[i]``."""
    R, A = own_tab.shape
    K = nbrs.shape[1]
    first_buf = np.empty(K, dtype=np.int64)
    scratch = _inc_scratch(tabs.shape[2], T, W, K, K)  # at most K start cells
    noise_buf = np.empty((1, max(W * K, K)))  # a search's row of tie-break keys
    for i in range(R):
        if n_starts is None:
            nf = _start_cells_into(nbrs, allowed[i], base, cols, first_buf)
        else:
            nf = n_starts[i]
            for j in range(nf):
                first_buf[j] = starts[i, j]
        if nf == 0:
            for k in range(A):
                lengths[i, k] = 0
                own[i, k] = 0.0
                gain[i, k] = 0.0
            continue
        first = first_buf[:nf]
        n_keys = max(W * K, nf)  # W K: a region has at most K start cells
        noise = noise_buf
        g0 = sh_tab[i]
        for k in range(A):
            st = pcg.advanced(stream, offsets[i] + k * T * n_keys)
            g = own_tab[i, k]
            path, s = _beam_inc(T, W, tie_rel, first, nbrs, allowed[i], noise, st, hkeys, tabs[g, 0], log_paths[g],
                                tabs[g, 1], tabs[g, 2], tabs[g, 3], tabs[g, 4], tabs[g, 5], counts, scratch, prune)
            n = path.shape[0]
            lengths[i, k] = n
            for j in range(n):
                paths[i, k, j] = path[j]
            own[i, k] = s
            if n == 0:
                gain[i, k] = 0.0
            else:
                gain[i, k] = _closed_form(path, n, log_paths[g0], tabs[g0, 1], tabs[g0, 2], tabs[g0, 5], tabs[g0, 0],
                                          tabs[g0, 3], tabs[g0, 4])


@njit(cache=True, nogil=True)
def _choose(scores, one, tie_rel, best, decisive):
    """The alpha sweep's choice for every robot of a batch, as SweepPlanner's loop over
    :func:`bapp.model.planners._beats` makes it: ``best[i]`` is the first candidate k whose score
    ``scores[i, k]`` beats the best so far by more than the relative tie tolerance, and
    ``decisive[i]`` whether it beats candidate ``one`` (the alpha = 1 path) that way."""
    R, A = scores.shape
    for i in range(R):
        b = 0
        bs = scores[i, 0]
        for k in range(1, A):
            s = scores[i, k]
            if s - bs > tie_rel * max(abs(s), abs(bs)):
                b = k
                bs = s
        best[i] = b
        sh = scores[i, one]
        decisive[i] = bs - sh > tie_rel * max(abs(bs), abs(sh))


_NO_STREAM = np.empty(0, dtype=np.uint64)


def beam_setup(grid: Grid, allowed: np.ndarray, base: int, T: int, beam_width: int, rng: np.random.Generator,
               first: np.ndarray | None = None, lazy: bool = False):
    """What every beam search starts from: ``(first cells, neighbour table, tie-break keys,
    stream)``, or None when the region is empty. ``first``: the :func:`start_cells` of
    (grid, allowed, base) when the caller has them (a sweep planner searches the same region
    once per alpha).

    The keys are one (T, N) block of ``rng.random`` draws, N = max(W K, start cells), the same
    for any objective, so two beam searches of one planner consume its stream alike. With
    ``lazy`` and a PCG64 generator they are not drawn: ``stream`` is the generator's state at
    the block's start (:mod:`bapp.model.pcg`), the keys are a (1, N) scratch row the kernel fills
    with the doubles the block would hold, and ``rng`` is advanced past the block here.
    Otherwise ``stream`` is empty and the keys are the block."""
    if T < 1:
        raise ValueError(f"path_length must be >= 1; got {T}")
    if beam_width < 1:
        raise ValueError(f"beam_width must be >= 1; got {beam_width}")
    if first is None:
        first = start_cells(grid, allowed, base)
    if first.size == 0:
        return None
    nbrs = grid.neighbours
    n_keys = max(beam_width * nbrs.shape[1], first.size)
    stream = pcg.stream_state(rng) if lazy else None
    if stream is None:
        return first, nbrs, rng.random((T, n_keys)), _NO_STREAM
    rng.bit_generator.advance(T * n_keys)
    return first, nbrs, np.empty((1, n_keys)), stream


def beam_search(grid: Grid, tables: CellTables, base: int, allowed: np.ndarray, T: int, beam_width: int,
                rng: np.random.Generator, allow_revisit: bool = False, first: np.ndarray | None = None):
    """Best path (flat cells, length <= T) under the objective of `tables`, and its score.

    `allowed` is the flat mask from :func:`allowed_cells`. Returns ``(cells, score)``; the path
    is shorter than T only when the region holds no feasible path of length T, and empty
    when the region is empty. ``first``: as in :func:`beam_setup`. The tie-break keys are made
    in the kernel from the generator's stream when it is a PCG64 (:mod:`bapp.model.pcg`): the same
    keys and the same stream afterwards as drawing them, without the draws no step reads.
    """
    setup = beam_setup(grid, allowed, base, T, beam_width, rng, first, lazy=LAZY_KEYS[0])
    if setup is None:
        return np.empty(0, dtype=np.int64), 0.0
    first, nbrs, noise, stream = setup
    hkeys = _hash_keys(grid)
    t = tables
    if INCREMENTAL[0] and CLOSED_FORM[0] and t.ent_code == 0 and not allow_revisit:
        path, score = _beam_kernel_inc(int(T), int(beam_width), TIE_REL, first, nbrs, allowed, noise, stream, hkeys,
                                       t.p, t.log_path, t.log_s1, t.ent_p0, t.r, t.q, t.cterm, RESCORED, PRUNE[0])
        return path, float(score)
    path, score = _beam_kernel(int(T), int(beam_width), bool(allow_revisit), TIE_REL, CLOSED_FORM[0],
                               first, nbrs, allowed, noise, stream, hkeys,
                               t.p, t.log1m_lam, t.log1m_gamma, t.log_path, t.log_s1, t.ent_p, t.ent_p0,
                               t.r, t.q, t.cterm, t.ent_code, t.alpha, t.beta)
    return path, float(score)


_KEY_CACHE: dict = {}


def _map_keys(n_cells):
    """The two hash keys of every cell of an n_cells map (drawn once per map size)."""
    if n_cells <= _HASH_KEYS.shape[1]:
        return _HASH_KEYS[:, :n_cells]
    keys = _KEY_CACHE.get(n_cells)
    if keys is None:
        keys = np.random.default_rng(0x5EED_BA99).integers(1, 2**63 - 1, size=(2, n_cells), dtype=np.int64)
        if len(_KEY_CACHE) >= 2:
            _KEY_CACHE.clear()
        _KEY_CACHE[n_cells] = keys
    return keys


_WINDOW_KEYS: dict = {}


def _hash_keys(grid: Grid):
    """Hash keys of the grid's cells: those of the map cells a window covers."""
    if grid.full is None:
        return _map_keys(grid.n_cells)
    key = (grid.rows, grid.cols, grid.origin, grid.full)
    keys = _WINDOW_KEYS.get(key)
    if keys is None:
        (r0, c0), (full_rows, full_cols) = grid.origin, grid.full
        idx = ((r0 + np.arange(grid.rows))[:, None] * full_cols + (c0 + np.arange(grid.cols))[None, :]).ravel()
        keys = np.ascontiguousarray(_map_keys(full_rows * full_cols)[:, idx])
        if len(_WINDOW_KEYS) >= 4:
            _WINDOW_KEYS.clear()
        _WINDOW_KEYS[key] = keys
    return keys
