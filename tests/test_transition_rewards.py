"""Rewards on transitions R(s, a, s'): the exact moments use the joint law of (next state, reward).

Claims checked (``docs/derivations.md``, Section 9):

* means depend only on the expected rewards r(s, a) = sum_s' P R (unchanged, still unbiased);
* second moments of every estimator use E[R^2 | x] and the cross terms
  ``sum_s' P(s'|x) R(x, s') (Pi m)(s')`` -- checked against full enumeration of trajectories
  *and* of the state drawn after the last pair (``tests/brute_force.py``), against a pair-level
  transcription of the recursions, and against Monte Carlo of the samplers (public API only);
* transition rewards constant in s' give the pair-reward moments; sparse = dense; the log-linear
  path = the tabular path.

Tolerances: as in ``tests/test_exact_moments.py`` (``EXACT_RTOL = 1e-9`` relative to the natural
scale of each quantity for exact-vs-exact comparisons: LU solves of matrices with condition
number <= 200 round at ~1e-13; a wrong coefficient shows at the percent level).
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import brute_force as bf
from strategies import (REWARD_KINDS, alphas, transition_mdp_and_policy, transition_rewards_for)
from tabular_mdps import (FiniteMDP, LogLinearPolicy, SoftmaxPolicy, els_constants,
                          policy_gradient, random_mdp, state_action_kernel)
from upg_theory import estimators
from upg_theory import exact_moments as em
from upg_theory.statistics import compare_to_exact

EXACT_RTOL = 1e-9


# ----------------------------------------------------------------------------------- helpers
def policy_from(seed: int, S: int, A: int, scale: float = 1.0) -> SoftmaxPolicy:
    return SoftmaxPolicy(scale * np.random.default_rng(seed).standard_normal((S, A)))


def features_policy(seed: int, S: int, A: int, d: int = 3) -> LogLinearPolicy:
    rng = np.random.default_rng(seed)
    return LogLinearPolicy(rng.standard_normal((S, A, d)), rng.standard_normal(d))


def expected_reward_model(mdp: FiniteMDP) -> FiniteMDP:
    """The same MDP with r(s, a) = E[R | s, a] on pairs (what the toolkit kept before)."""
    return FiniteMDP(mdp.P_matrix if mdp.is_sparse else mdp.P, mdp.r, mdp.rho, mdp.gamma)


def gradient_scale(mdp, policy) -> float:
    """``r_max G / (1-gamma)^2``: bounds ||G|| (eq. 5); the natural scale of the means."""
    G2, _ = els_constants(policy)
    return max(mdp.r_max * math.sqrt(G2) / (1.0 - mdp.gamma) ** 2, 1e-300)


def second_scale(mdp, policy, alpha: float) -> float:
    """``r_max^2 G^2 / ((1-gamma)^3 (1-gamma^(1+alpha)))``: the natural scale of E||g||^2."""
    G2, _ = els_constants(policy)
    return max(mdp.r_max ** 2 * G2 / ((1.0 - mdp.gamma) ** 3 * (1.0 - mdp.gamma ** (1 + alpha))),
               1e-300)


def tiny(seed: int, gamma: float, kind: str = "uniform", features: bool = False):
    """S = 2, A = 2, full (Dirichlet) kernel, rewards on transitions of the given kind."""
    base = random_mdp(2, 2, gamma=gamma, rng=200 + seed)
    mdp = base.with_rewards(transition_rewards_for(base, kind, 300 + seed))
    pol = features_policy(seed, 2, 2) if features else policy_from(seed, 2, 2)
    return mdp, pol


ALL = [
    ("alpha_ugpomdp", lambda mdp, pol, a: em.alpha_ugpomdp_moments(mdp, pol, a)),
    ("alpha_qpgt", lambda mdp, pol, a: em.alpha_qpgt_moments(mdp, pol, a)),
    ("gpomdp", lambda mdp, pol, a: em.gpomdp_moments(mdp, pol, 5)),
    ("reinforce", lambda mdp, pol, a: em.reinforce_moments(mdp, pol, 5)),
]


def assert_close(m1, m2, mean_scale, sec_scale):
    assert np.linalg.norm(m1.mean - m2.mean) <= EXACT_RTOL * mean_scale
    assert abs(m1.second_moment - m2.second_moment) <= EXACT_RTOL * sec_scale


# ------------------------------------------------------------------ enumeration (exact truth)
def test_enumeration_over_the_last_next_state_sums_to_one():
    mdp, pol = tiny(0, 0.5)
    for traj in bf.enumerate_trajectories(mdp, pol, 5):
        assert traj.next_states is not None
        assert traj.prob.sum() == pytest.approx(1.0, rel=1e-13)   # <= 6 products of rows


@pytest.mark.parametrize("kind", ["uniform", "signs", "spread"])
@pytest.mark.parametrize("features", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("H", [1, 2, 4, 6])
def test_fixed_horizon_moments_with_transition_rewards_match_full_enumeration(seed, H, features,
                                                                              kind):
    """GPOMDP (7), PGT (8), REINFORCE (6): 4^H * 2 enumerated (trajectory, last next state) pairs.

    Sums of <= 8192 terms of size O(1): rounding ~1e-13 relative; atol 1e-13 for mean components
    that cancel to ~0.
    """
    mdp, pol = tiny(seed, 0.5, kind, features)
    for name, fn in [("gpomdp", em.gpomdp_moments), ("pgt", em.pgt_moments),
                     ("reinforce", em.reinforce_moments)]:
        mean, second = bf.fixed_horizon_reference(mdp, pol, H, name)
        m = fn(mdp, pol, H)
        np.testing.assert_allclose(m.mean, mean, rtol=1e-12, atol=1e-13)
        assert m.second_moment == pytest.approx(second, rel=1e-12)


@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("features", [False, True])
def test_reinforce_joint_moments_with_transition_rewards_match_full_enumeration(features, sparse):
    mdp, pol = tiny(1, 0.5, "spread", features)
    mdp = mdp.to_sparse() if sparse else mdp
    H = 5
    traj = bf.enumerate_trajectories(mdp, pol, H)[-1]
    s, a, w = traj.states, traj.actions, traj.prob
    r = bf.realised_rewards(s, a, mdp, traj.next_states)
    R = r @ 0.5 ** np.arange(H)
    Psi = pol.scores[s, a].sum(axis=1)
    Psi2 = np.einsum("nd,nd->n", Psi, Psi)
    jm = em.reinforce_joint_moments(mdp, pol, H)
    # 2 * 4^5 enumerated terms of size O(1): summation rounding ~1e-13 relative
    for k in range(3):
        assert jm["ER"][k] == pytest.approx(w @ R ** k, rel=1e-12)
        np.testing.assert_allclose(jm["ERPsi"][k], (w * R ** k) @ Psi, rtol=1e-12, atol=1e-13)
        assert jm["ERPsi2"][k] == pytest.approx(w @ (R ** k * Psi2), rel=1e-12)


def within_enumeration_bounds(m, ref: bf.Reference, informative: float = 2e-3) -> bool:
    """``ref <= E||g||^2 <= ref + tail`` (partial sums of non-negative terms), the mean within its
    tail bound, and an informative bound (tail below ``informative`` of the value). Slack 1e-12
    covers the rounding of ~1e6 enumerated terms of size <= 1."""
    return bool(ref.second_moment - 1e-12 <= m.second_moment
                <= ref.second_moment + ref.tail_second_bound
                and np.linalg.norm(m.mean - ref.mean) <= ref.tail_mean_bound + 1e-12
                and ref.tail_second_bound < informative * m.second_moment)


GEOMETRIC_CASES = [(0.2, 0.0), (0.1, 0.5), (0.15, 0.3)]   # small p: P(H > 9) 9^3 is small


@pytest.fixture(scope="module")
def enumerated():
    cache = {}

    def get(seed, gamma, kind, depth=9):
        key = (seed, gamma, kind, depth)
        if key not in cache:
            mdp, pol = tiny(seed, gamma, kind)
            cache[key] = (mdp, pol, bf.enumerate_trajectories(mdp, pol, depth))
        return cache[key]

    return get


@pytest.mark.parametrize("kind", ["uniform", "spread"])
@pytest.mark.parametrize("gamma,alpha", GEOMETRIC_CASES)
def test_alpha_ugpomdp_with_transition_rewards_matches_enumeration(enumerated, gamma, alpha, kind):
    mdp, pol, trajs = enumerated(0, gamma, kind)
    ref = bf.alpha_ugpomdp_reference(mdp, pol, alpha, 9, trajs)
    assert within_enumeration_bounds(em.alpha_ugpomdp_moments(mdp, pol, alpha), ref)


@pytest.mark.parametrize("kind", ["uniform", "spread"])
@pytest.mark.parametrize("gamma,alpha", GEOMETRIC_CASES)      # (0.1, 0.5) is RPG at gamma 0.1
def test_alpha_qpgt_with_transition_rewards_matches_enumeration(enumerated, gamma, alpha, kind):
    mdp, pol, trajs = enumerated(0, gamma, kind)
    ref = bf.alpha_qpgt_reference(mdp, pol, alpha, 8, trajs[:8])
    assert within_enumeration_bounds(em.alpha_qpgt_moments(mdp, pol, alpha), ref)


def test_rpg_and_alpha_zero_members_with_transition_rewards_match_enumeration(enumerated):
    mdp, pol, trajs = enumerated(1, 0.2, "signs")
    assert within_enumeration_bounds(em.ugpomdp_moments(mdp, pol),
                                     bf.alpha_ugpomdp_reference(mdp, pol, 0.0, 9, trajs))
    assert within_enumeration_bounds(em.qpgt_moments(mdp, pol),
                                     bf.alpha_qpgt_reference(mdp, pol, 0.0, 8, trajs[:8]))
    # RPG continues with probability sqrt(gamma): gamma = 0.1 keeps the depth-8 tail small
    mdp, pol, trajs = enumerated(1, 0.1, "signs")
    assert within_enumeration_bounds(em.rpg_moments(mdp, pol),
                                     bf.alpha_qpgt_reference(mdp, pol, 0.5, 8, trajs[:8]))


def test_enumeration_rejects_the_expected_reward_model_second_moment(enumerated):
    """Power check: the moments of the expected-reward model (r = E[R | s, a] on pairs: same mean,
    smaller E||g||^2) fail the same enumeration criterion for every estimator family."""
    mdp, pol, trajs = enumerated(0, 0.2, "spread")
    pair = expected_reward_model(mdp)
    refs = [(em.alpha_ugpomdp_moments, bf.alpha_ugpomdp_reference(mdp, pol, 0.0, 9, trajs)),
            (em.alpha_qpgt_moments, bf.alpha_qpgt_reference(mdp, pol, 0.0, 8, trajs[:8]))]
    for fn, ref in refs:
        assert within_enumeration_bounds(fn(mdp, pol, 0.0), ref)
        assert not within_enumeration_bounds(fn(pair, pol, 0.0), ref)
    mean, second = bf.fixed_horizon_reference(mdp, pol, 4, "gpomdp")
    assert em.gpomdp_moments(pair, pol, 4).second_moment < 0.9 * second


# ------------------------------------------------------------- pair-level transcription (2nd way)
def pair_level_joint_law(mdp, pol, alpha):
    """Section 9 recursions with (S*A, d) unknowns and explicit K, K_R, np.linalg.solve."""
    g = mdp.gamma
    beta, p = g ** alpha, g ** (1 - alpha)
    c = p * beta ** 2
    S, A = mdp.n_states, mdp.n_actions
    dense = mdp.to_dense()
    K = np.asarray(state_action_kernel(dense, pol.probs))
    # K_R[(s,a), (s',a')] = P(s'|s,a) R(s,a,s') pi(a'|s')
    KR = np.einsum("sat,tb->satb", dense.P * dense.R, pol.probs).reshape(S * A, S * A)
    I = np.eye(S * A)
    psi = pol.scores.reshape(S * A, -1)
    r = dense.r.ravel()
    r2 = np.einsum("sat,sat->sa", dense.P, dense.R ** 2).ravel()
    mR = np.linalg.solve(I - g * K, r)
    mg = np.linalg.solve(I - g * K, psi * mR[:, None])
    ER2 = np.linalg.solve(I - c * K, r2 + 2 * g * (KR @ mR))
    EgR = np.linalg.solve(I - c * K, psi * ER2[:, None] + g * (KR @ mg))
    rhs = (np.sum(psi ** 2, axis=1) * ER2 + 2 * g * np.sum(psi * (KR @ mg), axis=1)
           + 2 * c * np.sum(psi * (K @ EgR), axis=1))
    Eg2 = np.linalg.solve(I - c * K, rhs)
    mu0 = (mdp.rho[:, None] * pol.probs).ravel()
    w = (1 - g) * np.linalg.solve((I - g * K).T, mu0)            # d_rho(s) pi(a|s)
    q_second = float(w @ (np.sum(psi ** 2, axis=1) * ER2)) / (1 - g) ** 2
    return mu0 @ mg, float(mu0 @ Eg2), q_second


@given(transition_mdp_and_policy(), alphas)
def test_state_level_joint_law_equals_pair_level_transcription(mp, alpha):
    """Property over random MDPs with transition rewards (dense and sparse, four reward kinds)."""
    mdp, pol = mp
    mean, second, q_second = pair_level_joint_law(mdp, pol, alpha)
    mu = em.alpha_ugpomdp_moments(mdp, pol, alpha)
    mq = em.alpha_qpgt_moments(mdp, pol, alpha)
    assert np.linalg.norm(mu.mean - mean) <= EXACT_RTOL * gradient_scale(mdp, pol)
    assert abs(mu.second_moment - second) <= EXACT_RTOL * second_scale(mdp, pol, alpha)
    # (3.1) carries an extra 1/(1-gamma) against second_scale's (1-gamma^(1+alpha))
    assert abs(mq.second_moment - q_second) <= EXACT_RTOL * second_scale(mdp, pol, alpha) / (
        1 - mdp.gamma)


@given(transition_mdp_and_policy())
def test_means_with_transition_rewards_are_those_of_expected_rewards_and_unbiased(mp):
    """Lemmas 1-2 with R(s, a, s'): E[g] depends on r = E[R | s, a] only, and equals G (eq. 5)."""
    mdp, pol = mp
    pair = expected_reward_model(mdp)
    G = policy_gradient(mdp, pol)
    scale = gradient_scale(mdp, pol)
    for name, fn in ALL:
        a, b = fn(mdp, pol, 0.3), fn(pair, pol, 0.3)
        assert np.linalg.norm(a.mean - b.mean) <= EXACT_RTOL * scale, name
        if name.startswith("alpha"):
            assert np.linalg.norm(a.mean - G) <= EXACT_RTOL * scale, name


@settings(max_examples=30)
@given(transition_mdp_and_policy(max_states=4, max_actions=3), st.sampled_from(REWARD_KINDS))
def test_transition_rewards_constant_in_next_state_give_the_pair_reward_moments(mp, kind):
    """R(s, a, s') = r(s, a) for every s': the same random variables, so the same moments.

    Not bit for bit: E[R^2 | x] = sum_s' P r^2 and (P o R) v round differently from r^2 and
    r (P v) (a few ulps); 1e-12 of the natural scale is rounding level.
    """
    mdp, pol = mp
    r = np.random.default_rng(mdp.n_states).uniform(-1, 1, (mdp.n_states, mdp.n_actions))
    dense = mdp.to_dense()
    const = dense.with_rewards(np.repeat(r[:, :, None], mdp.n_states, axis=2))
    pair = dense.with_rewards(r)
    if mdp.is_sparse:
        const, pair = const.to_sparse(), pair.to_sparse()
    assert const.has_transition_rewards and not pair.has_transition_rewards
    feat = features_policy(3, mdp.n_states, mdp.n_actions)
    for policy in (pol, feat):
        for name, fn in ALL:
            a, b = fn(const, policy, 0.4), fn(pair, policy, 0.4)
            assert np.linalg.norm(a.mean - b.mean) <= 1e-12 * gradient_scale(pair, policy), name
            assert abs(a.second_moment - b.second_moment) <= 1e-12 * second_scale(pair, policy, 0.4)


def test_pair_rewards_take_the_pair_reward_expressions():
    """Rewards on pairs form no transition table: the cross terms use P itself and the pair
    reward multiplies afterwards (``r (K f)``, the former expressions, so the former numbers)."""
    for mdp in (random_mdp(5, 3, gamma=0.9, rng=8), random_mdp(5, 3, gamma=0.9, rng=8).to_sparse()):
        model = em._Model(mdp, policy_from(8, 5, 3))
        assert not model.transition and model.P_cross is model.P and model.P_cross2 is None
        y = np.arange(15.0).reshape(5, 3)
        np.testing.assert_array_equal(model.cross(2.0, y), 2.0 * mdp.r * y)
        np.testing.assert_array_equal(model.r_sq, mdp.r ** 2)


@settings(max_examples=15)
@given(transition_mdp_and_policy(max_states=5, max_actions=3, sparse=False), alphas)
def test_sparse_transition_rewards_give_the_dense_moments(mp, alpha):
    mdp, pol = mp
    sparse = mdp.to_sparse()
    feat = features_policy(1, mdp.n_states, mdp.n_actions, d=4)
    for policy in (pol, feat):
        for _, fn in ALL:
            assert_close(fn(sparse, policy, alpha), fn(mdp, policy, alpha),
                         gradient_scale(mdp, policy), second_scale(mdp, policy, alpha))


@settings(max_examples=15)
@given(transition_mdp_and_policy(max_states=5, max_actions=3), alphas)
def test_one_hot_log_linear_path_equals_tabular_path_with_transition_rewards(mp, alpha):
    mdp, pol = mp
    S, A = mdp.n_states, mdp.n_actions
    ll = LogLinearPolicy(np.eye(S * A).reshape(S, A, S * A), pol.theta)
    for _, fn in ALL:
        assert_close(fn(mdp, ll, alpha), fn(mdp, pol, alpha), gradient_scale(mdp, pol),
                     second_scale(mdp, pol, alpha))


def test_chunked_columns_give_the_same_moments_with_transition_rewards(monkeypatch):
    base = random_mdp(7, 3, gamma=0.9, branching=3, rng=5)
    mdp = base.with_rewards(transition_rewards_for(base, "spread", 5)).to_sparse()
    pols = [policy_from(5, 7, 3), features_policy(5, 7, 3, d=6)]
    whole = [[fn(mdp, p, 0.3) for _, fn in ALL] for p in pols]
    monkeypatch.setattr(em, "CHUNK_ENTRIES", 15)
    for p, ref in zip(pols, whole):
        for (_, fn), r in zip(ALL, ref):
            assert_close(fn(mdp, p, 0.3), r, gradient_scale(mdp, p), second_scale(mdp, p, 0.3))


# ------------------------------------------------------------------------------ Monte Carlo
#: Family-wise error rate of each Monte Carlo agreement family (Bonferroni over d + 2 z-tests,
#: upg_theory.statistics). 11 families below: a correct implementation fails this module's Monte
#: Carlo tests with probability at most 1.1e-2 over seeds; the seeds are fixed (deterministic).
ALPHA_FW = 1e-3
#: Trajectories per family: the E||g||^2 z-test is liberal for heavy-tailed geometric horizons at
#: small n (upg_theory.statistics), nominal from ~2e5; 4e5 at gamma = 0.8, S = 3.
N_MC = 400_000

MC_CONFIGS = [("reinforce", {"horizon": 4}), ("gpomdp", {"horizon": 4}), ("pgt", {"horizon": 4}),
              ("ugpomdp", {}), ("alpha_ugpomdp", {"alpha": 0.5}), ("qpgt", {}),
              ("alpha_qpgt", {"alpha": 0.3}), ("rpg", {})]


def mc_mdp(sparse: bool = False):
    """S = 3, A = 2, gamma = 0.8; rewards +-1 around a small mean ("spread"): E[R^2 | x] is several
    times r(x)^2, so the expected-reward model's E||g||^2 is far off (checked below)."""
    base = random_mdp(3, 2, gamma=0.8, rng=21, branching=2 if sparse else None)
    mdp = base.with_rewards(transition_rewards_for(base, "spread", 22))
    return (mdp.to_sparse() if sparse else mdp), policy_from(23, 3, 2)


@pytest.mark.parametrize("name, params", MC_CONFIGS)
def test_monte_carlo_with_transition_rewards_agrees_with_exact_moments(name, params):
    """Exact moments with the joint law vs Monte Carlo of the sampler (``est.monte_carlo``), with
    a power check on the same sample: the expected-reward model's E||g||^2, which differs by a
    known factor (>= 1.3, computed exactly), is rejected."""
    mdp, pol = mc_mdp()
    est = estimators.make(name, **params)
    mom = est.moments(mdp, pol)
    mc = est.monte_carlo(mdp, pol, N_MC, rng=zlib.crc32(f"transition/{name}".encode()))
    res = compare_to_exact(mc, mom, ALPHA_FW)
    assert not res.reject, res.summary()
    # resolution: a 10% error in E||g||^2 would be detected
    assert res.critical_z * res.test("second_moment").se < 0.1 * mom.second_moment
    wrong = est.moments(expected_reward_model(mdp), pol)
    assert mom.second_moment >= 1.3 * wrong.second_moment       # the known factor
    res_wrong = compare_to_exact(mc, wrong, ALPHA_FW)
    assert "second_moment" in res_wrong.rejected


@pytest.mark.parametrize("name, params", [("gpomdp", {"horizon": 3}), ("ugpomdp", {}),
                                          ("alpha_qpgt", {"alpha": 0.5})])
def test_monte_carlo_with_sparse_transition_rewards_agrees_with_exact_moments(name, params):
    mdp, pol = mc_mdp(sparse=True)
    est = estimators.make(name, **params)
    mom = est.moments(mdp, pol)
    mc = est.monte_carlo(mdp, pol, N_MC, rng=zlib.crc32(f"sparse-transition/{name}".encode()))
    res = compare_to_exact(mc, mom, ALPHA_FW)
    assert not res.reject, res.summary()
    assert res.critical_z * res.test("second_moment").se < 0.1 * mom.second_moment


def test_monte_carlo_with_transition_rewards_does_not_depend_on_chunk_size():
    mdp, pol = mc_mdp()
    est = estimators.make("ugpomdp")
    a = est.monte_carlo(mdp, pol, 3000, rng=5)
    b = est.monte_carlo(mdp, pol, 3000, rng=5, chunk_size=7)
    np.testing.assert_array_equal(a.mean, b.mean)
    assert a.second_moment == b.second_moment


def test_samples_with_transition_rewards_are_reproducible_and_differ_from_expected_rewards():
    """Same seed, same estimates; the realised rewards are not the expected ones (the estimates
    differ from those of the expected-reward model on the same seed)."""
    mdp, pol = mc_mdp()
    est = estimators.make("gpomdp", horizon=4)
    a = est.sample(mdp, pol, 200, rng=3)
    b = est.sample(mdp, pol, 200, rng=3)
    np.testing.assert_array_equal(a.grads, b.grads)
    c = est.sample(expected_reward_model(mdp), pol, 200, rng=3)
    assert not np.array_equal(a.grads, c.grads)


# ------------------------------------------------------------- hand computations (a third way)
def coin_mdp(gamma):
    """P(.|s, a) uniform on two states, reward +1 into state 0 and -1 into state 1: the rewards
    r_t are i.i.d. +-1, independent of (s_t, a_t) and of everything before t, E[R | s, a] = 0."""
    from upg_theory.checks.stochastic_rewards import coin_mdp as make

    return make(gamma)


@pytest.mark.parametrize("gamma,alpha", [(0.5, 0.0), (0.9, 0.0), (0.9, 0.3), (0.99, 0.5)])
def test_coin_rewards_give_the_hand_computed_second_moments(gamma, alpha):
    """Uniform policy, A = 2: ||psi||^2 = 1/2 always. Zero-mean i.i.d. rewards kill every cross
    term r_t r_u (t < u: r_u is independent of r_t, v_t, v_u), so with c = gamma^(1+alpha):
    alpha-UGPOMDP E||g||^2 = (1/2) sum_t c^t (t+1) = 1/(2 (1-c)^2); alpha-QPGT
    E[Q-hat^2 | x] = sum_t c^t, E||g||^2 = 1/(2 (1-gamma)^2 (1-c)); GPOMDP(H)
    E||g||^2 = sum_{t<H} gamma^(2t) (t+1) / 2. The expected-reward model gives 0 for all.

    Closed forms vs LU solves of condition <= 200: 1e-12 relative is rounding level.
    """
    mdp = coin_mdp(gamma)
    pol = SoftmaxPolicy(np.zeros((2, 2)))
    c = gamma ** (1 + alpha)
    assert em.alpha_ugpomdp_moments(mdp, pol, alpha).second_moment == pytest.approx(
        1 / (2 * (1 - c) ** 2), rel=1e-12)
    assert em.alpha_qpgt_moments(mdp, pol, alpha).second_moment == pytest.approx(
        1 / (2 * (1 - gamma) ** 2 * (1 - c)), rel=1e-12)
    for H in (1, 7, 300):   # 300 > DIRECT_LAG_SUM_MAX: the FFT lag sums
        expected = sum(gamma ** (2 * t) * (t + 1) / 2 for t in range(H))
        for m in (mdp, mdp.to_sparse()):
            assert em.gpomdp_moments(m, pol, H).second_moment == pytest.approx(expected, rel=1e-12)
    pair = expected_reward_model(mdp)
    assert em.alpha_ugpomdp_moments(pair, pol, alpha).second_moment == 0.0


# ------------------------------------------------------ audit: eq. (29) with stochastic rewards
def test_transition_reward_quadratic_form_reproduces_exact_second_moments():
    """z^T M z (M by polarisation) equals the exact E||g||^2 for random rewards z on P's support;
    the quadratic form is exact up to the rounding of ~n^2 solves (1e-10 relative)."""
    from upg_theory.checks.stochastic_rewards import transition_reward_quadratic_form

    base = random_mdp(2, 2, gamma=0.8, branching=None, rng=4)
    pol = policy_from(4, 2, 2)
    M, support = transition_reward_quadratic_form(base, pol, "alpha_ugpomdp", 0.4)
    rng = np.random.default_rng(0)
    for _ in range(3):
        z = rng.uniform(-1, 1, support.size)
        R = np.zeros(8)
        R[support] = z
        exact = em.alpha_ugpomdp_moments(base.with_rewards(R.reshape(2, 2, 2)), pol, 0.4)
        assert z @ M @ z == pytest.approx(exact.second_moment, rel=1e-10)


def test_nu_bounds_hold_for_bounded_stochastic_rewards():
    """The audit finding: eq. (29) with r_max = max|R(s, a, s')| holds on every suite-like case and
    in the exact search over R in [-1, 1]^(S x A x S); the tolerance is the checks' 1e-9."""
    from upg_theory.checks.stochastic_rewards import stochastic_reward_check

    res = stochastic_reward_check(rng=0, quick=True)
    assert res.verdict == "holds", res.detail
    assert res.numbers["max_ratio_suite"] <= 1 + 1e-9
    assert res.numbers["max_ratio_search"] <= 1 + 1e-9
    # the search reaches the known attained value 1 of the alpha-QPGT bound (it is not vacuous)
    assert res.numbers["max_ratio_search"] >= 1 - 1e-9
    assert res.to_dict()["verdict"] == "holds"


def test_nu_bound_with_the_expected_rewards_r_max_is_refuted():
    """Power check of the audit: the same exact ratios with r_max = max|E[R | s, a]| exceed 1 (the
    zero-mean coin has nu = 0 < E||g||^2), so the check can say 'fails'."""
    from upg_theory.checks.stochastic_rewards import stochastic_reward_ratios

    rows = stochastic_reward_ratios([("coin", coin_mdp(0.9), np.zeros((2, 2)))])
    assert all(r["ratio"] <= 1 + 1e-9 for r in rows)
    assert all(r["ratio_expected_r_max"] > 1 for r in rows)


# ------------------------------------------------------------------ large sparse MDPs (S*A = 1e5)
@pytest.mark.slow
def test_large_sparse_mdp_with_transition_rewards_exact_moments_agree_with_monte_carlo():
    """S*A = 10^5 (Garnet, 3 successors), rewards on transitions, a log-linear policy with d = 4:
    the exact moments go through the Krylov back end of tabular_mdps.linalg (true residual
    <= 1e-12 per solve, so relative error <= 1e-12 (1+c)/(1-c) <= 2e-11 at gamma = 0.9) with d
    right-hand sides. Checked two ways: the mean against tabular_mdps' G (its own solves; 1e-9 of
    the gradient scale), and E||g||^2 against Monte Carlo (FWER 1e-3, the module's test)."""
    S, A, d = 25_000, 4, 4
    base = random_mdp(S, A, gamma=0.9, branching=3, rng=0, sparse=True)
    R = base.P_matrix.copy()
    R.data = np.random.default_rng(1).choice([-1.0, 1.0], R.data.size)
    mdp = base.with_rewards(R)
    assert mdp.has_transition_rewards and mdp.is_sparse
    rng = np.random.default_rng(2)
    pol = LogLinearPolicy(rng.standard_normal((S, A, d)), rng.standard_normal(d))
    est = estimators.make("ugpomdp")
    mom = est.moments(mdp, pol)
    G = policy_gradient(mdp, pol)
    assert np.linalg.norm(mom.mean - G) <= EXACT_RTOL * gradient_scale(mdp, pol)
    mc = est.monte_carlo(mdp, pol, 200_000, rng=3)
    res = compare_to_exact(mc, mom, ALPHA_FW)
    assert not res.reject, res.summary()
    wrong = est.moments(expected_reward_model(mdp), pol)
    assert "second_moment" in compare_to_exact(mc, wrong, ALPHA_FW).rejected


def test_stochastic_rewards_is_a_verify_case_kind():
    """The audit runs as the verify case kind "stochastic_rewards" and returns JSON-ready output."""
    import json

    from upg_theory.verify.cases import CASE_KINDS, execute

    assert "stochastic_rewards" in CASE_KINDS
    result, seconds = execute("stochastic_rewards", {"quick": True}, None, np.random.SeedSequence(0))
    assert result["verdict"] == "holds" and seconds >= 0
    json.dumps(result)
