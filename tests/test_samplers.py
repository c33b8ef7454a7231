"""The trajectory engine implements the printed algorithms: tables, paths, horizons, edge cases.

Checks that need no statistics are exact (per trajectory, same recorded path); the horizon-law
checks are chi-square goodness-of-fit tests with a stated family-wise error rate.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, strategies as st

from tabular_mdps import FiniteMDP, LogLinearPolicy, SoftmaxPolicy, random_mdp
from upg_theory import estimators
from upg_theory import sampling
from upg_theory.sampling import (FixedHorizon, GeometricHorizon, HorizonLaw, TrajectoryRule,
                                 TrajectorySampler, alias_table)
from upg_theory.statistics import geometric_gof

EPS = np.finfo(float).eps

try:
    import numba  # noqa: F401
    _HAVE_NUMBA = True
except ImportError:
    _HAVE_NUMBA = False
#: both engine backends (bitwise the same results, tests/test_engine_backends.py); the compiled
#: one is skipped, with its reason, where numba is absent
BACKEND_PARAMS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not _HAVE_NUMBA, reason="numba is not installed (the optional 'fast' extra)"))]


# ----------------------------------------------------------------------------- fixtures
def _mdp_dense():
    return random_mdp(4, 3, gamma=0.8, rng=101)


def _policy(S, A, seed=7, scale=1.0):
    return SoftmaxPolicy(scale * np.random.default_rng(seed).standard_normal((S, A)))


def _mdp_sparse_large():
    # S*A = 1200 > DENSE_W_MAX_PAIRS: exercises CSR kernels and CSR weight tables
    return random_mdp(300, 4, gamma=0.7, branching=3, rng=102, sparse=True)


def _loglinear(S, A, d=3, seed=8):
    rng = np.random.default_rng(seed)
    return LogLinearPolicy(rng.standard_normal((S, A, d)), rng.standard_normal(d))


# the printed one-trajectory algorithm each registry entry must reproduce
def _references(name, params, gamma):
    alpha = params.get("alpha", 0.5)
    return {
        "reinforce": [lambda p, pol: sampling.reinforce_estimate(p, pol, gamma)],
        "gpomdp": [lambda p, pol: sampling.gpomdp_estimate(p, pol, gamma)],
        "pgt": [lambda p, pol: sampling.pgt_estimate(p, pol, gamma)],
        "ugpomdp": [sampling.algorithm2_ugpomdp, sampling.algorithm3_ugpomdp],
        "alpha_ugpomdp": [lambda p, pol: sampling.algorithm6_alpha_ugpomdp(p, pol, gamma, alpha)],
        "qpgt": [lambda p, pol: sampling.algorithm4_qpgt(p, pol, gamma)],
        "alpha_qpgt": [lambda p, pol: sampling.algorithm7_alpha_qpgt(p, pol, gamma, alpha)],
        "rpg": [lambda p, pol: sampling.algorithm7_alpha_qpgt(p, pol, gamma, 0.5)],
    }[name]


CONFIGS = [("reinforce", {"horizon": 4}), ("gpomdp", {"horizon": 5}), ("pgt", {"horizon": 3}),
           ("ugpomdp", {}), ("alpha_ugpomdp", {"alpha": 0.3}), ("qpgt", {}),
           ("alpha_qpgt", {"alpha": 0.7}), ("rpg", {})]


def _assert_same_estimate(fast, ref):
    # The engine forms c_t = R - P_t and contracts once; the reference sums vectors step by step.
    # Both round O(L) times on partial sums bounded by L * r_max * max||psi|| / (1 - gamma): 1e-10
    # relative to that scale is ~10^5 ulps of slack and still far below any algorithmic error.
    scale = max(1.0, float(np.max(np.abs(ref))))
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-10 * scale)


# ----------------------------------------------------------------------------- alias tables
@given(st.integers(1, 40), st.integers(1, 6), st.integers(0, 2**32 - 1), st.floats(0.0, 0.7))
def test_alias_table_reproduces_every_row_exactly(K, m, seed, zero_frac):
    rng = np.random.default_rng(seed)
    p = rng.dirichlet(np.full(K, 0.3), size=m)
    p[rng.random((m, K)) < zero_frac] = 0.0
    p[:, rng.integers(K)] += 0.1  # every row keeps some mass
    tab = alias_table(p)
    target = p / p.sum(axis=1, keepdims=True)
    # Vose's pairing accumulates one rounding per step of the residual: K steps of 2^-53 relative
    assert np.all((tab.prob >= 0) & (tab.prob <= 1))
    np.testing.assert_allclose(tab.implied(), target, rtol=0, atol=8 * K * EPS)
    # zero-probability columns are never produced: neither kept nor an alias target
    assert np.all(tab.prob[target == 0] == 0)
    assert np.all(target[np.arange(m)[:, None], tab.alias] > 0)


def test_alias_draws_invert_a_uniform_grid_to_the_exact_probabilities():
    # a regular grid of N uniforms must be mapped to column j exactly ~ N p_j times (within the
    # grid resolution of 2 points per column per row), checking the draw arithmetic, not only
    # the table
    p = np.array([[0.5, 0.25, 0.125, 0.125, 0.0], [0.05, 0.05, 0.6, 0.2, 0.1]])
    sampler = sampling._AliasSampler(p, np.arange(10).reshape(2, 5))
    N = 100_000
    u = (np.arange(N) + 0.5) / N
    for row in range(2):
        cols = sampler.draw(np.full(N, row, dtype=np.intp), u.copy())
        freq = np.bincount(cols - 5 * row, minlength=5) / N
        np.testing.assert_allclose(freq, p[row], rtol=0, atol=2 * 5 / N)


@pytest.mark.parametrize("policy_kind", ["softmax", "loglinear"])
def test_fast_score_contraction_equals_policy_score_sum_dense_and_csr(policy_kind):
    S, A = 6, 4
    pol = _policy(S, A, seed=1, scale=3.0) if policy_kind == "softmax" else _loglinear(S, A, d=5)
    rng = np.random.default_rng(0)
    W = rng.standard_normal((50, S, A)) * (rng.random((50, S, A)) < 0.3)
    expect = pol.score_sum(W)
    # different association of the same few products: a few ulps of max|W| * max|psi|
    tol = 1e-13 * np.abs(W).max()
    np.testing.assert_allclose(estimators.grads_from_weights(pol, W), expect, rtol=0, atol=tol)
    csr = estimators.grads_from_weights(pol, sp.csr_matrix(W.reshape(50, S * A)))
    np.testing.assert_allclose(csr.toarray() if sp.issparse(csr) else csr, expect, rtol=0, atol=tol)


# ----------------------------------------------------------------------------- engine vs printed
@pytest.mark.parametrize("name, params", CONFIGS)
@pytest.mark.parametrize("method", ["joint", "two_stage"])
@pytest.mark.parametrize("backend", BACKEND_PARAMS)
def test_engine_reproduces_the_printed_algorithm_on_each_recorded_path(name, params, method, backend):
    mdp = _mdp_dense()
    pol = _policy(4, 3)
    est = estimators.make(name, **params)
    est = estimators.TrajectoryEstimator(name, est.rule, method=method, backend=backend)
    sim = est.simulate(mdp, pol, 300, rng=11, record_paths=True)
    assert len(sim.paths) == 300
    for g, path, L in zip(sim.sample.grads, sim.paths, sim.sample.lengths):
        assert path.length == L
        np.testing.assert_array_equal(path.rewards, mdp.r[path.states, path.actions])
        for ref in _references(name, params, mdp.gamma):
            _assert_same_estimate(g, ref(path, pol))


@pytest.mark.parametrize("name, params", [("ugpomdp", {}), ("alpha_qpgt", {"alpha": 0.4}),
                                          ("reinforce", {"horizon": 3})])
@pytest.mark.parametrize("method", ["joint", "two_stage"])
@pytest.mark.parametrize("backend", BACKEND_PARAMS)
def test_engine_on_sparse_kernel_and_csr_weights_reproduces_the_printed_algorithm(name, params, method,
                                                                                  backend):
    mdp = _mdp_sparse_large()
    pol = _policy(300, 4, seed=3)
    est = estimators.TrajectoryEstimator(name, estimators.make(name, **params).rule, method=method,
                                         backend=backend)
    sim = est.simulate(mdp, pol, 60, rng=5, record_paths=True)
    P = mdp.P_matrix.toarray()
    for g, path in zip(sim.sample.grads, sim.paths):
        # every transition follows the sparse support: P(s_{t+1} | s_t, a_t) > 0
        rows = path.states[:-1] * 4 + path.actions[:-1]
        assert np.all(P[rows, path.states[1:]] > 0)
        for ref in _references(name, params, mdp.gamma):
            _assert_same_estimate(g, ref(path, pol))


def test_engine_with_log_linear_policy_reproduces_algorithm6():
    mdp = _mdp_dense()
    pol = _loglinear(4, 3)
    sim = estimators.make("alpha_ugpomdp", alpha=0.6).simulate(mdp, pol, 200, rng=2,
                                                              record_paths=True)
    for g, path in zip(sim.sample.grads, sim.paths):
        _assert_same_estimate(g, sampling.algorithm6_alpha_ugpomdp(path, pol, mdp.gamma, 0.6))


def test_algorithm2_forward_equals_algorithm3_backward_and_eq7_equals_eq8_on_each_path():
    mdp = _mdp_dense()
    pol = _policy(4, 3)
    sim = estimators.make("ugpomdp").simulate(mdp, pol, 200, rng=4, record_paths=True)
    for path in sim.paths:
        _assert_same_estimate(sampling.algorithm2_ugpomdp(path, pol),
                              sampling.algorithm3_ugpomdp(path, pol))
        # eq. (7) and eq. (8) on the same (fixed-length) path; gamma = 1 turns them into (22)/(23)
        _assert_same_estimate(sampling.gpomdp_estimate(path, pol, 0.9),
                              sampling.pgt_estimate(path, pol, 0.9))
        _assert_same_estimate(sampling.gpomdp_estimate(path, pol, 1.0),
                              sampling.algorithm2_ugpomdp(path, pol))


def test_pgt_equals_gpomdp_per_trajectory():
    mdp, pol = _mdp_dense(), _policy(4, 3)
    a = estimators.make("pgt", horizon=6).sample(mdp, pol, 500, rng=9)
    b = estimators.make("gpomdp", horizon=6).sample(mdp, pol, 500, rng=9)
    np.testing.assert_array_equal(a.grads, b.grads)
    np.testing.assert_array_equal(a.lengths, b.lengths)


@pytest.mark.parametrize("alpha_name, plain_name", [("alpha_ugpomdp", "ugpomdp"),
                                                    ("alpha_qpgt", "qpgt")])
def test_alpha_zero_reproduces_the_undiscounted_estimator_per_trajectory(alpha_name, plain_name):
    mdp, pol = _mdp_dense(), _policy(4, 3)
    a = estimators.make(alpha_name, alpha=0.0).sample(mdp, pol, 800, rng=21)
    b = estimators.make(plain_name).sample(mdp, pol, 800, rng=21)
    np.testing.assert_array_equal(a.grads, b.grads)
    np.testing.assert_array_equal(a.lengths, b.lengths)


def test_rpg_is_alpha_qpgt_with_alpha_one_half_per_trajectory():
    mdp, pol = _mdp_dense(), _policy(4, 3)
    a = estimators.make("rpg").sample(mdp, pol, 800, rng=22)
    b = estimators.make("alpha_qpgt", alpha=0.5).sample(mdp, pol, 800, rng=22)
    np.testing.assert_array_equal(a.grads, b.grads)


# ----------------------------------------------------------------------------- horizon laws
# FWER: 6 chi-square tests below (one per horizon of Alg. 2/3, 6, 4 (H1, H2) and 7 (H1, H2); the
# fixed horizon is checked exactly) at level 1e-4 each, so a correct sampler fails this test with
# probability <= 6e-4 (Bonferroni); the draws are seeded, so the outcome is deterministic.
GOF_LEVEL = 1e-4


def test_horizons_follow_the_printed_geometric_laws():
    mdp, pol = _mdp_dense(), _policy(4, 3)
    g = mdp.gamma
    n = 20_000
    cases = [  # (estimator, params, column, continuation probability p of H - 1 ~ Geom(1 - p))
        ("ugpomdp", {}, 0, g),                                  # Algorithms 2 / 3
        ("alpha_ugpomdp", {"alpha": 0.4}, 0, g ** 0.6),         # Algorithm 6
        ("qpgt", {}, 0, g), ("qpgt", {}, 1, g),                 # Algorithm 4: H1, H2
        ("alpha_qpgt", {"alpha": 0.4}, 0, g),                   # Algorithm 7: H1 ~ Geom(1 - gamma)
        ("alpha_qpgt", {"alpha": 0.4}, 1, g ** 0.6),            # H2 ~ Geom(1 - gamma^(1-alpha))
    ]
    for k, (name, params, col, p) in enumerate(cases):
        sim = estimators.make(name, **params).simulate(mdp, pol, n, rng=1000 + k)
        H = sim.horizons[:, col]
        res = geometric_gof(H, p)
        assert res.dof >= 5  # enough cells for the test to see the shape of the law
        assert res.p_value > GOF_LEVEL, (name, col, res)
        L = sim.sample.lengths
        expect_L = sim.horizons[:, 0] if sim.horizons.shape[1] == 1 else sim.horizons.sum(1) - 1
        np.testing.assert_array_equal(L, expect_L)
    fixed = estimators.make("gpomdp", horizon=7).simulate(mdp, pol, 100, rng=3)
    np.testing.assert_array_equal(fixed.sample.lengths, 7)


def test_horizon_test_rejects_a_shifted_law_and_a_wrong_rate():
    # power of the same goodness-of-fit test: H shifted by one, or p = gamma^(1+alpha)
    rng = np.random.default_rng(5)
    g = 0.8
    shifted = rng.geometric(1 - g, 20_000) + 1
    assert geometric_gof(shifted, g).p_value < GOF_LEVEL
    wrong_rate = rng.geometric(1 - g**1.4, 20_000)
    assert geometric_gof(wrong_rate, g).p_value < GOF_LEVEL


def test_h1_and_h2_are_drawn_independently():
    # Algorithm 7 draws H1 and H2 separately: the 2x2 table of (H1 > 1, H2 > 1) must be
    # independent; chi-square test of independence at level 1e-4 (FWER of this test)
    from scipy.stats import chi2_contingency

    mdp, pol = _mdp_dense(), _policy(4, 3)
    H = estimators.make("alpha_qpgt", alpha=0.4).simulate(mdp, pol, 20_000, rng=77).horizons
    table = np.histogram2d(H[:, 0] > 1, H[:, 1] > 1, bins=2)[0]
    assert chi2_contingency(table).pvalue > 1e-4


def test_independence_test_rejects_dependent_horizons():
    """Power check of the previous test: the same 2x2 chi-square test at level 1e-4 rejects a pair
    whose second horizon continues with probability 0.6 after H1 > 1 and 0.5 otherwise (a 0.1
    shift in P(H2 > 1) between groups of ~16000 and ~4000 draws: z ~ 11, seeded)."""
    from scipy.stats import chi2_contingency

    rng = np.random.default_rng(78)
    H1 = rng.geometric(1 - 0.8, 20_000)
    q = np.where(H1 > 1, 0.6, 0.5)                      # P(H2 > 1 | H1)
    H2 = 1 + (rng.random(20_000) < q) * rng.geometric(1 - 0.5, 20_000)
    table = np.histogram2d(H1 > 1, H2 > 1, bins=2)[0]
    assert chi2_contingency(table).pvalue < 1e-4


# ----------------------------------------------------------------------------- hand computation
def _chain(S=4, A=2, gamma=0.7):
    """Deterministic chain: s' = (s + 1 + a) mod S, start in state 0, rewards r(s,a) = s + 10 a."""
    P = np.zeros((S, A, S))
    for s in range(S):
        for a in range(A):
            P[s, a, (s + 1 + a) % S] = 1.0
    r = np.array([[s + 10.0 * a for a in range(A)] for s in range(S)])
    rho = np.eye(S)[0]
    return FiniteMDP(P, r, rho, gamma)


