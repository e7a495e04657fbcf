import numpy as np
import pytest

from bapp.model.config import ConfigError, MissionConfig


def test_defaults_are_the_spec_defaults():
    c = MissionConfig().validate()
    assert (c.grid.rows, c.grid.cols, c.path_length, c.lethality) == (10, 10, 15, 0.9)
    assert (c.robots.explorer_malfunction, c.robots.hifi_malfunction, c.belief.prior) == (0.10, 0.01, 0.5)
    p = c.planner
    assert p.name == "sig" and p.beam_width == 64
    assert (p.alpha_min, p.alpha_max, p.epsilon, p.delta, p.alpha_floor) == (0.3, 1.5, 0.2, 0.1, 0.05)
    p = MissionConfig.from_dict({"planner": {"name": "tid"}}).planner
    assert p.alphas == [0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0] and p.beam_width == 64
    assert (p.tau, p.d_T, p.theta_early, p.eps_max, p.eps_min, p.kappa) == (3, 20, 0.01, 0.01, 0.002, 1e-4)
    t = c.team
    assert (t.hifi_pool, t.search_radius, t.explore_radius, t.tau_safe, t.relocate_every) == (20, 3, 8.0, 0.3, 5)
    assert c.base_cell == (5, 5) and c.robot_pool == 100


@pytest.mark.parametrize(
    "data, key",
    [
        ({"lethality": 1.5}, "lethality=1.5"),
        ({"lethality": "abc"}, "lethality='abc'"),
        ({"rounds": 0}, "rounds=0"),
        ({"path_length": 0}, "path_length=0"),
        ({"grid": {"rows": 1, "cols": 1}}, "grid.rows x grid.cols=1x1"),
        ({"planner": {"name": "astar"}}, "planner.name='astar'"),
        ({"planner": {"alpha_min": 2.0}}, "planner.alpha_min=2.0"),
        ({"planner": {"beam_width": 0}}, "planner.beam_width=0"),
        ({"planner": {"objective": "kl"}}, "planner.objective='kl'"),
        ({"planner": {"name": "tid", "alphas": []}}, "planner.alphas"),
        ({"planner": {"name": "tid", "alphas": [0.5, -1.0]}}, "planner.alphas[1]=-1.0"),
        ({"planner": {"name": "random", "beam_width": 64}}, "planner.beam_width=64: unknown key for planner random"),
        ({"planner": {"name": "sig", "alphas": [1.0]}}, "planner.alphas=[1.0]: unknown key for planner sig"),
        ({"planner": {"name": "sig", "epsilonn": 0.3}}, "planner.epsilonn=0.3: unknown key"),
        ({"world": {"density": 2}}, "world.density=2"),
        ({"world": {"hazard": "perlin"}}, "world.hazard='perlin'"),
        ({"world": {"lethality_low": 0.5}}, "world.lethality_low"),
        ({"robots": {"explorer_malfunction": 1.0}}, "robots.explorer_malfunction=1.0"),
        ({"belief": {"prior": 0.0}}, "belief.prior=0.0"),
        ({"team": {"explorers": 0}}, "team.explorers=0"),
        ({"team": {"partition": "voronoi"}}, "team.partition='voronoi'"),
        ({"grid": {"base": [10, 0]}}, "grid.base[0]=10"),
        ({"colour": "red"}, "colour: unknown key"),
        ({"grid": {"depth": 3}}, "grid.depth: unknown key"),
        ({"rounds": True}, "rounds=True"),
        ({"rounds": 10**18}, "rounds=1000000000000000000"),
        ({"path_length": 10**6}, "path_length=1000000"),
        ({"grid": {"rows": 10**6, "cols": 10**6}}, "grid.rows x grid.cols=1000000x1000000"),
    ],
)
def test_bad_values_name_key_value_and_allowed(data, key):
    with pytest.raises(ConfigError) as err:
        MissionConfig.from_dict(data)
    msg = str(err.value)
    assert msg.startswith(key)
    assert "must" in msg or "unknown key" in msg or "set both" in msg
    assert "\n" not in msg


def test_a_planner_hashes_only_the_keys_it_reads():
    assert MissionConfig.from_dict({"planner": {"name": "random"}}).to_dict()["planner"] == {"name": "random"}
    assert set(MissionConfig.from_dict({"planner": {"name": "std_itp"}}).to_dict()["planner"]) == {"name", "beam_width", "objective"}


def test_prior_density_is_the_worlds_density_for_bernoulli_worlds_only():
    from bapp.model.mission import initial_belief

    cfg = MissionConfig.from_dict({"belief": {"prior": "density"}, "world": {"density": 0.3}})
    b = initial_belief(cfg)
    base = cfg.base_cell
    assert cfg.prior == 0.3 and b[base] == 0.0
    assert np.all(np.delete(b.ravel(), base[0] * cfg.grid.cols + base[1]) == 0.3)
    with pytest.raises(ConfigError, match="belief.prior=density: needs world.hazard=bernoulli"):
        MissionConfig.from_dict({"belief": {"prior": "density"}, "world": {"hazard": "clusters"}})
    with pytest.raises(ConfigError, match=r"belief.prior=density: world.density=0.0 must be in \(0, 1\)"):
        MissionConfig.from_dict({"belief": {"prior": "density"}, "world": {"density": 0.0}})
    with pytest.raises(ConfigError, match=r"belief.prior='dens': must be a probability in \(0, 1\) or density"):
        MissionConfig.from_dict({"belief": {"prior": "dens"}})
