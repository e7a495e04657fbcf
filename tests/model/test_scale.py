"""Large maps: the round's window of the map and the threaded round plan the same missions
as the whole map on one thread, and the per-round helpers agree with their per-robot forms."""

import numpy as np
import pytest

from bapp import belief as _belief
from bapp.run import runner
from bapp.model import team
from bapp.model.config import MissionConfig
from bapp.entropy import shannon
from bapp.model.mission import simulate
from bapp.model.search import Grid, _neighbour_table


def _whole_map_frame(grid, labels, base, regions, T):
    return team.RoundFrame(grid, int(base[0]) * grid.cols + int(base[1]), labels, (0, grid.rows, 0, grid.cols), True)


def _key(records):
    return [(r["path_cells"], r["failed"], r["entropy"], r["gain"], r["alpha"], r["base_row"], r["base_col"])
            for r in records]


LARGE = [
    {"planner": {"name": "tid"}, "grid": {"rows": 60, "cols": 60}, "team": {"explorers": 30}, "rounds": 3},
    {"planner": {"name": "std_itp"}, "grid": {"rows": 45, "cols": 70, "base": [3, 60]}, "team": {"explorers": 7},
     "rounds": 3, "path_length": 9},
    {"planner": {"name": "sig"}, "grid": {"rows": 50, "cols": 50}, "team": {"explorers": 12, "relocate": True,
     "relocate_every": 1}, "rounds": 4, "path_length": 6},
    {"planner": {"name": "random"}, "grid": {"rows": 40, "cols": 40}, "team": {"explorers": 5}, "rounds": 3},
    {"planner": {"name": "tid", "objective": "be_literal"}, "grid": {"rows": 40, "cols": 40, "allow_revisit": True},
     "team": {"explorers": 4}, "rounds": 2, "path_length": 5},
    # entropy-balanced sectors, and hifi robots from round 4 on (the map's entropy barely moves)
    {"planner": {"name": "tid"}, "grid": {"rows": 50, "cols": 50, "allow_stay": True},
     "team": {"explorers": 8, "partition": "entropy_balanced"}, "rounds": 6, "path_length": 8},
]


@pytest.mark.parametrize("data", LARGE)
def test_window_plans_what_the_whole_map_plans(data, monkeypatch):
    cfg = MissionConfig.from_dict(data)
    frames = []
    real = team.round_frame
    monkeypatch.setattr(team, "round_frame", lambda *a: frames.append(real(*a)) or frames[-1])
    windowed = simulate(cfg, 0, 1)
    assert not any(f.whole for f in frames)  # the test exercises real windows
    if cfg.team.partition == "entropy_balanced":
        assert any(r["kind"] == "hifi" for r in windowed)
    monkeypatch.setattr(team, "round_frame", _whole_map_frame)
    assert _key(windowed) == _key(simulate(cfg, 0, 1))


@pytest.mark.parametrize("data", LARGE[:4] + LARGE[5:])
def test_two_threads_plan_what_one_thread_plans(data):
    cfg = MissionConfig.from_dict(data)
    assert _key(simulate(cfg, 3, 0, threads=1)) == _key(simulate(cfg, 3, 0, threads=2))


def test_threads_are_used_for_beam_planners(monkeypatch):
    """The threaded paths really run (no silent fallback to the sequential plans): the sweep
    planners' batch (bapp.model.planners) and the per-robot clones (bapp.model.team) for the rest."""
    import threading

    from bapp import _split

    parts, real_parts = [], _split.run_parts

    def counted(fn, n):
        def part(j):
            parts.append((n, j, threading.get_ident()))
            fn(j)
        real_parts(part, n)

    monkeypatch.setattr(_split, "run_parts", counted)
    for planner in ("tid", "std_itp"):  # the batch's tables and beam kernel; the per-robot clones
        parts.clear()
        simulate(MissionConfig.from_dict({**LARGE[0], "planner": {"name": planner}}), 0, 0, threads=2)
        assert parts and all(n == 2 for n, _, _ in parts), planner
        assert {j for _, j, _ in parts} == {0, 1} and len({t for _, _, t in parts}) >= 2, planner  # two threads


