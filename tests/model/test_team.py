import math

import numpy as np
import pytest

from bapp.entropy import shannon
from bapp.model.team import relocate, relocation_score, safe_reachable, sector_entropy, sectors

BASES = [(0, 0), (0, 9), (9, 0), (9, 9), (5, 5), (2, 7), (4, 0)]


@pytest.mark.parametrize("base", BASES)
@pytest.mark.parametrize("n", range(1, 21))
def test_radial_sectors_partition_the_non_base_cells(base, n):
    labels = sectors((10, 10), base, n, offset=0.3)
    assert labels[base] == -1
    others = np.delete(labels.ravel(), base[0] * 10 + base[1])
    assert others.min() >= 0 and others.max() <= n - 1  # every cell in exactly one sector
    # each cell's angle lies inside its sector's equal-angle interval
    for r in range(10):
        for c in range(10):
            if (r, c) == base:
                continue
            ang = (math.atan2(-(r - base[0]), c - base[1]) - 0.3) % (2 * math.pi)
            k = labels[r, c]
            width = 2 * math.pi / n
            assert k * width - 1e-9 <= ang <= (k + 1) * width + 1e-9


def test_centre_base_gives_non_empty_balanced_quadrants():
    labels = sectors((21, 21), (10, 10), 4, offset=math.pi / 4)
    counts = np.bincount(labels[labels >= 0])
    assert counts.tolist() == [110, 110, 110, 110]


@pytest.mark.parametrize("n", [2, 3, 5, 7])
def test_entropy_balanced_sectors_hold_equal_entropy(n):
    rng = np.random.default_rng(n)
    belief = rng.random((20, 20))
    labels = sectors((20, 20), (10, 10), n, mode="entropy_balanced", belief=belief)
    assert labels[10, 10] == -1 and labels.max() == n - 1
    per = sector_entropy(belief, labels, n)
    h = shannon(belief)
    assert per.sum() == pytest.approx(h.sum() - h[10, 10])
    # equal shares up to one cell's entropy
    assert np.all(np.abs(per - per.mean()) <= np.log(2) + 1e-9)


def test_safe_reachability_goes_around_unsafe_cells():
    b = np.full((5, 5), 0.1)
    b[:, 2] = 0.9  # unsafe wall in column 2
    reach = safe_reachable(b, (2, 0), 0.3)
    assert reach[:, :2].all() and not reach[:, 2:].any()
    b[4, 2] = 0.2  # a gap at the bottom
    assert safe_reachable(b, (2, 0), 0.3)[0, 4]


def test_relocation_respects_safety_and_picks_the_known_best():
    b = np.full((15, 15), 0.05)  # safe, low entropy everywhere
    b[:, 9] = 0.9  # unsafe wall: cells beyond it are unreachable
    b[10:15, 10:15] = 0.5  # high entropy, but only behind the wall
    b[0:4, 0:4] = 0.5  # high entropy region the base can approach
    b[2, 2] = 0.5  # not safe (0.5 >= tau_safe)
    base = (6, 6)
    new = relocate(b, base, n=3, search_radius=3, explore_radius=4, tau_safe=0.3)
    assert b[new] < 0.3 and safe_reachable(b, base, 0.3)[new]
    assert max(abs(new[0] - base[0]), abs(new[1] - base[1])) <= 3
    # the answer is the candidate with the highest score among the admissible ones
    scores = {}
    for r in range(3, 10):
        for c in range(3, 10):
            if b[r, c] < 0.3 and safe_reachable(b, base, 0.3)[r, c]:
                scores[(r, c)] = relocation_score(b, (r, c), 3, 4)
    best = max(scores.values())
    assert scores[new] == best
    assert new[0] <= 5 and new[1] <= 5  # towards the reachable high-entropy corner


def test_relocation_stays_when_no_candidate_is_safe():
    b = np.full((7, 7), 0.5)
    assert relocate(b, (3, 3), 2, 3, 8, 0.3) == (3, 3)


def test_sectors_reject_bad_arguments():
    with pytest.raises(ValueError, match="n must"):
        sectors((5, 5), (2, 2), 0)
    with pytest.raises(ValueError, match="outside"):
        sectors((5, 5), (5, 2), 2)
    with pytest.raises(ValueError, match="partition"):
        sectors((5, 5), (2, 2), 2, mode="voronoi")


def test_relocation_scores_by_hand_an_empty_sector_counts_zero():
    # 1x4 map, candidate at the left end: 2 sectors split by angle; with offset 0 the sector
    # [0, pi) is empty (no cell above the row), the other holds the three cells to the right
    b = np.array([[0.0, 0.5, 0.2, 0.1]])
    from bapp.entropy import shannon

    labels = sectors(b.shape, (0, 0), 2, 0.0, "radial", b)
    right = [k for k in range(2) if (labels == k).any()]
    assert len(right) == 1  # one sector is empty
    mean_right = float(np.mean(shannon(b[0, 1:])))
    assert relocation_score(b, (0, 0), 2, 8.0, score="nonempty") == pytest.approx(mean_right)
    assert relocation_score(b, (0, 0), 2, 8.0, score="all_sectors") == pytest.approx(mean_right / 2)
    with pytest.raises(ValueError, match="team.relocation_score='edge': must be one of all_sectors, nonempty"):
        relocation_score(b, (0, 0), 2, 8.0, score="edge")


def test_all_sectors_keeps_the_base_off_the_edge_where_nonempty_drives_it_there():
    # uniform belief: every candidate has the same per-sector entropy, so nonempty cannot tell
    # an edge cell from an inner one (the first scanned wins, the corner), while all_sectors
    # penalises every candidate that leaves a sector with no cell within r_e
    b = np.full((9, 9), 0.2)
    b[4, 4] = 0.0
    edge = relocate(b, (1, 1), 8, 3, 3.0, 0.3, score="nonempty")
    inner = relocate(b, (1, 1), 8, 3, 3.0, 0.3, score="all_sectors")
    assert edge == (0, 0)
    assert relocation_score(b, edge, 8, 3.0, score="all_sectors") < relocation_score(b, edge, 8, 3.0, score="nonempty")
    assert relocation_score(b, inner, 8, 3.0, score="all_sectors") == relocation_score(b, inner, 8, 3.0, score="nonempty")
    assert min(inner) >= 1  # off the edge
