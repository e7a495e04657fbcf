"""The closed-form fast path of the Shannon objective changes no real planning decision.

The beam search scores self-avoiding paths with the closed form of
``information._finish_sa``; switching it off makes the same kernel use the direct formula of
docs/model.md §4. The two agree to ~1e-13 nats, but the direct formula loses relative precision
when P(return) is tiny (1e-10 relative at T = 15), so on exactly tied candidates the two can
pick different (equally good) paths. The test: the missions agree record for record up to
the first deployment where they differ, and there the two deployed paths are equally good
(same Shannon gain within the beam's tie tolerance).
"""


import pytest

from bapp.model import search
from bapp.model.config import MissionConfig
from bapp.model.mission import simulate

CASES = [
    ({"planner": {"name": "std_itp"}, "lethality": 0.9, "rounds": 25}, 0),
    ({"planner": {"name": "sig"}, "lethality": 0.7, "rounds": 25}, 1),
    ({"planner": {"name": "tid"}, "lethality": 0.9, "rounds": 25}, 2),
    ({"planner": {"name": "tid"}, "grid": {"rows": 14, "cols": 14}, "team": {"explorers": 3},
      "rounds": 4, "path_length": 25}, 0),
]


def _first_divergence(fast, slow):
    for i, (a, b) in enumerate(zip(fast, slow)):
        if a["path_cells"] != b["path_cells"] or a["failed"] != b["failed"] or a["kind"] != b["kind"]:
            return i
    return None


@pytest.mark.parametrize("data, trial", CASES)
def test_closed_form_changes_no_decision_but_ties(data, trial):
    cfg = MissionConfig.from_dict(data)
    fast = simulate(cfg, 0, trial)
    search.CLOSED_FORM[0] = False
    try:
        slow = simulate(cfg, 0, trial)
    finally:
        search.CLOSED_FORM[0] = True
    i = _first_divergence(fast, slow)
    upto = len(fast) if i is None else i
    assert upto >= cfg.team.explorers  # at least the whole first round agrees
    for a, b in zip(fast[:upto], slow[:upto]):
        assert abs(a["gain"] - b["gain"]) <= 1e-12 and abs(a["entropy"] - b["entropy"]) <= 1e-12
    if i is not None:
        a, b = fast[i], slow[i]
        assert abs(a["gain"] - b["gain"]) <= search.TIE_REL * max(abs(a["gain"]), abs(b["gain"])) + 1e-15


def test_score_flat_is_the_per_path_kernel_bit_for_bit():
    """score_flat sends self-avoiding Shannon-form paths straight to the closed form and the
    rest to the general kernel; every score must be exactly what the general kernel gives
    (revisits, empty paths, lethality 1, beliefs 0 and 1, all three objectives, both failure models)."""
    import numpy as np

    from bapp.information import _score_path, _tables_unchecked, score_flat

    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(20):
        n = int(rng.integers(4, 40))
        belief = rng.uniform(0, 1, n)
        belief[rng.random(n) < 0.1] = 0.0
        belief[rng.random(n) < 0.05] = 1.0
        lam = rng.uniform(0, 1, n)
        lam[rng.random(n) < 0.1] = 1.0
        gamma = float(rng.choice([0.0, 0.1, 0.5]))
        L = int(rng.integers(1, 16))
        paths = np.stack([rng.permutation(n)[:L] if rng.random() < 0.5 else rng.integers(0, n, L)
                          for _ in range(200)]) if L <= n else rng.integers(0, n, (200, L))
        lengths = rng.integers(0, L + 1, 200)
        for objective, alpha, fm in (("shannon", 1.0, "per_step"), ("be_prior", 0.4, "per_step"),
                                     ("be_literal", 2.0, "per_step"), ("shannon", 1.0, "per_path"),
                                     ("be_prior", 0.4, "per_path"), ("be_literal", 2.0, "per_path")):
            t = _tables_unchecked(belief, lam, gamma, objective, alpha, fm)
            got = score_flat(t, paths, lengths)
            stamp, count = np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.int64)
            distinct = np.empty(L, dtype=np.int64)
            want = [_score_path(paths[i], lengths[i], t.p, t.log1m_lam, t.log1m_gamma, t.log_path, t.log_s1, t.ent_p,
                                t.ent_p0, t.r, t.q, t.cterm, t.ent_code, t.alpha, t.beta, stamp, count, distinct, i)
                    for i in range(len(paths))]
            assert np.array_equal(got, np.array(want)), objective
            checked += len(paths)
    assert checked == 20 * 6 * 200
