"""Tie-break keys made in the kernel from the PCG64 stream (bapp.model.pcg) against drawn ones.

A beam search reads its tie-break keys from one (T, N) block of the planner's
``rng.random`` draws. With ``search.LAZY_KEYS[0]`` on (the default) the block is not drawn:
the kernel makes, at each step, the keys its candidates read from the generator's state
jumped to that row, and the generator is advanced past the block. Every key must be the
double NumPy would have drawn there, and the generator must end where drawing would leave it.
"""

from __future__ import annotations

import numpy as np
import pytest

from bapp.model import pcg, search
from bapp.information import _tables_unchecked
from bapp.model.search import Grid, allowed_cells, beam_search

_MASK = (1 << 64) - 1


def _generators():
    """PCG64 generators in varied states: seeded, stepped an odd number of times, and with
    states whose halves have the top bits set (the rotation and the carries)."""
    out = [np.random.default_rng(s) for s in (0, 1, 2**63, 12345)]
    stepped = np.random.default_rng(7)
    stepped.random(1001)
    out.append(stepped)
    for state, inc in ((_MASK << 64 | _MASK, (1 << 128) - 1), (1 << 127, 1), (0, 3), (2**64 - 1, 2**64 + 1)):
        bg = np.random.PCG64()
        bg.state = {"bit_generator": "PCG64", "state": {"state": state, "inc": inc}, "has_uint32": 0, "uinteger": 0}
        out.append(np.random.Generator(bg))
    return out


@pytest.mark.parametrize("k", range(9))
def test_block_is_what_numpy_draws_at_every_offset(k):
    rng = _generators()[k]
    st = pcg.stream_state(rng)
    ref = rng.random(5000)
    for offset, n in ((0, 1), (0, 7), (0, 8), (3, 9), (511, 513), (512, 512), (1000, 4000), (4999, 1), (17, 0)):
        assert np.array_equal(pcg.block(st, offset, n), ref[offset:offset + n]), (offset, n)


@pytest.mark.parametrize("delta", [0, 1, 2, 3, 4, 7680, 2**31 + 5, 2**40 + 3, 2**62 + 1])
def test_jump_is_numpys_advance(delta):
    for rng in _generators():
        st = pcg.stream_state(rng)
        hi, lo, inc_hi, inc_lo = (int(x) for x in pcg.advanced(st, delta))
        rng.bit_generator.advance(delta)
        assert (hi << 64 | lo) == rng.bit_generator.state["state"]["state"]
        assert (inc_hi << 64 | inc_lo) == rng.bit_generator.state["state"]["inc"]


def test_stream_state_declines_other_generators_and_a_buffered_half():
    assert pcg.stream_state(np.random.Generator(np.random.MT19937(0))) is None
    assert pcg.stream_state(np.random.Generator(np.random.PCG64DXSM(0))) is None
    assert pcg.stream_state(np.random.Generator(np.random.Philox(0))) is None
    rng = np.random.default_rng(0)
    rng.integers(0, 10, dtype=np.int32)  # a 32-bit draw keeps the other half of its 64 bits
    assert rng.bit_generator.state["has_uint32"] == 1
    assert pcg.stream_state(rng) is None


def _search(lazy, rng, grid, t, base, allowed, T, W, revisit=False):
    was = search.LAZY_KEYS[0]
    search.LAZY_KEYS[0] = lazy
    try:
        return beam_search(grid, t, base, allowed, T, W, rng, revisit)
    finally:
        search.LAZY_KEYS[0] = was


def _same(x, y):
    """Equal generator states (dicts holding ints, strings and, for MT19937, an array)."""
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, np.ndarray):
        return np.array_equal(x, y)
    return x == y


def _gen(kind, seed):
    if kind == "pcg64":
        return np.random.default_rng(seed)
    if kind == "buffered":
        rng = np.random.default_rng(seed)
        rng.integers(0, 10, dtype=np.int32)
        return rng
    return np.random.Generator(np.random.MT19937(seed))


@pytest.mark.parametrize("kind", ["pcg64", "buffered", "mt19937"])
@pytest.mark.parametrize("objective, alpha, revisit", [("shannon", 1.0, False), ("be_prior", 0.5, False),
                                                       ("be_literal", 0.7, False), ("shannon", 1.0, True)])
def test_made_keys_plan_as_drawn_keys(kind, objective, alpha, revisit):
    """Same path, same score, and the generator in the same state afterwards, whether the keys
    were drawn or made: narrow regions (few candidates a step), regions with no cell by the
    base (the entry cell), an empty region, beam width 1, T = 1, maps of equal beliefs (every
    step decided by the keys) and random ones, both kernels (revisits and be_literal take
    the full-path one)."""
    rng = np.random.default_rng(3)
    checked = 0
    for case in range(24):
        rows, cols = int(rng.integers(2, 9)), int(rng.integers(2, 9))
        grid = Grid(rows, cols)
        base = int(rng.integers(0, rows * cols))
        belief = np.full(rows * cols, 0.5) if case % 3 == 0 else rng.uniform(0, 1, rows * cols)
        belief[base] = 0.0
        t = _tables_unchecked(belief, rng.uniform(0.3, 1.0, rows * cols), 0.05, objective, alpha, "per_step")
        region = rng.random((rows, cols)) < (0.3 if case % 2 else 0.9)
        if case % 8 == 5:
            region[:] = False
        allowed = allowed_cells(grid, region, base)
        T, W = int(rng.choice([1, 2, 5, 12])), int(rng.choice([1, 3, 64]))
        a, b = _gen(kind, case), _gen(kind, case)
        path_a, score_a = _search(False, a, grid, t, base, allowed, T, W, revisit)
        path_b, score_b = _search(True, b, grid, t, base, allowed, T, W, revisit)
        assert np.array_equal(path_a, path_b), case
        assert score_a == score_b
        assert _same(a.bit_generator.state, b.bit_generator.state)
        assert a.random() == b.random()
        checked += path_a.size > 0
    assert checked >= 12
