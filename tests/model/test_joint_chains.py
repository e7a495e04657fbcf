"""The joint belief's Gibbs chains: split R-hat, the convergence flag and warning, the belief.*
keys of the sampler, and what a return does to the factor graph (issue 21 item 7, issue 22 item 2).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from bapp.cli import main
from bapp.model.config import ConfigError
from bapp.joint import RHAT_MAX, ConvergenceWarning, JointBelief, split_rhat
from bapp.model.mission import simulate
from bapp.run.runner import config_hash
from configs import mission_config


def failure_chain(k, **kwargs):
    """Issue 21.7's multimodal posterior: lambda = 1, gamma = 0, prior 0.05, and a failure on every
    pair of adjacent cells of a row of k, so at least one cell of each pair is a hazard."""
    jb = JointBelief(np.full((1, k), 0.05), **kwargs)
    for i in range(k - 1):
        jb.observe(np.array([[0, i], [0, i + 1]]), True, 1.0, 0.0)
    return jb


# ----------------------------------------------------------------------------- split R-hat
def test_split_rhat_by_hand():
    # two chains of 4 draws -> four halves of 2: means 0.5, 2.5, 1, 1; variances 0.5, 0.5, 0, 2
    draws = np.array([[0.0, 1.0, 2.0, 3.0], [1.0, 1.0, 0.0, 2.0]])[:, :, None]
    m, W = 2, (0.5 + 0.5 + 0.0 + 2.0) / 4
    B = m * np.var([0.5, 2.5, 1.0, 1.0], ddof=1)
    assert split_rhat(draws)[0] == pytest.approx(np.sqrt(((m - 1) / m * W + B / m) / W), rel=1e-12)


def test_split_rhat_sees_chains_apart_and_passes_chains_together():
    rng = np.random.default_rng(0)
    mixed = rng.random((4, 2000, 3))
    assert split_rhat(mixed).max() < RHAT_MAX
    apart = mixed + np.array([0.0, 0.0, 0.0, 0.2])[:, None, None]  # one chain in another mode
    assert split_rhat(apart).min() > 1.02
    drifting = mixed + np.linspace(0, 0.5, 2000)[None, :, None]  # each chain's halves disagree
    assert split_rhat(drifting).min() > 1.02
    const = np.full((4, 100, 2), 0.3)
    assert np.all(split_rhat(const) == 1.0)


# ----------------------------------------------------------------------------- the issue's case
def test_multimodal_posterior_is_flagged_not_converged():
    k = 22
    ref = failure_chain(k, exact_max=k).marginals()  # enumeration: 2^22 layouts
    jb = failure_chain(k, exact_max=0)
    with pytest.warns(ConvergenceWarning, match=r"belief.max_samples=20000 .*R-hat"):
        got = jb.marginals(np.random.default_rng(0))
    assert not jb.is_exact and not jb.converged
    assert jb.rhat.max() > RHAT_MAX or jb.stderr.max() > jb.tolerance
    # the standard error is honest about the error the chains make (it was 16-33 % too small)
    err = np.abs(got - ref).ravel()
    se = jb.stderr.ravel()
    assert np.all(err <= 4 * se)
    # one warning per belief: the next unconverged posterior does not repeat it
    jb.observe(np.array([[0, 0]]), False, 0.5, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        jb.marginals(np.random.default_rng(1))
    assert not jb.converged


def test_an_easy_posterior_converges_within_tolerance():
    rng = np.random.default_rng(3)
    prior = rng.uniform(0.2, 0.8, (1, 12))
    exact, jb = JointBelief(prior), JointBelief(prior, exact_max=0)
    for j in range(0, 10, 2):
        for b in (exact, jb):
            b.observe(np.array([[0, c] for c in range(j, j + 4)]), True, 0.6, 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        got = jb.marginals(np.random.default_rng(0))
    assert jb.converged and jb.rhat.max() <= RHAT_MAX and jb.stderr.max() <= jb.tolerance
    assert np.abs(got - exact.marginals()).max() <= 4 * jb.tolerance


def test_returns_link_no_cells_and_are_exact():
    """A return's likelihood is a product over its cells, so returns alone leave every cell
    independent: exact marginals (the mean-field update's), whatever exact_max."""
    prior = np.full((3, 3), 0.4)
    jb = JointBelief(prior, exact_max=0)
    mf = prior.copy()
    from bapp.belief import update
    for cells in ([[0, 0], [0, 1], [1, 1]], [[1, 1], [1, 2], [2, 2], [1, 1]], [[0, 0], [1, 0]]):
        jb.observe(np.array(cells), False, 0.7, 0.05)
        mf = update(mf, np.array(cells), False, 0.7, 0.05)
    got = jb.marginals(np.random.default_rng(0))
    assert jb.is_exact and jb.converged and np.all(jb.stderr == 0) and np.all(jb.rhat == 1)
    np.testing.assert_allclose(got, mf, rtol=1e-13, atol=0)
    x = jb.sample(40000, np.random.default_rng(1)).reshape(40000, -1)
    np.testing.assert_allclose(x.mean(axis=0), got.ravel(), atol=0.01)


def test_an_unchanged_component_keeps_its_result():
    """Its posterior is the same, so the previous call's numbers stand and no chain runs."""
    jb = JointBelief(np.full((1, 26), 0.05), exact_max=0, max_samples=2000)
    for i in range(23):
        jb.observe(np.array([[0, i], [0, i + 1]]), True, 1.0, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        first = jb.marginals(np.random.default_rng(0))
        jb.observe(np.array([[0, 25]]), False, 0.5, 0.0)  # a return off the component
        rng = np.random.default_rng(5)
        state = rng.bit_generator.state
        second = jb.marginals(rng)
    assert rng.bit_generator.state == state  # nothing was sampled
    np.testing.assert_array_equal(second[0, :24], first[0, :24])
    assert second[0, 25] < first[0, 25]  # the returned cell learnt, exactly (an independent cell)
    assert second[0, 25] == pytest.approx(0.05 * 0.5 / (0.05 * 0.5 + 0.95))


@pytest.mark.parametrize("kwargs, match", [
    ({"chains": 0}, "chains=0"),
    ({"samples": 12, "chains": 4}, "samples=12"),
    ({"max_samples": 400}, "max_samples=400"),
    ({"tolerance": -1.0}, "tolerance=-1.0"),
])
def test_sampler_arguments_are_checked(kwargs, match):
    with pytest.raises(ValueError, match=match):
        JointBelief(np.full((2, 2), 0.5), **kwargs)


# ----------------------------------------------------------------------------- belief.* keys
@pytest.mark.parametrize("over, match", [
    ({"samples": 30000}, r"belief.samples=30000: must be <= belief.max_samples=20000"),
    ({"chains": 0}, "belief.chains=0"),
    ({"chains": 8, "samples": 24}, "belief.samples=24: must be >= 32 with belief.chains=8"),
    ({"tolerance": -0.1}, "belief.tolerance=-0.1"),
    ({"max_samples": 10}, "belief.max_samples=10"),
])
def test_sampler_keys_are_validated(over, match):
    with pytest.raises(ConfigError, match=match):
        mission_config({"belief": over})


def test_samples_above_the_sweep_limit_are_refused_before_any_trial(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = main(["belief.model=joint", "belief.samples=30000", f"results_dir={tmp_path / 'r'}"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert "belief.samples=30000" in lines[0] and "belief.max_samples=20000" in lines[0]
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_sampler_keys_are_part_of_the_configuration():
    base = mission_config({"belief": {"model": "joint"}})
    for key, value in (("chains", 2), ("tolerance", 0.01), ("max_samples", 5000)):
        other = mission_config({"belief": {"model": "joint", key: value}})
        assert getattr(other.belief, key) == value
        assert config_hash(other, 0) != config_hash(base, 0)


# ----------------------------------------------------------------------------- rows
def test_rows_carry_the_convergence_of_the_joint_belief():
    cfg = mission_config({"grid": {"rows": 6, "cols": 6}, "rounds": 12, "path_length": 6,
                          "planner": {"name": "std_itp"}, "belief": {"track_joint": True, "exact_max": 0}})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        rows = simulate(cfg, 0, 0)
    assert all(isinstance(r["joint_converged"], bool) and r["joint_rhat"] >= 0.99 for r in rows)
    assert any(r["joint_stderr"] > 0 for r in rows)
    for r in rows:  # converged means both thresholds were met
        if r["joint_converged"]:
            assert r["joint_rhat"] <= RHAT_MAX
    plain = simulate(mission_config({"grid": {"rows": 6, "cols": 6}, "rounds": 3, "path_length": 6}), 0, 0)
    assert not {"joint_rhat", "joint_converged"} & set(plain[0])


# ----------------------------------------------------------------------------- the stopping rule's running sums
def _direct_stop(draws, tol, bpc):
    from bapp.joint import _batch_stderr
    return bool(_batch_stderr(draws, bpc).max() <= tol and split_rhat(draws).max() <= RHAT_MAX)


def _draw_sets(rng):
    """Draws (chains, n, k) of the kinds a Gibbs run keeps: mixed, chains apart, drifting, constant
    columns (in every chain, or per chain), near-constant columns and conditionals near 0 and 1."""
    for C in (1, 2, 4):
        n = 300
        mixed = rng.random((C, n, 3))
        yield C, mixed
        yield C, mixed * 1e-9  # near 0
        yield C, 1.0 - mixed * 1e-12  # near 1, in units of the rounding of 1
        yield C, np.clip(mixed + np.arange(C)[:, None, None] * 0.05, 0, 1)  # chains apart
        yield C, np.clip(mixed * 0.2 + np.linspace(0, 0.6, n)[None, :, None], 0, 1)  # drifting
        const = np.full((C, n, 2), 0.3)
        yield C, const
        yield C, const + np.arange(C)[:, None, None] * 0.1  # constant in each chain, not between them
        yield C, const + rng.random((C, n, 2)) * 1e-14  # constant up to rounding
        yield C, np.concatenate([mixed, const[:, :, :1], rng.random((C, n, 1)) < 0.02], axis=2).astype(float)


def test_running_diagnostics_answer_as_the_direct_ones_or_not_at_all():
    """_Diagnostics (prefix sums) decides the stopping rule without the draws; whenever it
    answers, the answer equals split_rhat / _batch_stderr's on every draw so far, and on draws
    far from the thresholds it answers."""
    from bapp.joint import _Diagnostics
    rng = np.random.default_rng(7)
    asked = answered = 0
    for C, draws in _draw_sets(rng):
        k = draws.shape[2]
        for tol, bpc in ((0.003, 5), (0.02, 2), (0.0, 3)):
            diag = _Diagnostics(C, k, draws.shape[1] + 1)
            for n0 in range(0, draws.shape[1], 25):
                diag.add(np.ascontiguousarray(draws[:, n0:n0 + 25]))
                got = diag.decide(tol, bpc)
                asked += tol > 0  # at tolerance 0 a constant column's zero error is too close to call
                if got is not None:
                    answered += tol > 0
                    assert got == _direct_stop(draws[:, :n0 + 25], tol, bpc), (C, tol, bpc, n0)
    assert answered > 0.9 * asked, (answered, asked)


def test_running_diagnostics_do_not_answer_at_the_threshold():
    """Draws whose largest split R-hat or standard error is the threshold to within rounding:
    the running sums cannot tell which side it falls, so they leave it to the direct rule."""
    from bapp.joint import _Diagnostics, _batch_stderr
    rng = np.random.default_rng(3)
    base = rng.random((4, 400, 2))
    offset = np.array([0.0, 0.0, 0.0, 1.0])[:, None, None]
    lo, hi = 0.0, 0.5
    for _ in range(200):  # bisect the offset of one chain to R-hat = RHAT_MAX
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if split_rhat(base + mid * offset).max() < RHAT_MAX else (lo, mid)
    for draws in (base + lo * offset, base + hi * offset):
        assert abs(split_rhat(draws).max() - RHAT_MAX) < 1e-12
        diag = _Diagnostics(4, 2, 401)
        diag.add(draws)
        assert diag.decide(1.0, 5) is None
    # the standard error: the tolerance set to the largest one of well-mixed draws
    diag = _Diagnostics(4, 2, 401)
    diag.add(base)
    se = _batch_stderr(base, 5).max()
    assert split_rhat(base).max() < RHAT_MAX
    assert diag.decide(float(se), 5) is None
    assert diag.decide(float(se) * 1.01, 5) is True and diag.decide(float(se) * 0.99, 5) is False


def test_the_running_sums_change_no_result_of_the_sampler(monkeypatch):
    """The same mission with and without the running sums (bapp.joint._DIAG_MAX = 0 turns them
    off): every row equal, the joint belief's marginals, standard errors and R-hat included.
    Its Gibbs components stop after various rounds of sweeps, or at the sweep limit."""
    import bapp.joint as joint

    cfg = mission_config({"experiment": "t", "path_length": 15, "grid": {"rows": 10, "cols": 10}},
                         planner={"name": "tid"}, rounds=30, lethality=0.7,
                         belief={"model": "joint", "exact_max": 6, "max_samples": 4000})
    stops = []
    real = joint.JointBelief._run_gibbs

    def counted(self, comp, rng):
        out = real(self, comp, rng)
        stops.append(comp.states.shape[0])
        return out

    monkeypatch.setattr(joint.JointBelief, "_run_gibbs", counted)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        with_sums = simulate(cfg, 0, 1)
        assert len(set(stops)) >= 3, stops  # the rule stopped the chains after different rounds
        monkeypatch.setattr(joint, "_DIAG_MAX", 0)
        direct = simulate(cfg, 0, 1)
    assert len(with_sums) == len(direct) == 30
    for a, b in zip(with_sums, direct):
        assert a.keys() == b.keys()
        for key in a:
            x, y = np.asarray(a[key]), np.asarray(b[key])
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), key


def test_the_running_sums_change_nothing_on_random_samplers_and_outcomes(monkeypatch):
    """Random small maps, outcomes (lethality 1, gamma 0 included) and sampler settings (1-4
    chains, thinning, tolerance 0 to 0.2, a sweep limit of one round or several): marginals,
    standard errors and R-hat after every outcome are the same with the running sums as without."""
    import bapp.joint as joint

    rng = np.random.default_rng(11)
    for _ in range(30):
        rows, cols = int(rng.integers(1, 5)), int(rng.integers(2, 6))
        prior = rng.uniform(0.02, 0.98, (rows, cols))
        chains, batches = int(rng.integers(1, 5)), int(rng.integers(2, 9))
        samples = int(max(chains * max(4, -(-batches // chains)), rng.integers(8, 200)))
        kw = dict(exact_max=0, samples=samples, burn_in=int(rng.integers(0, 30)), thin=int(rng.integers(1, 3)),
                  batches=min(batches, samples), tolerance=float(rng.choice([0.0, 0.001, 0.003, 0.02, 0.2])),
                  max_samples=samples * int(rng.integers(1, 8)), chains=chains)
        outcomes = []
        for _ in range(int(rng.integers(1, 6))):
            cells = rng.choice(rows * cols, int(rng.integers(1, rows * cols + 1)), replace=False)
            outcomes.append((np.stack([cells // cols, cells % cols], 1), bool(rng.random() < 0.6),
                             float(rng.choice([0.5, 0.9, 1.0])), float(rng.choice([0.0, 0.05]))))

        def run():
            jb = JointBelief(prior, **kw)
            got = []
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                for o in outcomes:
                    try:
                        jb.observe(*o)
                    except ValueError as exc:  # an impossible outcome: refused alike both times
                        got.append(str(exc))
                        continue
                    got.append([jb.marginals(np.random.default_rng(3)), jb.stderr, jb.rhat])
            return got

        monkeypatch.setattr(joint, "_DIAG_MAX", 1 << 22)
        with_sums = run()
        monkeypatch.setattr(joint, "_DIAG_MAX", 0)
        direct = run()
        assert len(with_sums) == len(direct)
        for a, b in zip(with_sums, direct):
            assert type(a) is type(b)
            if isinstance(a, str):
                assert a == b
            else:
                assert all(np.array_equal(x, y) for x, y in zip(a, b)), kw


def test_the_soft_route_of_the_sampler_is_the_general_route_bit_for_bit(monkeypatch):
    """A component without a certain death (no lethality 1) takes the sampler's short route; with
    soft_ok=False the same call takes the general one. On random maps, outcomes (repeated ones
    merged into a factor of multiplicity > 1, gamma 0, both failure models) and sampler settings,
    every call gives the same states, final layout and conditionals both ways, to the last bit,
    and the same as _gibbs with its constants made in the call (a run makes them once)."""
    import bapp.joint as joint

    core, kernel = joint._gibbs_core, joint._gibbs
    calls = {"soft": 0, "hard": 0}

    def both(*args):
        # a run's call: the 13 component arrays, the 5 constants it computed once
        # (_gibbs_consts), then the start, burn-in, samples, thin, uniforms and output
        arrays, rest = args[:13], args[18:]
        cla, clb, ffailed = arrays[11], arrays[12], arrays[7]
        soft = bool(ffailed.all() and np.isfinite(cla).all() and np.isfinite(clb).all())
        assert bool(args[17]) == soft
        calls["soft" if soft else "hard"] += 1
        pis = rest[-1]
        general, fresh = np.empty_like(pis), np.empty_like(pis)
        st_g, x_g = kernel(*arrays, *rest[:-1], general, False)  # the general route
        st_f, x_f = kernel(*arrays, *rest[:-1], fresh)  # the constants made afresh in the call
        st, x = core(*args)
        for a, b in ((st_g, x_g), (st_f, x_f)):
            assert np.array_equal(st, a) and np.array_equal(x, b)
        assert np.array_equal(pis.view(np.int64), general.view(np.int64))
        assert np.array_equal(pis.view(np.int64), fresh.view(np.int64))
        return st, x

    monkeypatch.setattr(joint, "_sweeps", both)
    rng = np.random.default_rng(5)
    flips = 0
    for _ in range(25):
        rows, cols = int(rng.integers(2, 6)), int(rng.integers(2, 6))
        prior = rng.uniform(0.05, 0.95, (rows, cols))
        jb = JointBelief(prior, exact_max=0, samples=40, burn_in=int(rng.integers(0, 20)),
                         thin=int(rng.integers(1, 3)), batches=4, max_samples=80, chains=2)
        model = str(rng.choice(["per_step", "per_path"]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            for _ in range(int(rng.integers(2, 7))):
                cells = rng.choice(rows * cols, int(rng.integers(2, rows * cols + 1)), replace=False)
                outcome = (np.stack([cells // cols, cells % cols], 1), bool(rng.random() < 0.7),
                           float(rng.choice([0.5, 0.9, 1.0])), float(rng.choice([0.0, 0.05])), model)
                for _ in range(int(rng.integers(1, 3))):  # a repeat merges into one factor
                    try:
                        jb.observe(*outcome)
                    except ValueError:
                        break
                m = jb.marginals(np.random.default_rng(1))
                flips += int(np.sum((m > 0.05) & (m < 0.95)))
    assert calls["soft"] >= 40 and calls["hard"] >= 5, calls
    assert flips > 100  # the chains moved: cells with a posterior away from 0 and 1


def _conditional_by_hand(arrays, X, i):
    """P(X_i = 1 | the rest of X) from the component's definition, in plain Python: the prior log
    terms plus each failure's multiplicity x log(1 - S(X))."""
    lp1, lp0, fptr, fcell, fla, flb, fconst, ffailed, fmult = arrays[:9]

    def log_post(x):
        terms = [lp1[j] if x[j] else lp0[j] for j in range(len(x))]
        for f in range(len(fconst)):
            log_s = math.fsum([fconst[f]] + [fla[e] if x[fcell[e]] else flb[e] for e in range(fptr[f], fptr[f + 1])])
            assert ffailed[f]
            terms.append(fmult[f] * (math.log(-math.expm1(log_s)) if log_s > -math.log(2) else math.log1p(-math.exp(log_s))))
        return math.fsum(terms)

    hi, lo = X.copy(), X.copy()
    hi[i], lo[i] = 1, 0
    d = log_post(hi) - log_post(lo)
    return 1.0 / (1.0 + math.exp(-d)) if d >= 0 else math.exp(d) / (1.0 + math.exp(d)), d - (lp1[i] - lp0[i])


_EPS = float(np.finfo(float).eps)


def _gibbs_by_hand(arrays, X0, u, samples):
    """Run the sampler from X0 on the uniforms u; return its kept states and, for every update
    of every sweep, (its conditional's error relative to min(p, 1 - p), past the rounding of a
    number near 1; the plain-Python conditional p; its log-likelihood ratio)."""
    import bapp.joint as joint

    k = X0.size
    pis = np.empty((samples, k))
    states, _ = joint._gibbs(*arrays, X0, 0, samples, 1, u, pis)
    checks, prev = [], X0
    for s in range(samples):
        for i in range(k):
            X = np.concatenate([states[s, :i], prev[i:]]).astype(np.int8)
            want, lik = _conditional_by_hand(arrays, X, i)
            checks.append((max(abs(pis[s, i] - want) - 4 * _EPS, 0.0) / max(min(want, 1 - want), 1e-300), want, lik))
        prev = states[s]
    return states, checks


def test_every_conditional_the_sampler_reports_is_the_exact_one():
    """The sampler's P(X_i = 1 | X_-i) at every update of every sweep, against the same conditional
    written out in plain Python from the component's prior terms and failure factors. The maps mix
    ordinary priors with ones far out (1e-200, 1 - 1e-12: prior odds beyond e^300, where the
    sampler works in logs), and outcomes repeated 40 to 400 times (factors whose multiplicities
    drive the product of likelihood ratios past 1e150, or one ratio past overflow). Agreement within 1e-11 of min(p, 1 - p), past 4 ulps of 1."""

    rng = np.random.default_rng(8)
    worst, checked, far, strong = 0.0, 0, 0, 0
    for case in range(60):
        rows, cols = 3, int(rng.integers(3, 6))
        prior = rng.uniform(0.05, 0.95, rows * cols)
        if case % 3 == 1:
            prior[rng.choice(prior.size, 2, replace=False)] = [1e-200, 1 - 1e-12]
        outcomes = []
        for _ in range(int(rng.integers(2, 5))):
            cells = rng.choice(prior.size, int(rng.integers(2, 6)), replace=False)
            repeats = int(rng.choice([40, 90, 400])) if case % 4 == 3 else int(rng.integers(1, 3))
            outcomes.append((cells, float(rng.choice([0.5, 0.9])), repeats))
        if case >= 12:  # a hazard nearly impossible a priori (cell 0), which many failures make plausible
            rows, cols = 1, 3
            prior = np.array([10.0 ** -float(rng.uniform(150, 300)), 0.5, 0.5])
            outcomes = [(np.array([0, 1]), 0.9, int(rng.integers(40, 160))),
                        (np.array([0, 2]), 0.9, int(rng.integers(40, 160)))]
        jb = JointBelief(prior.reshape(rows, cols), exact_max=0)
        for cells, lam, repeats in outcomes:
            for _ in range(repeats):
                jb.observe(np.stack([cells // cols, cells % cols], 1), True, lam, 0.05)
        comps, _ = jb._build(jb.factors)
        for comp in comps:
            lp1, lp0 = comp.arrays[:2]
            k = lp1.size
            far += int(np.sum(np.abs(lp1 - lp0) >= 300))
            _, checks = _gibbs_by_hand(comp.arrays, np.zeros(k, np.int8), rng.random(10 * k), 10)
            for err, want, lik in checks:
                strong += abs(lik) > math.log(1e150) and 1e-300 < want < 1e-8
                worst = max(worst, err)
            checked += len(checks)
    assert checked > 500 and far >= 2 and strong >= 8, (checked, far, strong)
    assert worst < 1e-11, worst


def test_conditionals_stay_exact_across_many_flips_and_resyncs():
    """Between its resyncs (every 16 sweeps) the sampler carries each failure's S and 1 - S
    forward by products at every flip: when S shrinks, and when it grows and 1 - S falls to no
    less than half (a larger fall is taken afresh from the log sum). Outcomes repeated two and
    three times take products instead of pow. Over 64 sweeps of chains that flip often (a flip of
    a cell to safe is where S grows), with malfunctions of 0.05 and 1e-6, every conditional the
    sampler reports stays within 1e-11 of min(p, 1 - p) of the one written out in plain Python."""

    rng = np.random.default_rng(21)
    worst, checked, to_safe, repeated = 0.0, 0, 0, set()
    for case in range(16):
        rows, cols = 2, int(rng.integers(3, 5))
        prior = rng.uniform(0.2, 0.8, rows * cols)
        jb = JointBelief(prior.reshape(rows, cols), exact_max=0)
        # a robot that almost never malfunctions: with every cell safe, 1 - S is about 1e-6, so a
        # flip that makes the last hazard of a failed path safe cuts 1 - S by a factor 1e5 or so,
        # which no difference could follow (the rule takes such a fall afresh)
        gamma = 1e-6 if case % 2 else 0.05
        for _ in range(int(rng.integers(3, 6))):
            cells = rng.choice(prior.size, int(rng.integers(2, 5)), replace=False)
            lam = float(rng.choice([0.3, 0.5, 0.9]))
            repeats = int(rng.integers(1, 4))
            repeated.add(repeats)
            for _ in range(repeats):
                jb.observe(np.stack([cells // cols, cells % cols], 1), True, lam, gamma)
        comps, _ = jb._build(jb.factors)
        for comp in comps:
            k = comp.arrays[0].size
            X0 = np.ones(k, np.int8)
            states, checks = _gibbs_by_hand(comp.arrays, X0, rng.random(64 * k), 64)
            before = np.vstack([X0, states[:-1]])
            to_safe += int(np.sum((before == 1) & (states == 0)))
            worst = max([worst] + [err for err, _, _ in checks])
            checked += len(checks)
    assert repeated == {1, 2, 3} and checked > 2000 and to_safe > 500, (repeated, checked, to_safe)
    assert worst < 1e-11, worst


def test_a_flip_to_the_last_safe_cell_of_a_failed_path_keeps_the_conditionals_exact():
    """A failed path of robots that almost never malfunction (gamma = 1e-6): once its last hazard
    turns safe, 1 - S falls from about lambda to about 1e-6, a fall the sampler takes afresh from
    the log sum of the factor. The uniforms force the chains through those flips (u = 1 makes a
    cell safe whatever its conditional, u = 0 a hazard), and every conditional is checked as
    above. Here the bound is 2e-9, not 1e-11: the log sum carries the rounding of its terms
    (about 1e-16 x |ln(1 - lambda)|), which is about 1e-10 of a 1 - S near 1e-6. That is the
    limit of the sampler's state in this regime, as it was before 1 - S was carried forward
    (4.4e-10 measured both before and after)."""

    worst, checked = 0.0, 0
    for lam in (0.5, 0.9, 0.99):
        for n_cells in (2, 3, 5):
            jb = JointBelief(np.full((1, n_cells), 0.5), exact_max=0)
            cells = np.stack([np.zeros(n_cells, dtype=int), np.arange(n_cells)], 1)
            jb.observe(cells, True, lam, 1e-6)
            jb.observe(cells[:2], True, lam, 1e-6)  # a second failure, on part of the path
            (comp,), _ = jb._build(jb.factors)
            k = comp.arrays[0].size
            # sweeps from all hazards: turn every cell safe one by one, then back, twice over
            pattern = [1.0] * k + [0.0] * k
            samples = 4 * len(pattern) // k
            u = np.array(pattern * (samples * k // len(pattern)))
            states, checks = _gibbs_by_hand(comp.arrays, np.ones(k, np.int8), u, samples)
            assert states[0].sum() == 0 and states[1].sum() == k  # the flips happened
            worst = max([worst] + [err for err, _, _ in checks])
            checked += len(checks)
    assert checked >= 100
    assert worst < 2e-9, worst
