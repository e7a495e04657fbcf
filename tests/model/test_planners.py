import math

import numpy as np
import pytest

from bapp.model.config import ConfigError, RandomConfig
from bapp.model.registry import make_config, planner_spec
from bapp.model.planners import (PlanRequest, make_planner, shannon_gain, sig_alpha_hat, sig_alphas, tid_trigger)
from bapp.model.search import Grid, allowed_cells


def _request(seed=0, lost=0, total=100, gamma=0.1):
    rng = np.random.default_rng(seed)
    grid = Grid(8, 8)
    base = grid.flat((4, 4))
    belief = rng.random(64)
    belief[base] = 0.0
    return PlanRequest(grid, belief, np.full(64, 0.9), gamma, allowed_cells(grid, None, base), base, 10, lost, total)


def test_sig_alpha_schedule_follows_losses():
    cfg = make_config("sig")
    assert sig_alpha_hat(0, 100, cfg) == pytest.approx(0.3)
    assert sig_alpha_hat(50, 100, cfg) == pytest.approx(0.9)
    assert sig_alpha_hat(100, 100, cfg) == pytest.approx(1.5)
    assert sig_alphas(0, 100, cfg) == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])
    assert sig_alphas(25, 100, cfg) == pytest.approx([0.4, 0.5, 0.6, 0.7, 0.8])
    assert sig_alphas(100, 100, cfg) == pytest.approx([1.3, 1.4, 1.5, 1.6, 1.7])


def test_sig_sweep_is_floored_without_repeats():
    cfg = make_config("sig", alpha_min=0.1, alpha_floor=0.05)
    assert sig_alphas(0, 10, cfg) == pytest.approx([0.05, 0.1, 0.2, 0.3])


def test_sig_fixed_schedule_ignores_losses():
    cfg = make_config("sig", alpha_schedule="fixed")
    assert sig_alphas(90, 100, cfg) == sig_alphas(0, 100, cfg)


def test_tid_trigger_on_scripted_entropy():
    cfg = make_config("tid")  # tau=3, d_T=20, theta_early=0.01, eps 0.01..0.002, kappa 1e-4
    flat = [1.0] * 40
    assert not tid_trigger(3, flat, cfg)  # d - 1 < tau: no history yet
    assert tid_trigger(4, flat, cfg)  # no progress over 3 deployments
    falling = [1.0 - 0.01 * k for k in range(40)]  # 0.03 drop per window
    assert not tid_trigger(4, falling, cfg)
    slow = [1.0 - 0.003 * k for k in range(40)]  # 0.009 per window: < theta_early
    assert tid_trigger(10, slow, cfg)
    # late phase, d = 30: threshold max(0.002, 0.01 - 0.003) = 0.007 > 0.009? no -> no trigger
    assert not tid_trigger(30, slow, cfg)
    slower = [1.0 - 0.002 * k for k in range(40)]  # 0.006 per window
    assert tid_trigger(30, slower, cfg)
    # far late, threshold floors at eps_min = 0.002
    long = [1.0 - 0.001 * k for k in range(200)]  # 0.003 per window
    assert not tid_trigger(150, long, cfg)
    assert tid_trigger(150, [1.0 - 0.0005 * k for k in range(200)], cfg)


def test_tid_trigger_switch():
    plan = make_planner(make_config("tid", trigger=False), np.random.default_rng(0))
    assert not plan.wants_hifi(10, [1.0] * 20)
    assert make_planner(make_config("tid"), np.random.default_rng(0)).wants_hifi(10, [1.0] * 20)


def test_sig_with_single_alpha_one_is_std_itp():
    req = _request(1)
    cfg = make_config("sig", alpha_min=1.0, alpha_max=1.0, epsilon=0.0)
    a = make_planner(cfg, np.random.default_rng(9)).plan(req)
    b = make_planner(make_config("std_itp"), np.random.default_rng(9)).plan(req)
    assert a.cells.tolist() == b.cells.tolist() and a.alpha == 1.0


@pytest.mark.parametrize("name", ["sig", "tid"])
def test_sweep_deploys_the_best_candidate_by_shannon(name):
    req = _request(2, lost=30)
    cfg = make_config(name)
    plan = make_planner(cfg, np.random.default_rng(4)).plan(req)
    assert plan.gain == pytest.approx(shannon_gain(req, plan.cells), abs=1e-14)
    alphas = sig_alphas(30, 100, cfg) if name == "sig" else cfg.alphas
    assert min(abs(plan.alpha - a) for a in alphas) < 1e-12 and plan.candidates == len(alphas)
    # re-plan each alpha with the same random stream: the deployed gain is the maximum
    from bapp.information import _tables_unchecked
    from bapp.model.search import beam_search
    rng = np.random.default_rng(4)
    gains = []
    for a in alphas:
        t = _tables_unchecked(req.belief, req.lethality, req.malfunction, "be_prior" if a != 1.0 else "shannon", a)
        cells, _ = beam_search(req.grid, t, req.base, req.allowed, req.path_length, cfg.beam_width, rng)
        gains.append(shannon_gain(req, cells))
    assert plan.gain == pytest.approx(max(gains), abs=1e-14)


