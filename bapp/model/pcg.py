"""NumPy's PCG64 stream inside numba kernels: draw only the uniforms a kernel reads.

A beam search takes a (T, N) block of tie-break keys from the planner's generator, but a step
reads only as many keys as it has candidates, often far fewer than N (a narrow sector, a
path pressed against the edge of its region). Drawing the whole block cost 35-45 us per
search (15 x 512 doubles), more than the search itself for the small plans of a 500-robot
round. Here a kernel makes the keys of step t itself, starting from the generator's state
jumped ahead by t N draws; the caller then advances the generator by the whole block, so
its stream ends where drawing the block would have left it.

The arithmetic is NumPy's (numpy/random/src/pcg64): a 128-bit LCG (state = state * M + inc
mod 2^128), output XSL-RR (the two 64-bit halves xor-ed, rotated right by the top six bits
of the state), and ``random()`` takes one output per double: (out >> 11) * 2^-53, after the
state step. The 128-bit products are LLVM's (a numba intrinsic on uint64 halves). Every key is the same double
NumPy would draw at that position (tests/model/test_pcg.py).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

_MASK64 = (1 << 64) - 1
# NumPy's PCG64 multiplier (PCG_DEFAULT_MULTIPLIER_128), as high and low 64-bit halves
_MULT_HI = np.uint64(2549297995355413924)
_MULT_LO = np.uint64(4865540595714422341)
_TO_DOUBLE = 1.0 / 9007199254740992.0


def stream_state(rng: np.random.Generator) -> np.ndarray | None:
    """``[state_hi, state_lo, inc_hi, inc_lo]`` of a PCG64 generator, as uint64; None for any
    other bit generator, or one holding a buffered 32-bit half (NumPy's ``advance`` would drop
    it, a block of ``random()`` draws keeps it): the caller then draws the block itself."""
    bg = rng.bit_generator
    if type(bg) is not np.random.PCG64:
        return None
    st = bg.state
    if st["has_uint32"]:
        return None
    s, inc = st["state"]["state"], st["state"]["inc"]
    return np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64], dtype=np.uint64)


@intrinsic
def _muladd128(typingctx, s_hi, s_lo, m_hi, m_lo, c_hi, c_lo):
    """(s * m + c) mod 2^128 of three numbers given as uint64 (high, low) halves, returned the
    same way: LLVM's own 128-bit arithmetic, which x86-64 does in three multiplies."""
    args = (s_hi, s_lo, m_hi, m_lo, c_hi, c_lo)
    if not all(a == types.uint64 for a in args):
        return None
    sig = types.UniTuple(types.uint64, 2)(*args)

    def codegen(context, builder, signature, llargs):
        i128 = ir.IntType(128)
        sixty_four = ir.Constant(i128, 64)

        def join(hi, lo):
            return builder.or_(builder.shl(builder.zext(hi, i128), sixty_four), builder.zext(lo, i128))

        r = builder.add(builder.mul(join(llargs[0], llargs[1]), join(llargs[2], llargs[3])),
                        join(llargs[4], llargs[5]))
        hi = builder.trunc(builder.lshr(r, sixty_four), ir.IntType(64))
        lo = builder.trunc(r, ir.IntType(64))
        return context.make_tuple(builder, signature.return_type, [hi, lo])

    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def _mul128(ah, al, bh, bl):
    """(ah:al) * (bh:bl) mod 2^128, as (high, low)."""
    return _muladd128(ah, al, bh, bl, np.uint64(0), np.uint64(0))


@njit(cache=True, nogil=True, inline="always")
def _add128(ah, al, bh, bl):
    return _muladd128(ah, al, np.uint64(0), np.uint64(1), bh, bl)


@njit(cache=True, nogil=True)
def jump(inc_hi, inc_lo, delta):
    """(A, C) as (A_hi, A_lo, C_hi, C_lo) with A s + C the state ``delta`` steps after s, for
    the LCG of increment inc (Brown's jump-ahead, as NumPy's ``advance``)."""
    acc_mh, acc_ml = np.uint64(0), np.uint64(1)
    acc_ph, acc_pl = np.uint64(0), np.uint64(0)
    cur_mh, cur_ml = _MULT_HI, _MULT_LO
    cur_ph, cur_pl = inc_hi, inc_lo
    d = delta
    while d > 0:
        if d & 1:
            acc_mh, acc_ml = _mul128(acc_mh, acc_ml, cur_mh, cur_ml)
            acc_ph, acc_pl = _muladd128(acc_ph, acc_pl, cur_mh, cur_ml, cur_ph, cur_pl)
        # cur_plus = (cur_mult + 1) cur_plus, cur_mult = cur_mult^2
        m1h, m1l = _add128(cur_mh, cur_ml, np.uint64(0), np.uint64(1))
        cur_ph, cur_pl = _mul128(m1h, m1l, cur_ph, cur_pl)
        cur_mh, cur_ml = _mul128(cur_mh, cur_ml, cur_mh, cur_ml)
        d >>= 1
    return acc_mh, acc_ml, acc_ph, acc_pl