def test_window_is_small_on_a_large_map():
    grid = Grid(1000, 1000)
    labels = team.sectors((1000, 1000), (500, 500), 500)
    frame = team.round_frame(grid, labels, (500, 500), range(500), 15)
    assert frame.grid.n_cells < 300 * 300
    # every region's cells near the base are in the window, and map back to themselves
    for k in (0, 123, 499):
        local = np.flatnonzero(frame.allowed(k))
        assert np.all(labels.ravel()[frame.to_map(local)] == k)


def test_neighbour_table_matches_the_move_loop():
    for rows, cols, stay in ((1, 1, False), (1, 5, True), (4, 3, False), (7, 7, True)):
        moves = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if stay or (dr, dc) != (0, 0)]
        want = np.full((rows * cols, len(moves)), -1)
        for r in range(rows):
            for c in range(cols):
                ok = [(r + dr) * cols + c + dc for dr, dc in moves if 0 <= r + dr < rows and 0 <= c + dc < cols]
                want[r * cols + c, :len(ok)] = ok
        np.testing.assert_array_equal(_neighbour_table(rows, cols, stay), want)


def test_apply_outcomes_is_update_after_update():
    rng = np.random.default_rng(4)
    b = rng.random((12, 12))
    lam = rng.random((12, 12))
    paths = [rng.choice(144, size=6, replace=False) for _ in range(5)] + [np.empty(0, dtype=np.int64),
                                                                         np.array([3, 4, 3, 5])]
    failed = [bool(x) for x in rng.integers(0, 2, size=len(paths))]
    gammas = [0.05] * len(paths)
    want = b
    for p, f, g in zip(paths, failed, gammas):
        if p.size:
            want = _belief.update(want, np.stack([p // 12, p % 12], 1), f, lam, g)
    got = team.apply_outcomes(b, paths, failed, lam, gammas)
    if np._core._multiarray_umath.__cpu_features__.get("AVX512F", False):
        # numpy's vectorised float64 log/exp there are not the C library's, which the compiled
        # round calls (tests/model/test_compiled_routes.py)
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-300)
    else:
        np.testing.assert_array_equal(got, want)
    assert not np.shares_memory(got, b)


@pytest.mark.parametrize("score", ["all_sectors", "nonempty"])
@pytest.mark.parametrize("mode, n", [("radial", 1), ("radial", 5), ("radial", 40), ("none", 3)])
def test_relocation_score_near_the_candidate_is_the_full_map_score(mode, n, score):
    rng = np.random.default_rng(n)
    b = rng.random((30, 40))
    h = np.asarray(shannon(b), dtype=np.float64)
    for cand in ((0, 0), (15, 20), (29, 39), (3, 35)):
        assert team._relocation_score_near(h, cand, n, 8.0, 0.4, mode, score) == team.relocation_score(
            b, cand, n, 8.0, 0.4, mode, score)


def test_plan_threads_default_and_oversubscription():
    assert runner.plan_threads(None, workers=4, cpus=4) == 1
    assert runner.plan_threads(None, workers=1, cpus=4) == 1
    assert runner.plan_threads(2, workers=2, cpus=4) == 2
    with pytest.raises(ValueError, match="exceed"):
        runner.plan_threads(3, workers=2, cpus=4)


@pytest.mark.parametrize("mode", ["radial", "none", "entropy_balanced"])
def test_round_sectors_are_the_sectors_and_read_only(mode):
    rng = np.random.default_rng(0)
    b = rng.random((15, 17))
    for base in ((7, 8), (0, 3), (7, 8)):
        got = team.round_sectors((15, 17), base, 6, 0.3, mode, b)
        np.testing.assert_array_equal(got, team.sectors((15, 17), base, 6, 0.3, mode, b))
        with pytest.raises(ValueError):
            got[0, 0] = 2


def test_a_miscounted_round_falls_back_to_the_sequential_plans(monkeypatch):
    cfg = MissionConfig.from_dict(LARGE[0])
    want = _key(simulate(cfg, 5, 0, threads=1))
    real = team._draws
    monkeypatch.setattr(team, "_draws", lambda planner, req: real(planner, req) + 1)
    assert _key(simulate(cfg, 5, 0, threads=2)) == want
