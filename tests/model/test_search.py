
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bapp.information import cell_tables, path_gain
from bapp.model.search import Grid, allowed_cells, beam_search, random_walk, start_cells


def all_self_avoiding(grid, allowed, base, T):
    """Every self-avoiding path of T cells starting next to the base (exhaustive DFS)."""
    nb = grid.neighbours
    out = []

    def grow(path):
        if len(path) == T:
            out.append(list(path))
            return
        for c in nb[path[-1]]:
            if c >= 0 and allowed[c] and c not in path:
                grow(path + [int(c)])

    for c in start_cells(grid, allowed, base):
        grow([int(c)])
    return out


def _small_problem(seed):
    """A 3x4 grid with the base at (1, 1), a random belief and per-cell lethality."""
    rng = np.random.default_rng(seed)
    grid = Grid(3, 4)
    base = grid.flat((1, 1))
    return rng, grid, base, rng.random((3, 4)), rng.uniform(0.5, 1.0, (3, 4)), allowed_cells(grid, None, base)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("objective, alpha", [("shannon", 1.0), ("be_prior", 0.5), ("be_literal", 2.0)])
@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
def test_wide_beam_finds_exhaustive_optimum(seed, objective, alpha, failure_model):
    """The beam's score is path_gain's for its path and, wide enough, the exhaustive optimum,
    under each failure model (the closed form and its running sums carry the per_path factor)."""
    rng, grid, base, belief, lam, allowed = _small_problem(seed)
    gamma = 0.1 if failure_model == "per_step" else 0.2
    T = 4
    paths = all_self_avoiding(grid, allowed, base, T)
    best = max(path_gain(belief, grid.rc(np.array(p)), lam, gamma, objective, alpha, failure_model=failure_model)
               for p in paths)
    tables = cell_tables(belief, lam, gamma, objective, alpha, failure_model=failure_model)
    cells, score = beam_search(grid, tables, base, allowed, T, beam_width=5000, rng=rng)
    assert len(cells) == T
    assert score == pytest.approx(best, abs=1e-12)
    assert path_gain(belief, grid.rc(cells), lam, gamma, objective, alpha,
                     failure_model=failure_model) == pytest.approx(score, abs=1e-12)


def _check_path(grid, cells, allowed, base, revisit=False):
    for c in cells:
        assert 0 <= c < grid.n_cells and allowed[c] and c != base
    if not revisit:
        assert len(set(cells.tolist())) == len(cells)
    nb = grid.neighbours
    for a, b in zip(cells[:-1], cells[1:]):
        assert b in nb[a]


@settings(max_examples=60, deadline=None)
@given(
    rows=st.integers(1, 6), cols=st.integers(2, 6), seed=st.integers(0, 10_000),
    T=st.integers(1, 12), width=st.integers(1, 16), revisit=st.booleans(),
)
def test_paths_respect_bounds_mask_self_avoidance_and_base(rows, cols, seed, T, width, revisit):
    rng = np.random.default_rng(seed)
    grid = Grid(rows, cols)
    base = int(rng.integers(grid.n_cells))
    region = rng.random((rows, cols)) < 0.7
    allowed = allowed_cells(grid, region, base)
    tables = cell_tables(rng.random((rows, cols)), 0.9, 0.1)
    cells, _ = beam_search(grid, tables, base, allowed, T, width, rng, allow_revisit=revisit)
    walk = random_walk(grid, base, allowed, T, rng, allow_revisit=revisit)
    for path in (cells, walk):
        assert len(path) <= T
        if allowed.any():
            assert len(path) >= 1
            first = path[0]
            assert first in start_cells(grid, allowed, base)
        _check_path(grid, path, allowed, base, revisit)


def test_region_without_feasible_T_returns_longest():
    grid = Grid(1, 5)
    base = 0
    allowed = allowed_cells(grid, None, base)
    tables = cell_tables(np.full((1, 5), 0.5), 0.9, 0.1)
    cells, _ = beam_search(grid, tables, base, allowed, 10, 8, np.random.default_rng(0))
    assert cells.tolist() == [1, 2, 3, 4]


def test_entry_cell_rule_for_detached_region():
    grid = Grid(5, 5)
    base = grid.flat((2, 2))
    region = np.zeros((5, 5), bool)
    region[0, 3:] = True  # no cell of the region touches the base
    region[4, 4] = True
    allowed = allowed_cells(grid, region, base)
    first = start_cells(grid, allowed, base)
    assert first.tolist() == [grid.flat((0, 3))]  # nearest to the base (distance sqrt(5))
    tables = cell_tables(np.full((5, 5), 0.5), 0.9, 0.1)
    cells, _ = beam_search(grid, tables, base, allowed, 3, 8, np.random.default_rng(0))
    assert cells[0] == grid.flat((0, 3)) and len(cells) == 2  # (0,3) -> (0,4), then stuck