def _hand_psi(logits, s, a):
    """grad log pi(a|s) of a tabular softmax, written out: e_{s,a} - sum_b pi(b|s) e_{s,b}."""
    S, A = logits.shape
    e = np.exp(logits[s] - logits[s].max())
    pi_s = e / e.sum()
    out = np.zeros(S * A)
    out[s * A:(s + 1) * A] -= pi_s
    out[s * A + a] += 1.0
    return out


@pytest.mark.parametrize("name, params", CONFIGS)
def test_deterministic_chain_estimate_equals_the_formula_computed_by_hand(name, params):
    mdp = _chain()
    logits = np.array([[0.3, -0.2], [0.0, 1.0], [-1.0, 0.5], [0.2, 0.2]])
    pol = SoftmaxPolicy(logits)
    g = mdp.gamma
    alpha = {"rpg": 0.5, "qpgt": 0.0, "ugpomdp": 0.0}.get(name, params.get("alpha"))
    sim = estimators.make(name, **params).simulate(mdp, pol, 5, rng=12345, record_paths=True)
    for est, path, hor in zip(sim.sample.grads, sim.paths, sim.horizons):
        s, a = path.states, path.actions
        L = len(s)
        # the path obeys the deterministic dynamics from the deterministic start
        assert s[0] == 0
        np.testing.assert_array_equal(s[1:], (s[:-1] + 1 + a[:-1]) % 4)
        r = s + 10.0 * a
        psi = [_hand_psi(logits, s[t], a[t]) for t in range(L)]
        if name == "reinforce":    # eq. (6)
            hand = sum(g**t * r[t] for t in range(L)) * sum(psi)
        elif name in ("gpomdp", "pgt"):  # eq. (7)
            hand = sum(g**t * r[t] * sum(psi[:t + 1]) for t in range(L))
        elif name in ("ugpomdp", "alpha_ugpomdp"):  # eqs. (11), (12)
            assert L == hor[0]
            hand = sum(g ** (alpha * t) * r[t] * sum(psi[:t + 1]) for t in range(L))
        else:  # eqs. (9), (13): pair at H1 - 1, H2 rewards from it
            H1, H2 = hor
            assert L == H1 + H2 - 1
            q = sum(g ** (alpha * k) * r[H1 - 1 + k] for k in range(H2))
            hand = q * psi[H1 - 1] / (1 - g)
        # a handful of additions of numbers below 1e3: 1e-11 absolute is ~10^3 ulps
        np.testing.assert_allclose(est, hand, rtol=0, atol=1e-11 * max(1.0, np.abs(hand).max()))