@njit(cache=True, nogil=True, inline="always")
def apply_jump(s_hi, s_lo, a_hi, a_lo, c_hi, c_lo):
    """A s + C mod 2^128: the state after the jump (A, C) from s."""
    return _muladd128(s_hi, s_lo, a_hi, a_lo, c_hi, c_lo)


@njit(cache=True, nogil=True, inline="always")
def _double(s_hi, s_lo):
    """NumPy's ``random()`` double from the state just stepped to: XSL-RR output, top 53 bits."""
    x = s_hi ^ s_lo
    rot = s_hi >> np.uint64(58)
    x = (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))
    return float(np.int64(x >> np.uint64(11))) * _TO_DOUBLE  # < 2^53: exact, and a signed convert


@njit(cache=True, nogil=True)
def fill(s_hi, s_lo, inc_hi, inc_lo, n, out):
    """out[:n] = the next n ``random()`` doubles of the stream at state s (s itself unchanged).

    Four interleaved chains (positions 4i, 4i + 1, ..., each stepped by the jump of 4): one
    chain waits on the latency of its 128-bit multiply, four keep the multiplier busy."""
    if n < 8:
        for j in range(n):
            s_hi, s_lo = _muladd128(s_hi, s_lo, _MULT_HI, _MULT_LO, inc_hi, inc_lo)
            out[j] = _double(s_hi, s_lo)
        return
    a_hi, a_lo, c_hi, c_lo = jump(inc_hi, inc_lo, 4)
    h0, l0 = _muladd128(s_hi, s_lo, _MULT_HI, _MULT_LO, inc_hi, inc_lo)
    h1, l1 = _muladd128(h0, l0, _MULT_HI, _MULT_LO, inc_hi, inc_lo)
    h2, l2 = _muladd128(h1, l1, _MULT_HI, _MULT_LO, inc_hi, inc_lo)
    h3, l3 = _muladd128(h2, l2, _MULT_HI, _MULT_LO, inc_hi, inc_lo)
    j = 0
    while j + 4 <= n:
        out[j] = _double(h0, l0)
        out[j + 1] = _double(h1, l1)
        out[j + 2] = _double(h2, l2)
        out[j + 3] = _double(h3, l3)
        h0, l0 = _muladd128(h0, l0, a_hi, a_lo, c_hi, c_lo)
        h1, l1 = _muladd128(h1, l1, a_hi, a_lo, c_hi, c_lo)
        h2, l2 = _muladd128(h2, l2, a_hi, a_lo, c_hi, c_lo)
        h3, l3 = _muladd128(h3, l3, a_hi, a_lo, c_hi, c_lo)
        j += 4
    if j < n:
        out[j] = _double(h0, l0)
    if j + 1 < n:
        out[j + 1] = _double(h1, l1)
    if j + 2 < n:
        out[j + 2] = _double(h2, l2)


@njit(cache=True, nogil=True)
def block(st, offset, n):
    """The n doubles at positions offset .. offset + n - 1 of the stream whose state is ``st``
    (from :func:`stream_state`): ``rng.random(offset + n)[offset:]``, without drawing the rest."""
    a_hi, a_lo, c_hi, c_lo = jump(st[2], st[3], offset)
    s_hi, s_lo = apply_jump(st[0], st[1], a_hi, a_lo, c_hi, c_lo)
    out = np.empty(n)
    fill(s_hi, s_lo, st[2], st[3], n, out)
    return out


@njit(cache=True, nogil=True)
def advanced(st, delta):
    """The stream state ``delta`` draws after ``st`` (as ``bit_generator.advance(delta)``)."""
    out = st.copy()
    a_hi, a_lo, c_hi, c_lo = jump(st[2], st[3], delta)
    out[0], out[1] = apply_jump(st[0], st[1], a_hi, a_lo, c_hi, c_lo)
    return out