def test_empty_region_gives_empty_path():
    grid = Grid(3, 3)
    allowed = allowed_cells(grid, np.zeros((3, 3), bool), 4)
    tables = cell_tables(np.full((3, 3), 0.5), 0.9, 0.1)
    cells, score = beam_search(grid, tables, 4, allowed, 3, 8, np.random.default_rng(0))
    assert cells.size == 0 and score == 0.0
    assert random_walk(grid, 4, allowed, 3, np.random.default_rng(0)).size == 0


def _chi2(counts):
    counts = np.asarray(counts, float)
    e = counts.sum() / len(counts)
    return float(((counts - e) ** 2 / e).sum())


def test_random_walk_uniform_over_feasible_moves():
    grid = Grid(3, 3)
    base = 4
    allowed = allowed_cells(grid, None, base)
    rng = np.random.default_rng(2024)
    firsts, seconds = [], []
    for _ in range(8000):
        w = random_walk(grid, base, allowed, 2, rng)
        firsts.append(w[0])
        if w[0] == 0:  # from the corner (0,0) the feasible moves are (0,1) and (1,0)
            seconds.append(w[1])
    c1 = np.bincount(firsts, minlength=9)
    assert c1[4] == 0
    assert _chi2(np.delete(c1, 4)) < 24.32  # chi-square, 7 dof, p = 0.001
    c2 = np.bincount(seconds, minlength=9)
    assert set(np.flatnonzero(c2)) == {1, 3}
    assert _chi2(c2[[1, 3]]) < 10.83  # 1 dof, p = 0.001


def test_beam_ties_broken_by_planner_rng():
    # uniform belief: every first move ties; different generators pick different paths,
    # the same generator seed picks the same one
    grid = Grid(7, 7)
    base = grid.flat((3, 3))
    allowed = allowed_cells(grid, None, base)
    tables = cell_tables(np.full((7, 7), 0.5), 0.9, 0.1)
    run = lambda s: tuple(beam_search(grid, tables, base, allowed, 5, 4, np.random.default_rng(s))[0])  # noqa: E731
    assert run(1) == run(1)
    assert len({run(s) for s in range(12)}) > 3


def test_beam_search_rejects_bad_arguments():
    grid = Grid(3, 3)
    allowed = allowed_cells(grid, None, 4)
    tables = cell_tables(np.full((3, 3), 0.5), 0.9, 0.1)
    with pytest.raises(ValueError, match="path_length"):
        beam_search(grid, tables, 4, allowed, 0, 8, np.random.default_rng(0))
    with pytest.raises(ValueError, match="beam_width"):
        beam_search(grid, tables, 4, allowed, 3, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="region"):
        allowed_cells(grid, np.ones((2, 2), bool), 4)


def test_a_trapped_random_walk_starts_again_until_it_has_T_steps():
    # a corridor (0,0)-(0,6) with a dead end (1,1) off its second cell: a walk that steps into
    # the dead end is trapped after 2 cells; a restart finds the full corridor
    grid = Grid(2, 7)
    region = np.zeros((2, 7), bool)
    region[0, :] = True
    region[1, 1] = True
    base = grid.flat((1, 0))
    allowed = allowed_cells(grid, region, base)
    lengths = [random_walk(grid, base, allowed, 6, np.random.default_rng(s)).size for s in range(300)]
    assert set(lengths) == {6}
    # one try only is the old walk: it is trapped in a sizeable share of the seeds
    one = [random_walk(grid, base, allowed, 6, np.random.default_rng(s), tries=1).size for s in range(300)]
    assert 30 < sum(n < 6 for n in one) < 270


def test_a_region_without_T_steps_gets_its_longest_walk():
    grid = Grid(1, 5)
    allowed = allowed_cells(grid, None, 0)
    assert random_walk(grid, 0, allowed, 10, np.random.default_rng(0)).tolist() == [1, 2, 3, 4]


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("objective, alpha", [("shannon", 1.0), ("be_prior", 0.5), ("be_literal", 2.0)])
@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
def test_beam_scores_with_revisits_are_path_gain(seed, objective, alpha, failure_model):
    """With revisits the beam scores by the direct formula; its score is path_gain's."""
    rng, grid, base, belief, lam, allowed = _small_problem(50 + seed)
    tables = cell_tables(belief, lam, 0.2, objective, alpha, failure_model=failure_model)
    cells, score = beam_search(grid, tables, base, allowed, 5, beam_width=200, rng=rng, allow_revisit=True)
    assert len(cells) == 5
    assert path_gain(belief, grid.rc(cells), lam, 0.2, objective, alpha,
                     failure_model=failure_model) == pytest.approx(score, abs=1e-12)