def test_gamma_zero_gives_one_step_trajectories():
    mdp = random_mdp(3, 2, gamma=0.0, rng=4)
    pol = _policy(3, 2)
    # geometric horizons have p = 0; the fixed ones default to round(1 / (1 - 0)) = 1
    for name, params in CONFIGS:
        params = {k: v for k, v in params.items() if k != "horizon"}
        sim = estimators.make(name, **params).simulate(mdp, pol, 50, rng=1, record_paths=True)
        np.testing.assert_array_equal(sim.sample.lengths, 1)
        for g, p in zip(sim.sample.grads, sim.paths):
            # one pair: every estimator is r(s0, a0) grad log pi(a0|s0) (beta^0 = 1, 1/(1-0) = 1)
            expect = p.rewards[0] * np.asarray(pol.scores)[p.states[0], p.actions[0]]
            # a single product r psi with |r| <= 1 and |psi| <= 1: at most a few ulps (~1e-16)
            # apart, whatever the engine's contraction order; 1e-14 absolute
            np.testing.assert_allclose(g, expect, rtol=0, atol=1e-14)


# ----------------------------------------------------------------------------- reproducibility
def test_same_seed_same_estimates_and_generator_advances():
    mdp, pol = _mdp_dense(), _policy(4, 3)
    est = estimators.make("ugpomdp")
    a = est.sample(mdp, pol, 300, rng=5)
    b = est.sample(mdp, pol, 300, rng=5)
    np.testing.assert_array_equal(a.grads, b.grads)
    gen = np.random.default_rng(5)
    c = est.sample(mdp, pol, 300, rng=gen)
    d = est.sample(mdp, pol, 300, rng=gen)
    assert not np.array_equal(c.grads, d.grads)


