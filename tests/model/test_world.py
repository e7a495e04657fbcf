import numpy as np
import pytest

from bapp.model.config import MissionConfig
from bapp.model.world import World, execute, generate, hazard_layout, lethality_map


def cfg_of(world=None, **kw):
    d = {"grid": {"rows": 30, "cols": 30}}
    if world:
        d["world"] = world
    d.update(kw)
    return MissionConfig.from_dict(d)


def test_bernoulli_density_and_safe_base():
    cfg = cfg_of({"density": 0.3})
    truths = [hazard_layout(cfg, np.random.default_rng(s)) for s in range(20)]
    assert all(not t[15, 15] for t in truths)
    frac = np.mean([t.mean() for t in truths])
    assert abs(frac - 0.3) < 0.02


def test_clusters_are_discs():
    cfg = cfg_of({"hazard": "clusters", "count": 1, "radius": 3.0})
    t = hazard_layout(cfg, np.random.default_rng(1))
    rr, cc = np.nonzero(t)
    r0, c0 = rr.mean(), cc.mean()
    assert np.all((rr - r0) ** 2 + (cc - c0) ** 2 <= (2 * 3.0) ** 2)
    assert t.sum() <= 29  # at most the 29 cells of a radius-3 disc


def test_file_map_is_taken_as_is_and_checked():
    cfg = cfg_of({"hazard": "file", "file": "map.csv"}, grid={"rows": 2, "cols": 3})
    m = np.array([[1, 0, 0], [0, 0, 1]])
    assert np.array_equal(hazard_layout(cfg, np.random.default_rng(0), m), m.astype(bool))
    with pytest.raises(ValueError, match="shape"):
        hazard_layout(cfg, np.random.default_rng(0), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="0 .*1"):
        hazard_layout(cfg, np.random.default_rng(0), np.full((2, 3), 0.5))
    with pytest.raises(ValueError, match="base"):
        hazard_layout(cfg, np.random.default_rng(0), np.ones((2, 3)))


def test_per_cell_lethality_range():
    cfg = cfg_of({"lethality_low": 0.6, "lethality_high": 0.8})
    lam = lethality_map(cfg, np.random.default_rng(0))
    assert lam.shape == (30, 30) and lam.min() >= 0.6 and lam.max() <= 0.8 and lam.std() > 0.03
    assert np.all(lethality_map(cfg_of(lethality=0.7), np.random.default_rng(0)) == 0.7)


def test_execution_failure_rates_match_the_model():
    # 3-cell path: one hazard (lambda 0.5), two safe cells (gamma 0.2): P(return) = 0.5 * 0.8^2 = 0.32
    truth = np.array([[False, True, False, False]])
    world = World(truth, np.full((1, 4), 0.5))
    rng = np.random.default_rng(0)
    n = 20000
    ret = sum(not execute(world, np.array([1, 2, 3]), 0.2, rng) for _ in range(n))
    assert abs(ret / n - 0.32) < 0.015
    assert not execute(world, np.array([2, 3]), 0.0, rng)  # safe cells, no malfunction: always back
    assert execute(World(truth, np.ones((1, 4))), np.array([1]), 0.0, rng)  # lethal hazard: always lost


def test_generate_is_deterministic_in_its_generator():
    cfg = cfg_of({"lethality_low": 0.5, "lethality_high": 1.0})
    a, b = generate(cfg, np.random.default_rng(3)), generate(cfg, np.random.default_rng(3))
    assert np.array_equal(a.truth, b.truth) and np.array_equal(a.lethality, b.lethality)


def test_per_path_execution_fails_at_the_rate_of_its_model():
    from bapp.model.world import World, execute

    truth = np.array([[1, 0, 1, 0]], dtype=bool)
    world = World(truth=truth, lethality=np.full((1, 4), 0.2))
    cells = np.array([0, 1, 2, 3, 1])  # two hazard steps, three safe ones
    rng = np.random.default_rng(5)
    n = 40_000
    for model, expected in (("per_step", 1 - 0.8**2 * 0.9**3), ("per_path", 1 - 0.8**2 * 0.9)):
        rate = np.mean([execute(world, cells, 0.1, rng, failure_model=model) for _ in range(n)])
        assert abs(rate - expected) < 4 * np.sqrt(expected * (1 - expected) / n), (model, rate, expected)


@pytest.mark.parametrize("failure_model", ["per_step", "per_path"])
def test_a_round_executed_at_once_is_each_robot_executed_in_turn(failure_model):
    from bapp.model.world import World, execute, execute_round

    rng = np.random.default_rng(8)
    truth = rng.random((9, 9)) < 0.4
    world = World(truth=truth, lethality=rng.choice([0.0, 0.5, 0.9, 1.0], size=(9, 9)))
    for _ in range(60):
        R = int(rng.integers(1, 12))
        paths = [rng.integers(0, 81, size=int(rng.integers(0, 20))) for _ in range(R)]
        gammas = rng.choice([0.0, 0.05, 0.5, 0.99], size=R).tolist()
        seed = int(rng.integers(2**32))
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        want = [execute(world, c, g, a, failure_model=failure_model) for c, g in zip(paths, gammas)]
        assert execute_round(world, paths, gammas, b, failure_model=failure_model) == want
        assert a.random() == b.random()  # the stream ends where the robot-by-robot run leaves it
    assert execute_round(world, [], [], np.random.default_rng(0)) == []
