"""The closed-form fast path of the Shannon objective changes no real planning decision.

The beam search scores self-avoiding paths with the closed form of
``information._finish_sa``; switching it off makes the same kernel use the direct formula of
SPEC section 4. The two agree to ~1e-13 nats, but the direct formula loses relative precision
when P(return) is tiny (1e-10 relative at T = 15), so on exactly tied candidates the two can
pick different (equally good) paths. The test: the missions agree record for record up to
the first deployment where they differ, and there the two deployed paths are equally good
(same Shannon gain within the beam's tie tolerance).
"""

import math

import pytest

from bapp import search
from bapp.config import MissionConfig
from bapp.mission import simulate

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