def test_per_trajectory_estimates_do_not_depend_on_the_chunk_size():
    mdp, pol = _mdp_dense(), _policy(4, 3)
    n = 2 * sampling.BLOCK_SIZE + 17
    for name, params in CONFIGS:
        est = estimators.make(name, **params)
        base = est.simulate(mdp, pol, n, rng=8, chunk_size=1)
        for chunk in (sampling.BLOCK_SIZE, 10**6):
            other = est.simulate(mdp, pol, n, rng=8, chunk_size=chunk)
            np.testing.assert_array_equal(base.sample.grads, other.sample.grads)
            np.testing.assert_array_equal(base.horizons, other.horizons)


def test_each_block_is_a_function_of_its_own_random_stream():
    # block b draws from the b-th spawned generator only: the first block of a longer run is the
    # whole of a one-block run, bitwise, for every kind of rule (tail, total, q)
    mdp, pol = _mdp_dense(), _policy(4, 3)
    bs = sampling.BLOCK_SIZE
    for name, params in [("ugpomdp", {}), ("reinforce", {"horizon": 4}), ("rpg", {})]:
        est = estimators.make(name, **params)
        one = est.sample(mdp, pol, bs, rng=13)
        three = est.sample(mdp, pol, 3 * bs, rng=13)
        np.testing.assert_array_equal(one.grads, three.grads[:bs])
        np.testing.assert_array_equal(one.lengths, three.lengths[:bs])
        assert not np.array_equal(three.grads[:bs], three.grads[bs:2 * bs])


