"""The compiled end-of-run summaries of a Gibbs run are numpy's, bit for bit.

bapp.joint._final_summaries replaces three numpy expressions (the mean over every draw,
_batch_stderr and split_rhat) at the end of every sampled component's run; their values land in
the rows (the marginals, joint_stderr, joint_rhat), so not one bit may move.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bapp.joint import _batch_stderr, _final_summaries, split_rhat


def _numpy(draws, batches):
    C, n, k = draws.shape
    return draws.reshape(-1, k).mean(axis=0), _batch_stderr(draws, batches), split_rhat(draws)


def _draws(rng, C, n, k, kind):
    x = rng.uniform(0, 1, (C, n, k))
    if kind == 1:  # near-certain cells: tiny variances, the shift-free sums' hard case
        x = 10.0 ** rng.uniform(-18, -1, (C, n, k))
    elif kind == 2:  # constant columns (R-hat 1), a column constant within halves (R-hat inf)
        x[:, :, 0] = 0.25
        x[:, : n // 2, 1] = 0.1
        x[:, n // 2:, 1] = 0.9
        x[0, :, 2] = 0.0
    elif kind == 3:  # chains stuck apart
        x += np.arange(C)[:, None, None] * 0.3
    return x


@pytest.mark.parametrize("kind", [0, 1, 2, 3])
def test_the_compiled_summaries_are_numpys(kind):
    rng = np.random.default_rng(40 + kind)
    for it in range(60):
        C = int(rng.integers(1, 6))
        k = int(rng.integers(2, 140))
        n = int(rng.integers(4, 700))
        batches = int(rng.integers(2, max(3, min(n, 12))))
        rows = n + int(rng.integers(0, 50))  # a view of a larger buffer, as _run_gibbs passes
        buf = np.empty((C, rows, k))
        buf[:, :n] = _draws(rng, C, n, k, kind if k > 2 else 0)
        draws = buf[:, :n]
        with np.errstate(divide="ignore", invalid="ignore"):
            want = _numpy(draws, batches)
        got = _final_summaries(draws, batches)
        for g, w, name in zip(got, want, ("mean", "stderr", "rhat")):
            assert np.array_equal(g, w, equal_nan=True), (name, C, n, k, batches, np.abs(g - w).max())


def test_one_column_goes_to_numpy():
    # with k = 1 numpy sums along the contiguous axis (pairwise): the compiled loop is not used
    rng = np.random.default_rng(3)
    draws = rng.uniform(0, 1, (4, 1000, 1))
    for g, w in zip(_final_summaries(draws, 5), _numpy(draws, 5)):
        assert np.array_equal(g, w)


def test_a_sampled_trial_reports_numpys_summaries(monkeypatch):
    # a whole joint belief: its marginals, stderr and rhat are the same with the numpy route
    from bapp.joint import posterior

    rng = np.random.default_rng(11)
    prior = np.full((6, 6), 0.3)
    outcomes = []
    for _ in range(12):
        start = rng.integers(0, 6, 2)
        cells = [start]
        for _ in range(7):
            step = cells[-1] + rng.choice([[0, 1], [1, 0], [0, -1], [-1, 0]])
            cells.append(np.clip(step, 0, 5))
        outcomes.append((np.unique(np.array(cells), axis=0), bool(rng.random() < 0.6)))

    def run():
        jb = JointBelief(prior, exact_max=4, max_samples=4000)
        for cells, failed in outcomes:
            jb.observe(cells, failed, 0.8, 0.05)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # short chains: a ConvergenceWarning is expected
            out = jb.marginals(np.random.default_rng(5))
        assert not jb.is_exact  # something was sampled
        return out, jb.stderr.copy(), jb.rhat.copy()

    from bapp.joint import JointBelief

    fast = run()
    monkeypatch.setattr(posterior, "_final_summaries", lambda d, b: _numpy(d, b))
    slow = run()
    for a, b in zip(fast, slow):
        assert np.array_equal(a, b)
