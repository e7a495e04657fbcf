import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from bapp.belief import ImpossibleOutcome, update
from bapp.joint import JointBelief


# ---------------------------------------------------------------------------- brute force
def survival(x, path, lam, gamma, model):
    """P(return | layout x) by walking the path step by step (no closed form)."""
    prob = 1.0 if model == "per_step" else 1.0 - gamma
    for c in path:
        if x[c]:
            prob *= 1.0 - lam[c]
        elif model == "per_step":
            prob *= 1.0 - gamma
    return prob


def brute_force_marginals(prior, observations):
    """Exact Bayes over every layout of the touched cells: prior times every likelihood."""
    p = prior.ravel()
    touched = sorted({int(c) for obs in observations for c in obs[0]})
    num = np.zeros(p.size)
    Z = 0.0
    for bits in itertools.product((0, 1), repeat=len(touched)):
        x = np.zeros(p.size, dtype=int)
        x[touched] = bits
        w = 1.0
        for c in touched:
            w *= p[c] if x[c] else 1.0 - p[c]
        for path, failed, lam, gamma, model in observations:
            s = survival(x, path, lam, gamma, model)
            w *= (1.0 - s) if failed else s
        Z += w
        num += w * x
    out = p.copy()
    out[touched] = num[touched] / Z
    return out.reshape(prior.shape)


def random_observations(rng, shape, n_obs, model=None, max_len=6):
    rows, cols = shape
    lam = rng.uniform(0.3, 0.95, size=shape)
    obs = []
    for _ in range(n_obs):
        k = int(rng.integers(1, max_len + 1))
        path = list(rng.choice(rows * cols, size=k, replace=False))
        if rng.random() < 0.5:  # revisits
            path += list(rng.choice(path, size=int(rng.integers(1, 3))))
            rng.shuffle(path)
        gamma = 0.01 if rng.random() < 0.3 else rng.uniform(0.02, 0.3)  # hifi and explorers
        m = model or ("per_step" if rng.random() < 0.5 else "per_path")
        obs.append((np.array(path), bool(rng.random() < 0.6), lam.ravel(), gamma, m))
    return lam, obs