@pytest.mark.parametrize("name, params", [("ugpomdp", {}), ("reinforce", {"horizon": 3}),
                                          ("alpha_qpgt", {"alpha": 0.4})])
def test_csr_weights_and_moments_do_not_depend_on_the_chunk_size(name, params):
    # S*A = 1200 > DENSE_W_MAX_PAIRS: sorted-key CSR weights and the sparse softmax moments
    mdp, pol = _mdp_sparse_large(), _policy(300, 4, seed=3)
    est = estimators.make(name, **params)
    n = 2 * sampling.BLOCK_SIZE + 5
    ref = est.monte_carlo(mdp, pol, n, rng=21)
    for chunk in (1, 10**7):
        mc = est.monte_carlo(mdp, pol, n, rng=21, chunk_size=chunk)
        np.testing.assert_array_equal(mc.mean, ref.mean)
        assert mc.second_moment == ref.second_moment and mc.variance == ref.variance
    # the CSR moments (no g formed) equal those of the explicit estimates to rounding: sums of
    # ~1e4 terms of either sign, 1e-12 relative to the largest coordinate
    from upg_theory.estimators import MonteCarlo

    full = MonteCarlo.from_sample(est.sample(mdp, pol, n, rng=21))
    scale = np.abs(full.mean).max()
    np.testing.assert_allclose(ref.mean, full.mean, rtol=0, atol=1e-12 * scale)
    assert ref.second_moment == pytest.approx(full.second_moment, rel=1e-12)
    assert ref.variance == pytest.approx(full.variance, rel=1e-10)