@pytest.mark.parametrize("name", ["random", "std_itp", "sig", "tid"])
def test_planners_return_full_paths_and_are_seeded(name):
    req = _request(3)
    p1 = make_planner(make_config(name), np.random.default_rng(5)).plan(req)
    p2 = make_planner(make_config(name), np.random.default_rng(5)).plan(req)
    assert len(p1.cells) == req.path_length
    assert p1.cells.tolist() == p2.cells.tolist()
    assert (name == "random") == math.isnan(p1.alpha)


def test_unknown_planner_and_bad_rng():
    with pytest.raises(ValueError, match="planner.name"):
        make_planner(make_config("astar"), np.random.default_rng(0))
    with pytest.raises(ValueError, match="Generator"):
        make_planner(make_config("sig"), 42)


def test_a_planner_gets_only_its_own_config_class():
    with pytest.raises(ConfigError, match="configured by SigConfig"):
        make_planner(RandomConfig(name="sig"), np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"planner.beam_width=8: unknown key for planner random; allowed: name"):
        make_config("random", beam_width=8)
    assert planner_spec("tid").keys[:4] == ["name", "beam_width", "objective", "selection"]


def _shannon_candidate_gain(req, cfg, rng):
    from bapp.information import _tables_unchecked
    from bapp.model.search import beam_search

    t = _tables_unchecked(req.belief, req.lethality, req.malfunction, "shannon", 1.0)
    cells, _ = beam_search(req.grid, t, req.base, req.allowed, req.path_length, cfg.beam_width, rng)
    return shannon_gain(req, cells)


@pytest.mark.parametrize("seed", range(6))
def test_tid_alpha_decisive_compares_the_deployed_score_with_alpha_one(seed):
    from bapp.model.search import TIE_REL

    req = _request(seed, lost=10)
    cfg = make_config("tid")
    plan = make_planner(cfg, np.random.default_rng(seed)).plan(req)
    # the alpha = 1 candidate is the sweep's 4th: replay the stream up to it
    rng = np.random.default_rng(seed)
    from bapp.information import _tables_unchecked
    from bapp.model.search import beam_search
    for a in cfg.alphas:
        t = _tables_unchecked(req.belief, req.lethality, req.malfunction, "be_prior" if a != 1.0 else "shannon", a)
        cells, _ = beam_search(req.grid, t, req.base, req.allowed, req.path_length, cfg.beam_width, rng)
        if a == 1.0:
            g1 = shannon_gain(req, cells)
            break
    expected = plan.gain - g1 > TIE_REL * max(abs(plan.gain), abs(g1))
    assert plan.alpha_decisive is expected
    if plan.alpha == 1.0:
        assert plan.alpha_decisive is False


def test_sig_alpha_decisive_uses_its_own_generator():
    from bapp.model.planners import _reference_rng
    from bapp.model.search import TIE_REL

    req = _request(5, lost=0)  # sweep 0.1..0.5: alpha = 1 is not in it
    cfg = make_config("sig")
    rng = np.random.default_rng(7)
    ref = _reference_rng(rng)
    planner = make_planner(cfg, rng)
    plan = planner.plan(req)
    # the planner's stream advanced exactly as by the sweep alone
    plain = np.random.default_rng(7)
    for a in sig_alphas(0, 100, cfg):
        from bapp.information import _tables_unchecked
        from bapp.model.search import beam_search
        t = _tables_unchecked(req.belief, req.lethality, req.malfunction, "be_prior", a)
        beam_search(req.grid, t, req.base, req.allowed, req.path_length, cfg.beam_width, plain)
    assert rng.bit_generator.state == plain.bit_generator.state
    g1 = _shannon_candidate_gain(req, cfg, ref)
    assert plan.alpha_decisive is (plan.gain - g1 > TIE_REL * max(abs(plan.gain), abs(g1)))


def test_alpha_decisive_is_none_without_a_sweep():
    req = _request(1)
    for name in ("random", "std_itp"):
        assert make_planner(make_config(name), np.random.default_rng(0)).plan(req).alpha_decisive is None