def observe_all(jb, obs, shape, lam):
    cols = shape[1]
    for path, failed, _, gamma, model in obs:
        jb.observe(np.stack([path // cols, path % cols], axis=1), failed, lam, gamma, failure_model=model)


def random_case(seed, n_obs=None):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(3, 5)), int(rng.integers(3, 5)))
    prior = rng.uniform(0.05, 0.95, size=shape)
    lam, obs = random_observations(rng, shape, n_obs or int(rng.integers(1, 6)))
    return prior, lam, obs


# ---------------------------------------------------------------------------- exact
@pytest.mark.parametrize("seed", range(40))
def test_enumeration_equals_brute_force_bayes(seed):
    prior, lam, obs = random_case(seed)
    jb = JointBelief(prior)
    observe_all(jb, obs, prior.shape, lam)
    got = jb.marginals()
    assert jb.is_exact
    np.testing.assert_allclose(got, brute_force_marginals(prior, obs), rtol=0, atol=1e-12)
    assert np.all(jb.stderr == 0.0)


@pytest.mark.parametrize("model", ["per_step", "per_path"])
def test_enumeration_with_scalar_lethality_and_many_observations(model):
    rng = np.random.default_rng(11)
    prior = np.full((4, 4), 0.3)
    _, obs = random_observations(rng, (4, 4), 8, model=model)
    obs = [(path, failed, np.full(16, 0.9), gamma, m) for path, failed, _, gamma, m in obs]
    jb = JointBelief(prior)
    observe_all(jb, obs, prior.shape, 0.9)
    np.testing.assert_allclose(jb.marginals(), brute_force_marginals(prior, obs), rtol=0, atol=1e-12)


def test_single_observation_equals_mean_field_update():
    rng = np.random.default_rng(3)
    for _ in range(30):
        prior = rng.random((4, 4))
        lam = rng.random((4, 4))
        gamma = rng.uniform(0, 0.5)
        flat = rng.choice(16, size=int(rng.integers(1, 10)))  # with revisits
        cells = np.stack([flat // 4, flat % 4], axis=1)
        for failed in (False, True):
            jb = JointBelief(prior)
            jb.observe(cells, failed, lam, gamma)
            np.testing.assert_allclose(jb.marginals(), update(prior, cells, failed, lam, gamma), rtol=0, atol=1e-12)


def test_two_failures_differ_from_mean_field():
    # a failure on a, b then a return over b: the joint shifts the blame onto a
    prior = np.full((1, 3), 0.5)
    mf = update(prior, np.array([[0, 0], [0, 1]]), True, 0.9, 0.1)
    mf = update(mf, np.array([[0, 1]]), False, 0.9, 0.1)
    jb = JointBelief(prior)
    jb.observe(np.array([[0, 0], [0, 1]]), True, 0.9, 0.1)
    jb.observe(np.array([[0, 1]]), False, 0.9, 0.1)
    got = jb.marginals()
    assert got[0, 0] > mf[0, 0] + 0.01
    np.testing.assert_allclose(got, brute_force_marginals(prior, [
        (np.array([0, 1]), True, np.full(3, 0.9), 0.1, "per_step"),
        (np.array([1]), False, np.full(3, 0.9), 0.1, "per_step")]), atol=1e-12)


@pytest.mark.slow
def test_twenty_cell_component_equals_brute_force_bayes():
    # one component of 20 cells (each path overlaps the next by two cells): 2^20 layouts
    rng = np.random.default_rng(5)
    prior = rng.uniform(0.2, 0.8, size=(4, 5))
    obs = []
    for j in range(0, 18, 2):
        path = np.arange(j, j + 4)
        obs.append((path, bool(j % 4 == 0), np.full(20, 0.8), 0.1, "per_step"))
    jb = JointBelief(prior)
    observe_all(jb, obs, prior.shape, 0.8)
    got = jb.marginals()
    assert jb.is_exact
    np.testing.assert_allclose(got, brute_force_marginals(prior, obs), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- gibbs
# a chain may stop at max_samples short of R-hat's threshold; what is asserted is its error
@pytest.mark.filterwarnings("ignore::bapp.joint.ConvergenceWarning")
@pytest.mark.parametrize("seed", range(8))
def test_gibbs_agrees_with_enumeration(seed):
    prior, lam, obs = random_case(100 + seed, n_obs=6)
    exact = JointBelief(prior)
    observe_all(exact, obs, prior.shape, lam)
    ref = exact.marginals()
    jb = JointBelief(prior, exact_max=0)  # default sample counts
    observe_all(jb, obs, prior.shape, lam)
    got = jb.marginals(np.random.default_rng(seed))
    assert not jb.is_exact
    err = np.abs(got - ref)
    se = jb.stderr
    touched = se > 0
    assert touched.any()
    assert err.max() <= 0.01
    assert np.all(err[touched] <= 4 * se[touched] + 1e-9)
    assert se.max() <= 0.01


def test_gibbs_with_many_samples_converges_to_enumeration():
    prior, lam, obs = random_case(7, n_obs=5)
    exact = JointBelief(prior)
    observe_all(exact, obs, prior.shape, lam)
    jb = JointBelief(prior, exact_max=0, samples=20000, burn_in=200)
    observe_all(jb, obs, prior.shape, lam)
    got = jb.marginals(np.random.default_rng(0))
    assert np.abs(got - exact.marginals()).max() < 2e-3
    assert jb.stderr.max() < 2e-3


def test_deterministic_for_a_generator_seed():
    prior, lam, obs = random_case(9, n_obs=5)
    runs = []
    for _ in range(2):
        jb = JointBelief(prior, exact_max=0)
        observe_all(jb, obs, prior.shape, lam)
        runs.append((jb.marginals(np.random.default_rng(42)), jb.stderr.copy(),
                     jb.sample(50, np.random.default_rng(1))))
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
    jb = JointBelief(prior, exact_max=0)
    observe_all(jb, obs, prior.shape, lam)
    assert not np.array_equal(jb.marginals(np.random.default_rng(43)), runs[0][0])


# ---------------------------------------------------------------------------- samples
@pytest.mark.parametrize("exact_max", [20, 0])
def test_samples_reproduce_marginals_and_correlations(exact_max):
    prior = np.full((1, 3), 0.5)
    jb = JointBelief(prior, exact_max=exact_max, samples=4000)
    jb.observe(np.array([[0, 0], [0, 1]]), True, 0.9, 0.1)
    m = jb.marginals(np.random.default_rng(0))
    x = jb.sample(20000, np.random.default_rng(1)).reshape(20000, 3)
    np.testing.assert_allclose(x.mean(axis=0), m.ravel(), atol=0.02)
    # the failure makes the two cells negatively correlated; the untouched cell is the prior
    joint_safe = np.mean(~x[:, 0] & ~x[:, 1])
    exact_safe = 0.25 * (1 - 0.81) / (1 - (0.5 * 0.1 + 0.5 * 0.9) ** 2)
    assert joint_safe == pytest.approx(exact_safe, abs=0.02)


# ---------------------------------------------------------------------------- guard rails
def test_impossible_outcomes_raise_the_update_error():
    cases = [
        (np.array([[1.0, 0.3]]), np.array([[0, 0]]), False, 1.0, 0.1),  # returned over a certain lethal hazard
        (np.array([[0.0, 0.3]]), np.array([[0, 0]]), True, 0.9, 0.0),  # failure cannot happen
    ]
    for prior, cells, failed, lam, gamma in cases:
        with pytest.raises(ImpossibleOutcome) as mf:
            update(prior, cells, failed, lam, gamma)
        jb = JointBelief(prior)
        with pytest.raises(ImpossibleOutcome) as joint:
            jb.observe(cells, failed, lam, gamma)
        assert str(joint.value) == str(mf.value)
        assert jb.factors == []


def test_impossible_after_earlier_outcomes():
    # a lambda = 1 failure-free return proves cell 0 safe; with gamma = 0 a failure on it alone
    # is impossible, although each outcome alone is possible
    jb = JointBelief(np.full((1, 2), 0.5))
    jb.observe(np.array([[0, 0]]), False, 1.0, 0.0)
    with pytest.raises(ImpossibleOutcome, match="probability zero"):
        jb.observe(np.array([[0, 0]]), True, 1.0, 0.0)
    assert jb.marginals()[0, 0] == 0.0


def test_prior_zero_and_one_cells_stay_fixed():
    prior = np.array([[0.0, 1.0, 0.4, 0.6]])
    cells = np.array([[0, 0], [0, 1], [0, 2], [0, 3]])
    for exact_max in (20, 0):
        jb = JointBelief(prior, exact_max=exact_max)
        jb.observe(cells, True, 0.5, 0.1)
        jb.observe(cells[2:], False, 0.5, 0.1)
        got = jb.marginals(np.random.default_rng(0))
        assert got[0, 0] == 0.0 and got[0, 1] == 1.0
        assert np.all(np.isfinite(got))
    # the certain hazard explains the failure: cells 2, 3 learn only from the return
    exact = JointBelief(prior)
    exact.observe(cells, True, 0.5, 0.1)
    exact.observe(cells[2:], False, 0.5, 0.1)
    obs = [(np.array([0, 1, 2, 3]), True, np.full(4, 0.5), 0.1, "per_step"),
           (np.array([2, 3]), False, np.full(4, 0.5), 0.1, "per_step")]
    np.testing.assert_allclose(exact.marginals(), brute_force_marginals(prior, obs), atol=1e-12)


def test_no_nan_at_extremes_and_inputs_not_mutated():
    prior = np.array([[1e-13, 0.5, 1 - 1e-13]])
    keep = prior.copy()
    lam = np.array([[1.0, 0.0, 1.0]])
    lam_keep = lam.copy()
    cells = np.array([[0, 0], [0, 1]])
    cells_keep = cells.copy()
    jb = JointBelief(prior)
    with np.errstate(all="raise"):
        jb.observe(cells, True, lam, 0.0)
        jb.observe(np.array([[0, 1]]), False, lam, 0.0)
        got = jb.marginals()
    assert np.all(np.isfinite(got)) and np.all((got >= 0) & (got <= 1))
    assert got[0, 0] == pytest.approx(1.0, abs=1e-12)  # the only possible cause of the failure
    np.testing.assert_array_equal(prior, keep)
    np.testing.assert_array_equal(lam, lam_keep)
    np.testing.assert_array_equal(cells, cells_keep)


@pytest.mark.parametrize("kwargs, match", [
    (dict(cells=np.array([[5, 0]])), "inside"),
    (dict(lethality=1.5), "lethality"),
    (dict(malfunction=1.0), "malfunction"),
    (dict(failed=1), "failed"),
    (dict(failure_model="per_day"), "failure_model"),
])
def test_observe_rejects_bad_input(kwargs, match):
    args = dict(cells=np.array([[0, 0]]), failed=True, lethality=0.9, malfunction=0.1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        JointBelief(np.full((2, 2), 0.5)).observe(**args)


def test_untouched_cells_keep_the_prior():
    prior = np.random.default_rng(0).random((3, 3))
    jb = JointBelief(prior)
    np.testing.assert_array_equal(jb.marginals(), prior)
    jb.observe(np.array([[0, 0]]), True, 0.9, 0.1)
    got = jb.marginals()
    np.testing.assert_array_equal(got.ravel()[1:], prior.ravel()[1:])


def test_mixed_constraints_are_decided_exactly():
    # failure with gamma = 0 on cell 0 (lambda 0.5) needs a hazard there; a failure over
    # cells 0, 1 with lambda 0 and gamma 0.1 needs a safe cell: only X = (1, 0) fits, which
    # neither witness layout (all safe, all hazard) shows
    prior = np.full((1, 2), 0.5)
    jb = JointBelief(prior)
    jb.observe(np.array([[0, 0]]), True, 0.5, 0.0)
    jb.observe(np.array([[0, 0], [0, 1]]), True, 0.0, 0.1)
    np.testing.assert_allclose(jb.marginals(), [[1.0, 0.0]], atol=1e-12)
    # the same second path over cell 0 alone contradicts the first outcome
    jb = JointBelief(prior)
    jb.observe(np.array([[0, 0]]), True, 0.5, 0.0)
    with pytest.raises(ImpossibleOutcome, match="a failure has probability zero"):
        jb.observe(np.array([[0, 0]]), True, 0.0, 0.1)


@settings(max_examples=150, deadline=None)
@given(
    prior=hnp.arrays(np.float64, (3, 3), elements=st.one_of(st.sampled_from([0.0, 1.0]),
                                                            st.floats(0, 1, allow_subnormal=False))),
    # lethality 1e-300 is a valid input, but the brute force (1 - S in plain floats) cannot resolve it
    lam=st.one_of(st.sampled_from([0.0, 1.0]), st.floats(1e-6, 1)),
    gamma=st.sampled_from([0.0, 0.01, 0.1, 0.5]),
    model=st.sampled_from(["per_step", "per_path"]),
    outcomes=st.lists(st.tuples(st.lists(st.integers(0, 8), min_size=1, max_size=5), st.booleans()),
                      min_size=1, max_size=4),
)
def test_joint_properties(prior, lam, gamma, model, outcomes):
    jb = JointBelief(prior)
    obs = []
    with np.errstate(all="raise"):
        for path, failed in outcomes:
            try:
                jb.observe(np.array([[c // 3, c % 3] for c in path]), failed, lam, gamma, failure_model=model)
            except ImpossibleOutcome:
                continue
            obs.append((np.array(path), failed, np.full(9, lam), gamma, model))
        got = jb.marginals()
    assert np.all(np.isfinite(got)) and np.all((got >= 0) & (got <= 1))
    assert np.all(got[prior == 0.0] == 0.0) and np.all(got[prior == 1.0] == 1.0)
    if obs:
        # the brute force multiplies plain floats: where its normaliser underflows (a prior of
        # 5e-324 times a likelihood) it gives 0/0 and says nothing; the rest must agree
        ref = brute_force_marginals(prior, obs)
        resolved = np.isfinite(ref)
        np.testing.assert_allclose(got[resolved], ref[resolved], rtol=0, atol=1e-9)


def test_a_failure_only_a_hazard_explains_makes_it_certain_however_small_its_prior():
    # gamma = 0: only a hazard can fail a robot; the one cell that may be one (prior 5e-324,
    # the smallest float) must be one after a failure over it, where plain Bayes underflows 0/0
    prior = np.zeros((3, 3))
    prior[0, 0] = 5e-324
    jb = JointBelief(prior)
    jb.observe(np.array([[0, 0], [0, 1]]), True, 0.5, 0.0)
    got = jb.marginals()
    assert got[0, 0] == 1.0 and np.all(np.delete(got.ravel(), 0) == 0.0)