def test_custom_horizon_law_plugs_into_the_engine():
    class EveryThird(HorizonLaw):
        def draw(self, rng, n):
            return np.full((n, 1), 3, dtype=np.int64)

        def mean_length(self):
            return 3.0

    mdp, pol = _mdp_dense(), _policy(4, 3)
    rule = TrajectoryRule(kind="tail", discount=1.0, horizons=EveryThird())
    (blk,) = TrajectorySampler(mdp, pol).run(rule, 10, rng=0, record_paths=True)
    # the generic policy.score_sum contraction of the engine's weights is Algorithm 2 on each path
    for g, p in zip(pol.score_sum(blk.W), blk.paths):
        assert p.length == 3
        _assert_same_estimate(g, sampling.algorithm2_ugpomdp(p, pol))


# ----------------------------------------------------------------------------- bad input
def test_unknown_estimator_name_is_a_value_error_listing_valid_names():
    with pytest.raises(ValueError, match="unknown estimator 'nope'.*ugpomdp"):
        estimators.make("nope")


@pytest.mark.parametrize("alpha", [1.0, 1.5, -0.1, float("nan"), "x", True])
@pytest.mark.parametrize("name", ["alpha_ugpomdp", "alpha_qpgt"])
def test_alpha_outside_unit_interval_is_a_value_error_naming_alpha(name, alpha):
    with pytest.raises(ValueError, match="alpha"):
        estimators.make(name, alpha=alpha)


@pytest.mark.parametrize("horizon", [0, -3, 2.5, True])
@pytest.mark.parametrize("name", ["reinforce", "gpomdp", "pgt"])
def test_horizon_below_one_is_a_value_error_naming_horizon(name, horizon):
    with pytest.raises(ValueError, match="horizon"):
        estimators.make(name, horizon=horizon)


@pytest.mark.parametrize("n", [0, -1, 2.0, None])
def test_n_below_one_is_a_value_error_naming_n(n):
    mdp, pol = _mdp_dense(), _policy(4, 3)
    est = estimators.make("ugpomdp")
    with pytest.raises(ValueError, match=r"\bn is"):
        est.sample(mdp, pol, n)
    with pytest.raises(ValueError, match=r"\bn is"):
        est.monte_carlo(mdp, pol, n)


def test_other_bad_arguments_are_value_errors_naming_them():
    mdp, pol = _mdp_dense(), _policy(4, 3)
    est = estimators.make("ugpomdp")
    with pytest.raises(ValueError, match="chunk_size"):
        est.monte_carlo(mdp, pol, 10, chunk_size=0)
    with pytest.raises(ValueError, match="unknown parameter 'alpha'"):
        estimators.make("ugpomdp", alpha=0.5)
    with pytest.raises(ValueError, match="alpha"):
        estimators.make("rpg", alpha=0.3)
    with pytest.raises(ValueError, match=r"\bm is"):
        est.batch(0)
    with pytest.raises(ValueError, match="policy is for"):
        est.sample(mdp, _policy(3, 3), 5)
    with pytest.raises(ValueError, match="complex"):
        est.sample(mdp, SoftmaxPolicy(np.zeros((4, 3)) + 1e-20j), 5)
    with pytest.raises(ValueError, match="kind"):
        TrajectoryRule(kind="nope", discount=1.0, horizons=FixedHorizon(2))
    with pytest.raises(ValueError, match="q"):
        GeometricHorizon(0.0)
    with pytest.raises(ValueError, match="two-phase"):
        TrajectoryRule(kind="q", discount=1.0, horizons=GeometricHorizon(0.5))
    with pytest.raises(ValueError, match="method"):
        TrajectorySampler(mdp, pol, method="fast")


# ----------------------------------------------------------------------------- registry
def test_registry_lists_the_paper_estimators():
    assert set(estimators.available()) >= {"reinforce", "gpomdp", "pgt", "ugpomdp", "alpha_ugpomdp",
                                           "qpgt", "alpha_qpgt", "rpg"}
    assert estimators.make("alpha_ugpomdp", alpha=0.25).params == {"alpha": 0.25}
    assert estimators.make("ugpomdp").unbiased and not estimators.make("gpomdp").unbiased


def test_register_a_custom_estimator_and_use_it_through_make():
    def factory(horizon=2):
        return estimators.TrajectoryEstimator(
            "two_step_reinforce",
            lambda mdp: TrajectoryRule(kind="total", discount=mdp.gamma,
                                       horizons=FixedHorizon(horizon)),
            params={"horizon": horizon})

    estimators.register("two_step_reinforce_test", factory, params=("horizon",), replace=True)
    try:
        assert "two_step_reinforce_test" in estimators.available()
        mdp, pol = _mdp_dense(), _policy(4, 3)
        custom = estimators.make("two_step_reinforce_test", horizon=2).sample(mdp, pol, 200, rng=3)
        builtin = estimators.make("reinforce", horizon=2).sample(mdp, pol, 200, rng=3)
        np.testing.assert_array_equal(custom.grads, builtin.grads)
        with pytest.raises(ValueError, match="already registered"):
            estimators.register("two_step_reinforce_test", factory)
        with pytest.raises(ValueError, match="unknown parameter"):
            estimators.make("two_step_reinforce_test", alpha=0.1)
    finally:
        estimators._REGISTRY.pop("two_step_reinforce_test", None)
        estimators._PARAMS.pop("two_step_reinforce_test", None)


# ----------------------------------------------------------------------------- transition rewards
def _transition_reward_mdps():
    from tabular_mdps import FiniteMDP

    rng = np.random.default_rng(31)
    dense = random_mdp(4, 3, gamma=0.8, rng=31)
    dense = FiniteMDP(dense.P, rng.standard_normal((4, 3, 4)), dense.rho, 0.8)
    base = _mdp_sparse_large()
    Pm = base.P_matrix
    R = sp.csr_matrix((rng.standard_normal(Pm.nnz), Pm.indices, Pm.indptr), shape=Pm.shape)
    return dense, FiniteMDP(Pm, R, base.rho, base.gamma)


@pytest.mark.parametrize("which", ["dense", "sparse"])
@pytest.mark.parametrize("method", ["joint", "two_stage"])
def test_transition_rewards_are_drawn_with_the_next_state(which, method):
    mdp = _transition_reward_mdps()[which == "sparse"]
    S, A = mdp.n_states, mdp.n_actions
    R = mdp.R.toarray() if sp.issparse(mdp.R) else mdp.R.reshape(S * A, S)
    P = mdp.P_matrix.toarray() if sp.issparse(mdp.P_matrix) else mdp.P_matrix
    pol = _policy(S, A, seed=4)
    for name in ("ugpomdp", "qpgt", "reinforce"):
        est = estimators.TrajectoryEstimator(name, estimators.make(name).rule, method=method)
        sim = est.simulate(mdp, pol, 80, rng=6, record_paths=True)
        for g, path in zip(sim.sample.grads, sim.paths):
            x = path.states * A + path.actions
            # r_t = R(s_t, a_t, s_{t+1}) on every recorded transition, exactly
            np.testing.assert_array_equal(path.rewards[:-1], R[x[:-1], path.states[1:]])
            # the last pair's reward is R(s, a, s') for a successor s' with P(s'|s, a) > 0
            assert np.any((P[x[-1]] > 0) & (R[x[-1]] == path.rewards[-1]))
            for ref in _references(name, {}, mdp.gamma):
                _assert_same_estimate(g, ref(path, pol))


def test_transition_rewards_keep_unbiased_estimators_unbiased_and_the_test_can_say_no():
    """Unbiased estimators (Lemmas 1-2) with rewards on transitions: the Monte Carlo mean equals the
    exact gradient (which depends on the expected rewards only). Bonferroni family of 3 x 12
    two-sided z-tests at FWER 1e-3 (seeded, deterministic); power: the same test rejects GPOMDP
    with horizon 2 (biased, Theorem 1) at the same n."""
    from scipy.stats import norm

    from tabular_mdps import policy_gradient

    mdp = _transition_reward_mdps()[0]
    pol = _policy(4, 3, seed=9)
    G = policy_gradient(mdp, pol)
    crit = norm.isf(1e-3 / (2 * 3 * G.size))
    for k, (name, params) in enumerate([("ugpomdp", {}), ("alpha_qpgt", {"alpha": 0.4}),
                                        ("rpg", {})]):
        mc = estimators.make(name, **params).monte_carlo(mdp, pol, 200_000, rng=70 + k)
        assert np.max(np.abs(mc.mean - G) / mc.mean_se) < crit, name
    biased = estimators.make("gpomdp", horizon=2).monte_carlo(mdp, pol, 200_000, rng=80)
    assert np.max(np.abs(biased.mean - G) / biased.mean_se) > crit
