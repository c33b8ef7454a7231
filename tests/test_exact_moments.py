"""Tests of the exact moments (upg_theory.exact_moments) against independent references.

References used here, none of which calls the recursions under test:

* ``tabular_mdps.policy_gradient`` (eq. 5 from its own solves) for the means;
* full enumeration of trajectories (``tests/brute_force.py``): exact for fixed horizons, and for
  geometric horizons up to a depth with an explicit bound on the neglected part;
* pair-level resolvents with (S*A, d) unknowns (a direct transcription of the recursions of
  ``docs/derivations.md`` before the state-level reduction), with ``np.linalg.solve``;
* mixtures over horizons: E||g||^2 of the random-horizon estimators as the horizon-law average of
  fixed-horizon second moments (a different derivation from the killed-chain solves).

Tolerances. The exact quantities come from LU solves of ``I - c P_pi`` (c <= gamma <= 0.99), whose
condition number is at most (1 + c)/(1 - c) <= 200, so rounding errors are ~1e-13 relative to the
natural scale of each quantity; 1e-9 relative leaves four orders of magnitude of margin and is
still many orders below any modelling error (a wrong coefficient changes results at the percent
level).
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import brute_force as bf
from strategies import alphas, gammas, mdp_and_policy
from tabular_mdps import (FiniteMDP, LogLinearPolicy, SoftmaxPolicy, els_constants,
                          policy_gradient, random_mdp, state_action_kernel)
from upg_theory import exact_moments as em

# Relative tolerance of exact-vs-exact comparisons; see the module docstring.
EXACT_RTOL = 1e-9


# ----------------------------------------------------------------------------------- helpers
def gradient_scale(mdp: FiniteMDP, policy) -> float:
    """``r_max G / (1-gamma)^2`` with ``G^2 = max_s E||psi||^2``: bounds ||G|| (eq. 5).

    The natural size of the means; tolerances are relative to it so that a (near-)zero gradient
    does not make them meaningless.
    """
    G2, _ = els_constants(policy)
    return max(mdp.r_max * math.sqrt(G2) / (1.0 - mdp.gamma) ** 2, 1e-300)


def second_scale(mdp: FiniteMDP, policy, alpha: float) -> float:
    """``r_max^2 G^2 / (1-gamma^(1+alpha)) (1-gamma)^3``: the size of the E||g||^2 values."""
    G2, _ = els_constants(policy)
    return max(mdp.r_max ** 2 * G2 / ((1.0 - mdp.gamma) ** 3 * (1.0 - mdp.gamma ** (1 + alpha))),
               1e-300)


def policy_from(seed: int, S: int, A: int, scale: float = 1.0) -> SoftmaxPolicy:
    return SoftmaxPolicy(scale * np.random.default_rng(seed).standard_normal((S, A)))


def one_hot(policy: SoftmaxPolicy) -> LogLinearPolicy:
    """The same policy as a log-linear policy with one-hot features (d = S*A)."""
    S, A = policy.n_states, policy.n_actions
    return LogLinearPolicy(np.eye(S * A).reshape(S, A, S * A), policy.theta)


def random_features_policy(seed: int, S: int, A: int, d: int = 3) -> LogLinearPolicy:
    rng = np.random.default_rng(seed)
    return LogLinearPolicy(rng.standard_normal((S, A, d)), rng.standard_normal(d))


ALL_FAMILIES = [
    ("alpha_ugpomdp", lambda mdp, pol, a: em.alpha_ugpomdp_moments(mdp, pol, a)),
    ("alpha_qpgt", lambda mdp, pol, a: em.alpha_qpgt_moments(mdp, pol, a)),
    ("gpomdp", lambda mdp, pol, a: em.gpomdp_moments(mdp, pol, 6)),
    ("reinforce", lambda mdp, pol, a: em.reinforce_moments(mdp, pol, 6)),
]


def assert_moments_close(m1: em.Moments, m2: em.Moments, mean_scale: float, second_scale_: float,
                         length_rtol: float = 1e-15):
    # Means and second moments: EXACT_RTOL of their natural scale (module docstring). The expected
    # lengths are closed forms of (gamma, alpha) alone (no solve), identical in both computations up
    # to the last rounding, hence 1e-15 (~4 ulp) by default.
    assert np.linalg.norm(m1.mean - m2.mean) <= EXACT_RTOL * mean_scale
    assert abs(m1.second_moment - m2.second_moment) <= EXACT_RTOL * second_scale_
    assert m1.expected_length == pytest.approx(m2.expected_length, rel=length_rtol)


def assert_unbiased(m: em.Moments, mdp: FiniteMDP, policy):
    """``||E g - G|| <= 1e-9 * r_max G / (1-gamma)^2`` with G from tabular_mdps (eq. 5)."""
    G = policy_gradient(mdp, policy)
    assert np.linalg.norm(m.mean - G) <= EXACT_RTOL * gradient_scale(mdp, policy)


# ------------------------------------------------------------------------ Lemmas 1 and 2: means
@given(mdp_and_policy())
def test_lemma1_ugpomdp_is_unbiased(mp):
    mdp, pol = mp
    assert_unbiased(em.ugpomdp_moments(mdp, pol), mdp, pol)


@given(mdp_and_policy())
def test_lemma1_qpgt_is_unbiased(mp):
    mdp, pol = mp
    assert_unbiased(em.qpgt_moments(mdp, pol), mdp, pol)


@given(mdp_and_policy(), alphas)
def test_lemma2_alpha_ugpomdp_is_unbiased(mp, alpha):
    mdp, pol = mp
    assert_unbiased(em.alpha_ugpomdp_moments(mdp, pol, alpha), mdp, pol)


@given(mdp_and_policy(), alphas)
def test_lemma2_alpha_qpgt_is_unbiased(mp, alpha):
    mdp, pol = mp
    assert_unbiased(em.alpha_qpgt_moments(mdp, pol, alpha), mdp, pol)


@given(mdp_and_policy())
def test_rpg_is_unbiased(mp):
    mdp, pol = mp
    assert_unbiased(em.rpg_moments(mdp, pol), mdp, pol)


@given(st.integers(0, 2 ** 32 - 1), alphas)
def test_lemma2_holds_for_log_linear_policies_with_random_features(seed, alpha):
    mdp = random_mdp(4, 3, gamma=0.9, rng=seed)
    pol = random_features_policy(seed, 4, 3, d=5)
    assert_unbiased(em.alpha_ugpomdp_moments(mdp, pol, alpha), mdp, pol)
    assert_unbiased(em.alpha_qpgt_moments(mdp, pol, alpha), mdp, pol)


def test_unbiasedness_criterion_detects_truncation_bias():
    """Power check: the Lemma tests' criterion rejects GPOMDP with a short horizon."""
    for seed in range(5):
        mdp = random_mdp(4, 3, gamma=0.9, rng=seed)
        pol = policy_from(seed, 4, 3)
        m = em.gpomdp_moments(mdp, pol, 5)
        G = policy_gradient(mdp, pol)
        assert np.linalg.norm(m.mean - G) > 1e3 * EXACT_RTOL * gradient_scale(mdp, pol)


def test_moments_carry_the_exact_gradient():
    """``Moments.gradient`` is tabular_mdps' G (eq. 5) and ``bias`` is ``mean - G``, bit for bit."""
    mdp = random_mdp(4, 3, gamma=0.8, rng=3)
    pol = policy_from(3, 4, 3)
    G = policy_gradient(mdp, pol)
    for _, fn in ALL_FAMILIES:
        m = fn(mdp, pol, 0.3)
        np.testing.assert_array_equal(m.gradient, G)
        np.testing.assert_array_equal(m.bias, m.mean - G)


# --------------------------------------------------------- alpha = 0 members and RPG = alpha 1/2
@given(gammas)
def test_alpha_zero_horizon_constants_are_exactly_those_of_ugpomdp_and_qpgt(gamma):
    """alpha = 0: reward discount 1 and continuation gamma, bit for bit (eqs. 11, 9)."""
    hz = em.geometric_horizon(gamma, 0.0)
    assert hz.beta == 1.0 and hz.p == gamma and hz.c == gamma
    assert hz.one_minus_p == 1.0 - gamma


@given(mdp_and_policy())
def test_alpha_zero_reproduces_the_alpha_zero_members_exactly(mp):
    mdp, pol = mp
    for fam, member in [(em.alpha_ugpomdp_moments, em.ugpomdp_moments),
                        (em.alpha_qpgt_moments, em.qpgt_moments)]:
        a, b = fam(mdp, pol, 0.0), member(mdp, pol)
        np.testing.assert_array_equal(a.mean, b.mean)
        assert a.second_moment == b.second_moment and a.expected_length == b.expected_length


@given(gammas)
def test_rpg_is_alpha_qpgt_with_alpha_one_half(gamma):
    """RPG: horizon Geom(1 - sqrt(gamma)) and discount sqrt(gamma) (Section 3.2)."""
    hz = em.geometric_horizon(gamma, 0.5)
    # 2 ulp: exp(0.5 log g) vs sqrt(g), both correctly rounded to within 1 ulp
    assert hz.p == pytest.approx(math.sqrt(gamma), rel=5e-16)
    assert hz.beta == pytest.approx(math.sqrt(gamma), rel=5e-16)
    mdp = random_mdp(3, 2, gamma=gamma, rng=7)
    pol = policy_from(7, 3, 2)
    a, b = em.rpg_moments(mdp, pol), em.alpha_qpgt_moments(mdp, pol, 0.5)
    np.testing.assert_array_equal(a.mean, b.mean)
    assert a.second_moment == b.second_moment


def test_rpg_second_moment_equals_sqrt_gamma_horizon_mixture():
    """RPG described directly: E||g||^2 = sum_i P(H1=i) sum_j P(H2=j) E[||psi||^2 Rj^2] / (1-g)^2

    with ``P(H2 = j) = (1 - sqrt g) sqrt(g)^(j-1)`` and ``R_j`` the sqrt(g)-discounted j-step return,
    computed by summing the horizon laws (independent of the killed-chain solve).
    """
    for seed in range(3):
        mdp = random_mdp(4, 2, gamma=0.8, rng=seed)
        pol = policy_from(seed, 4, 2)
        expected = qpgt_mixture_second_moment(mdp, pol, math.sqrt(mdp.gamma), math.sqrt(mdp.gamma))
        got = em.rpg_moments(mdp, pol).second_moment
        assert got == pytest.approx(expected, rel=EXACT_RTOL)


# -------------------------------------------------------------------- horizon-mixture identities
def qpgt_mixture_second_moment(mdp, pol, beta: float, p: float, n_terms: int = 3000) -> float:
    """``E||g||^2`` of alpha-QPGT by summing over H1 and H2 with plain matrix-vector products."""
    g = mdp.gamma
    T = bf._pair_kernel(mdp, pol)
    mu = (mdp.rho[:, None] * pol.probs).ravel()
    occ = np.zeros_like(mu)
    for i in range(n_terms):                       # P(H1 = i + 1) P(X_i = x)
        occ += (1 - g) * g ** i * mu
        mu = mu @ T
    r = mdp.r.ravel()
    R1 = np.zeros_like(r)
    R2 = np.zeros_like(r)
    mix = np.zeros_like(r)
    for j in range(1, n_terms + 1):                # j-step return moments, discount beta
        R1, R2 = r + beta * T @ R1, r * r + 2 * beta * r * (T @ R1) + beta ** 2 * (T @ R2)
        mix += (1 - p) * p ** (j - 1) * R2
    sq = np.einsum("sad,sad->sa", pol.scores, pol.scores).ravel()
    return float(occ @ (sq * mix)) / (1 - g) ** 2


@pytest.mark.parametrize("gamma,alpha", [(0.5, 0.0), (0.9, 0.0), (0.9, 0.4), (0.7, 0.8)])
def test_alpha_ugpomdp_is_the_horizon_mixture_of_fixed_horizon_gpomdp(gamma, alpha):
    """E[g] and E||g||^2 of eq. (12) equal sum_k P(H=k) of GPOMDP(discount gamma^alpha, horizon k).

    Mixture truncated at K terms: the neglected mass p^K K^3 is below 1e-30 for these (gamma, alpha).
    """
    p, beta = gamma ** (1 - alpha), gamma ** alpha
    K = int(math.ceil(80 / -math.log(p)))
    for seed in range(2):
        mdp = random_mdp(4, 3, gamma=gamma, rng=seed)
        pol = policy_from(seed, 4, 3)
        means, second = em.gpomdp_moments_by_horizon(mdp, pol, K, discount=beta)
        w = (1 - p) * p ** np.arange(K)            # P(H = k), k = 1..K
        m = em.alpha_ugpomdp_moments(mdp, pol, alpha)
        assert np.linalg.norm(m.mean - w @ means[1:]) <= EXACT_RTOL * gradient_scale(mdp, pol)
        assert m.second_moment == pytest.approx(w @ second[1:], rel=EXACT_RTOL)


@pytest.mark.parametrize("gamma,alpha", [(0.5, 0.0), (0.9, 0.0), (0.9, 0.5), (0.6, 0.9)])
def test_alpha_qpgt_is_the_horizon_mixture_of_fixed_horizon_returns(gamma, alpha):
    p, beta = gamma ** (1 - alpha), gamma ** alpha
    n = int(math.ceil(80 / -math.log(max(p, gamma))))
    for seed in range(2):
        mdp = random_mdp(3, 3, gamma=gamma, rng=10 + seed)
        pol = policy_from(seed, 3, 3)
        expected = qpgt_mixture_second_moment(mdp, pol, beta, p, n_terms=n)
        got = em.alpha_qpgt_moments(mdp, pol, alpha).second_moment
        assert got == pytest.approx(expected, rel=EXACT_RTOL)


# ------------------------------------------------ state-level reduction vs pair-level resolvents
def pair_level_alpha_ugpomdp(mdp, pol, alpha):
    """Recursions (2.3)-(2.8) of docs/derivations.md with (S*A, d) unknowns, np.linalg.solve."""
    g = mdp.gamma
    beta, p = g ** alpha, g ** (1 - alpha)
    c = p * beta ** 2
    S, A = mdp.n_states, mdp.n_actions
    K = state_action_kernel(mdp, pol.probs)
    K = K.toarray() if hasattr(K, "toarray") else K
    I = np.eye(S * A)
    psi = pol.scores.reshape(S * A, -1)
    r = mdp.r.ravel()
    mR = np.linalg.solve(I - p * beta * K, r)
    mg = np.linalg.solve(I - p * beta * K, psi * mR[:, None])
    ER2 = np.linalg.solve(I - c * K, r ** 2 + 2 * p * beta * r * (K @ mR))
    EgR = np.linalg.solve(I - c * K, psi * ER2[:, None] + p * beta * r[:, None] * (K @ mg))
    rhs = (np.sum(psi ** 2, axis=1) * ER2 + 2 * p * beta * r * np.sum(psi * (K @ mg), axis=1)
           + 2 * c * np.sum(psi * (K @ EgR), axis=1))
    Eg2 = np.linalg.solve(I - c * K, rhs)
    mu0 = (mdp.rho[:, None] * pol.probs).ravel()
    return mu0 @ mg, float(mu0 @ Eg2)


def pair_level_gpomdp(mdp, pol, H):
    """Section 4 recursion with (S*A, d) unknowns and the pair kernel (no state-level algebra)."""
    g = mdp.gamma
    S, A = mdp.n_states, mdp.n_actions
    K = state_action_kernel(mdp, pol.probs)
    K = K.toarray() if hasattr(K, "toarray") else K
    psi = pol.scores.reshape(S * A, -1)
    r = mdp.r.ravel()
    sq = np.sum(psi ** 2, axis=1)
    mR, U, Z = (np.zeros(S * A) for _ in range(3))
    mg, Y = np.zeros_like(psi), np.zeros_like(psi)
    for _ in range(H):
        Kmg, KY = K @ mg, K @ Y
        Z = sq * (r * r + 2 * g * r * (K @ mR) + g * g * (K @ U)) + 2 * g * r * np.sum(psi * Kmg, 1) \
            + 2 * g * g * np.sum(psi * KY, 1) + g * g * (K @ Z)
        U_new = r * r + 2 * g * r * (K @ mR) + g * g * (K @ U)
        mR_new = r + g * (K @ mR)
        Y = psi * U_new[:, None] + g * r[:, None] * Kmg + g * g * KY
        mg = psi * mR_new[:, None] + g * Kmg
        mR, U = mR_new, U_new
    mu0 = (mdp.rho[:, None] * pol.probs).ravel()
    return mu0 @ mg, float(mu0 @ Z)


@given(mdp_and_policy(max_states=5, max_actions=3), alphas)
def test_state_level_solves_equal_pair_level_resolvents(mp, alpha):
    """Push-through identity and the tabular selected-entries formula (2.10) vs (2.3)-(2.8)."""
    mdp, pol = mp
    mean, second = pair_level_alpha_ugpomdp(mdp, pol, alpha)
    m = em.alpha_ugpomdp_moments(mdp, pol, alpha)
    assert np.linalg.norm(m.mean - mean) <= EXACT_RTOL * gradient_scale(mdp, pol)
    assert abs(m.second_moment - second) <= EXACT_RTOL * second_scale(mdp, pol, alpha)


@given(mdp_and_policy(max_states=5, max_actions=3), st.integers(1, 12))
def test_state_level_recursion_equals_pair_level_recursion(mp, H):
    mdp, pol = mp
    mean, second = pair_level_gpomdp(mdp, pol, H)
    m = em.gpomdp_moments(mdp, pol, H)
    assert np.linalg.norm(m.mean - mean) <= EXACT_RTOL * gradient_scale(mdp, pol)
    assert abs(m.second_moment - second) <= EXACT_RTOL * second_scale(mdp, pol, 0.0)


# -------------------------------------------------------------------------- truncation bias
def truncation_bias_bound(mdp, pol, H):
    """Eq. (5.1) of docs/derivations.md: r_max G gamma^H (sqrt(H+1)/(1-g) + g/(2 sqrt(H+1)(1-g)^2))."""
    g = mdp.gamma
    G = math.sqrt(els_constants(pol)[0])
    return mdp.r_max * G * g ** H * (math.sqrt(H + 1) / (1 - g)
                                     + g / (2 * math.sqrt(H + 1) * (1 - g) ** 2))


@given(mdp_and_policy(), st.integers(1, 40))
def test_truncated_gpomdp_and_reinforce_bias_is_below_gamma_power_bound(mp, H):
    mdp, pol = mp
    bound = truncation_bias_bound(mdp, pol, H)
    # rounding of the recursion and of G: a few hundred ulps of the gradient scale
    slack = 1e-12 * gradient_scale(mdp, pol)
    for m in (em.gpomdp_moments(mdp, pol, H), em.reinforce_moments(mdp, pol, H)):
        assert np.linalg.norm(m.bias) <= bound + slack


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("branching", [None, 2])
def test_truncation_bias_is_nonzero_and_its_ratio_tends_to_gamma(seed, branching):
    """bias_H = -gamma^H c_inf/(1-gamma) + o(gamma^H): successive ratios approach gamma.

    gamma = 0.9, H = 40..45: the deviation from gamma decays like |lambda_2|^H (< 1e-6 here) and
    the bias (~1e-3 ||G||) is far above rounding, so 1e-4 relative is a safe tolerance.
    """
    mdp = random_mdp(5, 3, gamma=0.9, branching=branching, rng=seed)
    pol = policy_from(seed, 5, 3)
    means, _ = em.gpomdp_moments_by_horizon(mdp, pol, 46)
    G = policy_gradient(mdp, pol)
    b = np.linalg.norm(means - G, axis=1)
    assert np.all(b[1:] > 1e6 * np.finfo(float).eps * np.linalg.norm(G))   # non-zero
    ratio = b[41:46] / b[40:45]
    np.testing.assert_allclose(ratio, 0.9, rtol=1e-4)


@given(mdp_and_policy(), st.integers(1, 15))
def test_reinforce_has_the_same_mean_as_gpomdp(mp, H):
    """Future scores have zero conditional mean, so E[R Psi] = E[GPOMDP] (two separate recursions)."""
    mdp, pol = mp
    a, b = em.reinforce_moments(mdp, pol, H), em.gpomdp_moments(mdp, pol, H)
    assert np.linalg.norm(a.mean - b.mean) <= EXACT_RTOL * gradient_scale(mdp, pol)


def test_default_fixed_horizon_is_the_effective_horizon():
    """Default H = round(1/(1 - gamma)) = 10 at gamma = 0.9 (hand computation)."""
    mdp = random_mdp(3, 2, gamma=0.9, rng=0)
    pol = policy_from(0, 3, 2)
    assert em.gpomdp_moments(mdp, pol).expected_length == 10.0
    assert em.reinforce_moments(mdp, pol).expected_length == 10.0


# --------------------------------------------------------------------------------- brute force
TINY_SEEDS = [0, 1, 2]


def tiny(seed: int, gamma: float, features: bool = False):
    """S = 2, A = 2 with a full (Dirichlet) kernel: four branches per step."""
    mdp = random_mdp(2, 2, gamma=gamma, rng=100 + seed)
    pol = random_features_policy(seed, 2, 2, d=3) if features else policy_from(seed, 2, 2)
    return mdp, pol


def test_enumeration_probabilities_sum_to_one():
    mdp, pol = tiny(0, 0.5)
    for traj in bf.enumerate_trajectories(mdp, pol, 6):
        assert traj.prob.sum() == pytest.approx(1.0, rel=1e-13)   # 6 products of rows: ~1e-15


@pytest.mark.parametrize("seed", TINY_SEEDS)
def test_gpomdp_and_pgt_estimates_agree_trajectory_by_trajectory(seed):
    """Eq. (7) and eq. (8) are the same random variable (exchange of sums)."""
    mdp, pol = tiny(seed, 0.5)
    traj = bf.enumerate_trajectories(mdp, pol, 5)[-1]
    a = bf.gpomdp_estimate(traj.states, traj.actions, mdp, pol, 0.5)
    b = bf.pgt_estimate(traj.states, traj.actions, mdp, pol, 0.5)
    # Two orderings of the same <= 25 products of O(1) numbers (|r| <= 1, |psi| <= 2, discount 0.5):
    # rounding ~1e-15 relative; atol 1e-14 for components that cancel to ~0.
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("features", [False, True])
@pytest.mark.parametrize("seed", TINY_SEEDS)
@pytest.mark.parametrize("H", [1, 2, 4, 6])
def test_fixed_horizon_moments_match_full_enumeration(seed, H, features):
    """Exact enumeration of the 4^H trajectories; only rounding separates the two (1e-12)."""
    mdp, pol = tiny(seed, 0.5, features)
    for name, fn in [("gpomdp", em.gpomdp_moments), ("pgt", em.pgt_moments),
                     ("reinforce", em.reinforce_moments)]:
        mean, second = bf.fixed_horizon_reference(mdp, pol, H, name)
        m = fn(mdp, pol, H)
        # Sums of 4^H <= 4096 non-negative-weight terms of size O(1): ~1e-13 relative rounding at
        # worst (recursive summation); atol 1e-13 for mean components that cancel to ~0.
        np.testing.assert_allclose(m.mean, mean, rtol=1e-12, atol=1e-13)
        assert m.second_moment == pytest.approx(second, rel=1e-12)


@pytest.mark.parametrize("features", [False, True])
@pytest.mark.parametrize("seed", TINY_SEEDS)
def test_reinforce_joint_moments_match_full_enumeration(seed, features):
    mdp, pol = tiny(seed, 0.5, features)
    H = 5
    traj = bf.enumerate_trajectories(mdp, pol, H)[-1]
    s, a, w = traj.states, traj.actions, traj.prob
    R = mdp.r[s, a] @ 0.5 ** np.arange(H)
    Psi = pol.scores[s, a].sum(axis=1)
    Psi2 = np.einsum("nd,nd->n", Psi, Psi)
    jm = em.reinforce_joint_moments(mdp, pol, H)
    # 4^5 = 1024 enumerated terms of size O(1) (|R| <= 2, |Psi| <= 10): summation rounding ~1e-13
    # relative, so 1e-12 (atol 1e-13 for components that cancel) is rounding-level, not modelling.
    for k in range(3):
        assert jm["ER"][k] == pytest.approx(w @ R ** k, rel=1e-12)
        np.testing.assert_allclose(jm["ERPsi"][k], (w * R ** k) @ Psi, rtol=1e-12, atol=1e-13)
        assert jm["ERPsi2"][k] == pytest.approx(w @ (R ** k * Psi2), rel=1e-12)


def assert_within_enumeration_bounds(m: em.Moments, ref: bf.Reference, informative: float = 2e-3):
    """Partial sums of non-negative terms: ref <= E||g||^2 <= ref + tail; mean within its tail.

    Slack 1e-12 absolute covers the rounding of ~1e6 enumerated terms of size <= 1. The bound
    must also be informative: below ``informative`` times the value being checked.
    """
    assert ref.second_moment - 1e-12 <= m.second_moment <= ref.second_moment + ref.tail_second_bound
    assert np.linalg.norm(m.mean - ref.mean) <= ref.tail_mean_bound + 1e-12
    assert ref.tail_second_bound < informative * m.second_moment


# Small continuation probabilities p = gamma^(1-alpha), so that P(H > D) D^3 is small at D = 9.
GEOMETRIC_CASES = [(0.2, 0.0), (0.1, 0.5), (0.15, 0.3)]


@pytest.fixture(scope="module")
def tiny_trajectories():
    cache = {}

    def get(seed, gamma, depth):
        key = (seed, gamma, depth)
        if key not in cache:
            mdp, pol = tiny(seed, gamma)
            cache[key] = (mdp, pol, bf.enumerate_trajectories(mdp, pol, depth))
        return cache[key]

    return get


@pytest.mark.parametrize("gamma,alpha", GEOMETRIC_CASES)
@pytest.mark.parametrize("seed", TINY_SEEDS[:2])
def test_alpha_ugpomdp_matches_enumeration_within_tail_bound(tiny_trajectories, seed, gamma, alpha):
    depth = 9
    mdp, pol, trajs = tiny_trajectories(seed, gamma, depth)
    ref = bf.alpha_ugpomdp_reference(mdp, pol, alpha, depth, trajs)
    assert_within_enumeration_bounds(em.alpha_ugpomdp_moments(mdp, pol, alpha), ref)


@pytest.mark.parametrize("gamma,alpha", GEOMETRIC_CASES)
@pytest.mark.parametrize("seed", TINY_SEEDS[:2])
def test_alpha_qpgt_matches_enumeration_within_tail_bound(tiny_trajectories, seed, gamma, alpha):
    depth = 8
    mdp, pol, trajs = tiny_trajectories(seed, gamma, 9)
    ref = bf.alpha_qpgt_reference(mdp, pol, alpha, depth, trajs[:depth])
    assert_within_enumeration_bounds(em.alpha_qpgt_moments(mdp, pol, alpha), ref)


def test_enumeration_bounds_reject_a_wrong_second_moment(tiny_trajectories):
    """Power check: the same criterion rejects alpha-UGPOMDP moments computed for a wrong alpha,
    and Q-PGT moments offered as UGPOMDP moments (same mean, different second moment)."""
    mdp, pol, trajs = tiny_trajectories(0, 0.2, 9)
    ref = bf.alpha_ugpomdp_reference(mdp, pol, 0.0, 9, trajs)
    wrong = em.alpha_ugpomdp_moments(mdp, pol, 0.05)
    other = em.alpha_qpgt_moments(mdp, pol, 0.0)
    for m in (wrong, other):
        with pytest.raises(AssertionError):
            assert_within_enumeration_bounds(m, ref)


@pytest.mark.slow
@pytest.mark.parametrize("gamma,alpha", [(0.35, 0.0), (0.2, 0.6)])
def test_geometric_estimators_match_deep_enumeration(gamma, alpha):
    """Larger continuation probabilities: the crude tail bounds allow ~1% here."""
    depth = 11
    mdp, pol = tiny(0, gamma)
    trajs = bf.enumerate_trajectories(mdp, pol, depth)
    ref = bf.alpha_ugpomdp_reference(mdp, pol, alpha, depth, trajs)
    # informative = 2e-2: at depth 11 with p = 0.35 the tail bound P(H > D) D^3 is ~1% of E||g||^2.
    assert_within_enumeration_bounds(em.alpha_ugpomdp_moments(mdp, pol, alpha), ref, 2e-2)
    ref = bf.alpha_qpgt_reference(mdp, pol, alpha, 10, trajs[:10])
    assert_within_enumeration_bounds(em.alpha_qpgt_moments(mdp, pol, alpha), ref, 2e-2)


# ------------------------------------------------------------------------------------ lengths
@given(gammas, alphas)
def test_expected_lengths_equal_the_horizon_laws(gamma, alpha):
    """E[H] and E[H1 + H2 - 1] summed from the pmfs P(H = k) = (1-p) p^(k-1) (Lemmas 1-2).

    Summed to K with p^K K < 1e-15 (checked), so the neglected tail of E[H] is below 1e-15 / (1-p);
    float sums of at most ~1e5 positive terms are accurate to ~1e-13 relative, hence 1e-11.
    """
    p = gamma ** (1 - alpha)
    K = int(40.0 / -math.log(max(p, gamma))) + 10
    k = np.arange(1, K + 1, dtype=float)
    pmf = lambda q: (1 - q) * q ** (k - 1)
    assert pmf(p)[-1] * k[-1] < 1e-15 and pmf(gamma)[-1] * k[-1] < 1e-15
    EH = float(np.sum(k * pmf(p)))
    EH1 = float(np.sum(k * pmf(gamma)))
    mdp = random_mdp(2, 2, gamma=gamma, rng=0)
    pol = policy_from(0, 2, 2)
    assert em.alpha_ugpomdp_moments(mdp, pol, alpha).expected_length == pytest.approx(EH, rel=1e-11)
    assert em.alpha_qpgt_moments(mdp, pol, alpha).expected_length == pytest.approx(EH1 + EH - 1,
                                                                                   rel=1e-11)
    assert em.gpomdp_moments(mdp, pol, 7).expected_length == 7.0
    assert em.reinforce_moments(mdp, pol, 3).expected_length == 3.0


def test_expected_horizon_has_no_cancellation_as_alpha_tends_to_one():
    """1/(1 - gamma^(1-alpha)) against 50-digit mpmath at alpha = 1 - 1e-9 (naive 1 - p loses ~9
    digits there; expm1 keeps ~15, so 1e-12 relative is a meaningful tolerance)."""
    for gamma in (0.5, 0.9, 0.999):
        alpha = 1 - 1e-9
        with mpmath.workdps(50):
            exact = 1 / (1 - mpmath.mpf(gamma) ** (1 - mpmath.mpf(alpha)))
        assert em.geometric_horizon(gamma, alpha).expected_horizon == pytest.approx(float(exact),
                                                                                    rel=1e-12)


# ------------------------------------------------------------------------------------- batches
@given(mdp_and_policy(), alphas, st.integers(1, 1000))
def test_batch_second_moment_is_eq32(mp, alpha, m):
    """(1 - 1/m)||G||^2 + E||g||^2/m with G from tabular_mdps, for the unbiased estimators."""
    mdp, pol = mp
    G = policy_gradient(mdp, pol)
    for mom in (em.alpha_ugpomdp_moments(mdp, pol, alpha), em.alpha_qpgt_moments(mdp, pol, alpha)):
        expected = (1 - 1 / m) * (G @ G) + mom.second_moment / m
        # the means agree with G to 1e-9 of the gradient scale, hence ||mean||^2 to 2e-9 of scale^2
        assert mom.batch_second_moment(m) == pytest.approx(
            expected, rel=1e-12, abs=3 * EXACT_RTOL * gradient_scale(mdp, pol) ** 2)
        # Same float expression on both sides; they differ only where the property clips a
        # rounding-negative difference to 0, i.e. when the variance is ~0 (deterministic g, e.g.
        # A = 1), where the clipped amount is a few ulps of tiny numbers: abs 1e-12.
        assert mom.variance == pytest.approx(mom.second_moment - mom.mean @ mom.mean, abs=1e-12)


def test_batch_of_a_biased_estimator_keeps_its_squared_mean():
    mdp = random_mdp(3, 2, gamma=0.9, rng=1)
    pol = policy_from(1, 3, 2)
    mom = em.gpomdp_moments(mdp, pol, 3)
    # Closed form (eq. 32 with the bias kept) of the same three numbers: a handful of roundings,
    # so 1e-14 relative (~50 ulp) is rounding-level.
    for m in (1, 2, 10):
        expected = mom.mean @ mom.mean + (mom.second_moment - mom.mean @ mom.mean) / m
        assert mom.batch_second_moment(m) == pytest.approx(expected, rel=1e-14)
    assert mom.batch_second_moment(1) == pytest.approx(mom.second_moment, rel=1e-14)


@pytest.mark.parametrize("m", [0, -1, 2.5, True, "3"])
def test_batch_size_must_be_a_positive_integer(m):
    mom = em.Moments(mean=np.zeros(2), second_moment=1.0, expected_length=1.0)
    with pytest.raises(ValueError, match="m is"):
        mom.batch_second_moment(m)


def test_bias_needs_a_gradient():
    mom = em.Moments(mean=np.zeros(2), second_moment=1.0, expected_length=1.0)
    with pytest.raises(ValueError, match="gradient"):
        mom.bias


# ------------------------------------------------------------- policies and sparse kernels
@given(mdp_and_policy(max_states=5, max_actions=3), alphas)
def test_one_hot_log_linear_policy_gives_the_tabular_moments(mp, alpha):
    """The log-linear path (d right-hand sides) against the tabular selected-entries path."""
    mdp, pol = mp
    ll = one_hot(pol)
    for _, fn in ALL_FAMILIES:
        assert_moments_close(fn(mdp, ll, alpha), fn(mdp, pol, alpha), gradient_scale(mdp, pol),
                             second_scale(mdp, pol, alpha))


@settings(max_examples=12)   # 8 estimator evaluations per example; the kernels' storage is the
@given(mdp_and_policy(max_states=5, max_actions=3), alphas)   # only difference being checked
def test_sparse_mdp_gives_the_dense_moments(mp, alpha):
    mdp, pol = mp
    sparse = mdp.to_sparse()
    feat = random_features_policy(1, mdp.n_states, mdp.n_actions, d=4)
    for policy in (pol, feat):
        for _, fn in ALL_FAMILIES:
            assert_moments_close(fn(sparse, policy, alpha), fn(mdp, policy, alpha),
                                 gradient_scale(mdp, policy), second_scale(mdp, policy, alpha))


@pytest.mark.parametrize("sparse", [False, True])
def test_chunked_parameter_columns_give_the_same_moments(monkeypatch, sparse):
    """Force many chunks (a few columns each) and compare with the single-chunk result."""
    mdp = random_mdp(7, 3, gamma=0.9, branching=3, rng=5)
    mdp = mdp.to_sparse() if sparse else mdp
    pols = [policy_from(5, 7, 3), random_features_policy(5, 7, 3, d=6)]
    whole = [[fn(mdp, p, 0.3) for _, fn in ALL_FAMILIES] for p in pols]
    monkeypatch.setattr(em, "CHUNK_ENTRIES", 15)
    for p, ref in zip(pols, whole):
        for (_, fn), r in zip(ALL_FAMILIES, ref):
            assert_moments_close(fn(mdp, p, 0.3), r, gradient_scale(mdp, p),
                                 second_scale(mdp, p, 0.3))


@pytest.mark.slow
def test_moderately_large_sparse_mdp_matches_dense():
    mdp = random_mdp(600, 3, gamma=0.95, branching=4, rng=0)
    pol = policy_from(0, 600, 3)
    for _, fn in ALL_FAMILIES[:2]:
        assert_moments_close(fn(mdp.to_sparse(), pol, 0.2), fn(mdp, pol, 0.2),
                             gradient_scale(mdp, pol), second_scale(mdp, pol, 0.2))


# -------------------------------------------------------------------------------------- edges
def test_gamma_0999_is_finite_and_unbiased():
    mdp = random_mdp(5, 3, gamma=0.999, rng=2)
    pol = policy_from(2, 5, 3)
    for alpha in (0.0, 0.5):
        for m in (em.alpha_ugpomdp_moments(mdp, pol, alpha), em.alpha_qpgt_moments(mdp, pol, alpha)):
            assert np.all(np.isfinite(m.mean)) and math.isfinite(m.second_moment)
            assert m.second_moment >= m.mean @ m.mean
            assert_unbiased(m, mdp, pol)
    m = em.gpomdp_moments(mdp, pol)          # H = 1000
    assert math.isfinite(m.second_moment) and np.all(np.isfinite(m.bias))


@given(mdp_and_policy())
def test_alpha_tending_to_zero_is_continuous(mp):
    """alpha = 1e-12 vs 0: d/dalpha of the moments is O(|log gamma|) times their scale, so the
    difference is ~1e-12 relative; 1e-9 is the usual exact tolerance."""
    mdp, pol = mp
    for fn in (em.alpha_ugpomdp_moments, em.alpha_qpgt_moments):
        a, b = fn(mdp, pol, 1e-12), fn(mdp, pol, 0.0)
        # E[H] = 1/(1 - gamma^(1-alpha)) moves by alpha |log gamma| gamma/(1-gamma)^2 ~ 1e-12 relative
        assert_moments_close(a, b, gradient_scale(mdp, pol), second_scale(mdp, pol, 0.0),
                             length_rtol=EXACT_RTOL)


def test_gamma_zero_reduces_to_one_step():
    """gamma = 0: H = 1, g = r_0 psi_0 for every estimator, E||g||^2 = sum mu0 r^2 ||psi||^2."""
    base = random_mdp(3, 2, rng=0)
    mdp = FiniteMDP(base.P, base.r, base.rho, 0.0)
    pol = policy_from(0, 3, 2)
    mu0 = mdp.rho[:, None] * pol.probs
    sq = np.einsum("sad,sad->sa", pol.scores, pol.scores)
    expected_second = float(np.sum(mu0 * mdp.r ** 2 * sq))
    expected_mean = np.einsum("sa,sad->d", mu0 * mdp.r, pol.scores)
    for alpha in (0.0, 0.5):
        for m in (em.alpha_ugpomdp_moments(mdp, pol, alpha), em.alpha_qpgt_moments(mdp, pol, alpha),
                  em.gpomdp_moments(mdp, pol, 1), em.reinforce_moments(mdp, pol, 1)):
            # gamma = 0: the solves are with I - 0*P = I, so only the summation over 6 pairs rounds
            # (~1e-16); 1e-13 relative, atol 1e-15 for mean components that cancel to ~0.
            assert m.second_moment == pytest.approx(expected_second, rel=1e-13)
            np.testing.assert_allclose(m.mean, expected_mean, rtol=1e-13, atol=1e-15)
            assert m.expected_length == 1.0


def test_negative_rewards_give_the_mirrored_mean_and_same_second_moment():
    """r -> -r flips every estimate's sign: mean -> -mean, E||g||^2 unchanged (any reward sign)."""
    mdp = random_mdp(4, 3, gamma=0.95, rng=4)
    neg = FiniteMDP(mdp.P, -mdp.r, mdp.rho, mdp.gamma)
    pol = policy_from(4, 4, 3)
    for _, fn in ALL_FAMILIES:
        a, b = fn(mdp, pol, 0.4), fn(neg, pol, 0.4)
        # Negation commutes with IEEE rounding, so the two runs differ by at most reordering in
        # BLAS (~1e-15 relative); 1e-12 leaves margin; atol 1e-14 for components near 0.
        np.testing.assert_allclose(a.mean, -b.mean, rtol=1e-12, atol=1e-14)
        assert a.second_moment == pytest.approx(b.second_moment, rel=1e-12)


# ------------------------------------------------------------------------------------- inputs
@pytest.mark.parametrize("alpha", [-0.1, 1.0, 1.5, float("nan"), True, "x"])
def test_alpha_outside_unit_interval_is_rejected(alpha):
    mdp = random_mdp(2, 2, rng=0)
    pol = policy_from(0, 2, 2)
    for fn in (em.alpha_ugpomdp_moments, em.alpha_qpgt_moments):
        with pytest.raises(ValueError, match="alpha"):
            fn(mdp, pol, alpha)


@pytest.mark.parametrize("horizon", [0, -3, 2.5, True])
def test_invalid_horizon_is_rejected(horizon):
    mdp = random_mdp(2, 2, rng=0)
    pol = policy_from(0, 2, 2)
    for fn in (em.gpomdp_moments, em.reinforce_moments):
        with pytest.raises(ValueError, match="horizon"):
            fn(mdp, pol, horizon)


def test_policy_of_the_wrong_size_is_rejected():
    mdp = random_mdp(3, 2, rng=0)
    pol = policy_from(0, 2, 2)
    for _, fn in ALL_FAMILIES:
        with pytest.raises(ValueError, match="policy"):
            fn(mdp, pol, 0.0)


def test_discount_outside_unit_interval_is_rejected():
    mdp = random_mdp(2, 2, rng=0)
    with pytest.raises(ValueError, match="discount"):
        em.gpomdp_moments_by_horizon(mdp, policy_from(0, 2, 2), 3, discount=1.5)


# ------------------------------------------------------- long fixed horizons (O(H) memory, FFT)
def pair_level_gpomdp_discounted(mdp, pol, H, delta):
    """:func:`pair_level_gpomdp` with a reward discount ``delta`` (1 allowed): Section 4 at the pair
    level with (S*A, d) unknowns; returns the means (H+1, d) and second moments (H+1,)."""
    S, A = mdp.n_states, mdp.n_actions
    K = state_action_kernel(mdp, pol.probs)
    K = K.toarray() if hasattr(K, "toarray") else K
    psi = pol.scores.reshape(S * A, -1)
    r = mdp.r.ravel()
    sq = np.sum(psi ** 2, axis=1)
    mu0 = (mdp.rho[:, None] * pol.probs).ravel()
    mR, U, Z = (np.zeros(S * A) for _ in range(3))
    mg, Y = np.zeros_like(psi), np.zeros_like(psi)
    means, second = [np.zeros(psi.shape[1])], [0.0]
    for _ in range(H):
        Kmg, KY = K @ mg, K @ Y
        U_new = r * r + 2 * delta * r * (K @ mR) + delta ** 2 * (K @ U)
        Z = sq * U_new + 2 * delta * r * np.sum(psi * Kmg, 1) + 2 * delta ** 2 * np.sum(psi * KY, 1) \
            + delta ** 2 * (K @ Z)
        mR_new = r + delta * (K @ mR)
        Y = psi * U_new[:, None] + delta * r[:, None] * Kmg + delta ** 2 * KY
        mg = psi * mR_new[:, None] + delta * Kmg
        mR, U = mR_new, U_new
        means.append(mu0 @ mg)
        second.append(float(mu0 @ Z))
    return np.array(means), np.array(second)


@pytest.mark.parametrize("delta", [None, 1.0])
@pytest.mark.parametrize("seed,branching", [(0, None), (1, 2)])
def test_long_horizon_lag_sums_by_fft_equal_the_pair_level_recursion(seed, branching, delta):
    """H = 400 > DIRECT_LAG_SUM_MAX: the FFT lag sums against the plain pair-level recursion, for
    every horizon 0..400, with gamma = 0.95 and with delta = 1 (returns growing like n).

    Tolerance: FFT rounding is eps log2(H) times the sum of |terms|; at delta = 1 the values grow
    like n^3 and the relative error of each is ~1e-13; 1e-10 of each row's magnitude (plus 1e-10
    of the largest for near-zero mean components) is far below any modelling error.
    """
    assert em.DIRECT_LAG_SUM_MAX < 400
    mdp = random_mdp(4, 3, gamma=0.95, branching=branching, rng=seed)
    pol = policy_from(seed, 4, 3)
    d = mdp.gamma if delta is None else delta
    means, second = em.gpomdp_moments_by_horizon(mdp, pol, 400, discount=delta)
    ref_means, ref_second = pair_level_gpomdp_discounted(mdp, pol, 400, d)
    np.testing.assert_allclose(second, ref_second, rtol=1e-10)
    scale = np.abs(ref_means).max(axis=1, keepdims=True)
    assert np.all(np.abs(means - ref_means) <= 1e-10 * scale + 1e-10 * np.abs(ref_means).max())
    for sparse in (False, True):
        m = em.gpomdp_moments(mdp.to_sparse() if sparse else mdp, pol, 400)
        if delta is None:
            assert m.second_moment == pytest.approx(ref_second[-1], rel=1e-10)
            np.testing.assert_allclose(m.mean, ref_means[-1], rtol=1e-10,
                                       atol=1e-10 * np.abs(ref_means[-1]).max())


def test_fft_lag_sums_equal_the_direct_lag_sums(monkeypatch):
    """The two ways of forming the causal convolutions agree (FFT rounding ~ eps log2 n times the
    sum of |terms|, so 1e-12 of that sum), including broadcasting and several pairs."""
    rng = np.random.default_rng(0)
    n = 700
    a1, u1 = rng.standard_normal((3, 1, n)), rng.standard_normal((3, 2, n))
    a2 = rng.standard_normal((3, 2, n)) * 0.99 ** np.arange(n)
    fft = em._lag_sums([(a1, u1), (a2, u1)])
    monkeypatch.setattr(em, "DIRECT_LAG_SUM_MAX", 10 ** 6)
    direct = em._lag_sums([(a1, u1), (a2, u1)])
    mag = em._lag_sums([(np.abs(a1), np.abs(u1)), (np.abs(a2), np.abs(u1))])
    assert np.all(np.abs(fft - direct) <= 1e-12 * mag)
    np.testing.assert_allclose(em._lag_sum_last(a2, u1), direct[..., -1] - em._lag_sums(
        [(a1, u1)])[..., -1], rtol=1e-12)


def test_reinforce_long_horizon_fft_path_equals_direct_path_and_gpomdp_mean(monkeypatch):
    """REINFORCE at H = 300: FFT lag sums vs direct lag sums (1e-11 relative: FFT rounding), and
    its mean equals GPOMDP's (two separate recursions, 1e-9 of the gradient scale)."""
    mdp = random_mdp(4, 2, gamma=0.9, rng=3)
    pol = policy_from(3, 4, 2)
    a = em.reinforce_moments(mdp, pol, 300)
    assert np.linalg.norm(a.mean - em.gpomdp_moments(mdp, pol, 300).mean) <= EXACT_RTOL * \
        gradient_scale(mdp, pol)
    monkeypatch.setattr(em, "DIRECT_LAG_SUM_MAX", 10 ** 6)
    b = em.reinforce_moments(mdp, pol, 300)
    assert a.second_moment == pytest.approx(b.second_moment, rel=1e-11)
    np.testing.assert_allclose(a.mean, b.mean, rtol=1e-11, atol=1e-11 * np.abs(b.mean).max())


def test_fixed_horizon_memory_grows_linearly_in_the_horizon():
    """H = 20000 on S*A = 6: O(H S A) arrays are ~1e6 doubles (8 MB each); the former O(H^2) lag
    tables would need H^2 S A = 2.4e9 doubles. A 300 MB peak (tracemalloc) separates the two."""
    import tracemalloc

    mdp = random_mdp(3, 2, gamma=0.99, rng=0)
    pol = policy_from(0, 3, 2)
    tracemalloc.start()
    try:
        m = em.gpomdp_moments(mdp, pol, 20000)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 300 * 2 ** 20
    assert np.isfinite(m.second_moment) and np.all(np.isfinite(m.mean))


@pytest.mark.parametrize("gamma", [0.3, 0.8])
def test_gpomdp_beyond_the_rounding_horizon_equals_the_long_horizon_recursion(gamma):
    """gpomdp_moments(H) for H past rounding_horizon(gamma) is computed at that horizon; the
    neglected terms are proven below 2^-60 of the natural scales, so the plain recursion run 200
    steps further (gpomdp_moments_by_horizon, no cutoff) agrees to rounding: 1e-13 of the scales.
    A horizon of 10^9 is then cheap (no O(H) arrays)."""
    mdp = random_mdp(4, 3, gamma=gamma, rng=6)
    pol = policy_from(6, 4, 3)
    n = em.rounding_horizon(gamma)
    means, second = em.gpomdp_moments_by_horizon(mdp, pol, n + 200)
    for H in (n + 1, n + 200, 10 ** 9):
        m = em.gpomdp_moments(mdp, pol, H)
        assert m.expected_length == float(H)
        assert abs(m.second_moment - second[min(H, n + 200)]) <= 1e-13 * second_scale(mdp, pol, 0.0)
        assert np.linalg.norm(m.mean - means[min(H, n + 200)]) <= 1e-13 * gradient_scale(mdp, pol)


def test_rounding_horizon_bound_is_met_and_minimal():
    """At n = rounding_horizon(delta) the tail bound (closed form, evaluated with mpmath to avoid
    any float underflow question) is below 2^-60, and at n - 1 it is not (so n is the smallest)."""
    for delta in (0.1, 0.5, 0.9, 0.99):
        def tail(n):
            with mpmath.workdps(30):
                d, q = mpmath.mpf(delta), 1 - mpmath.mpf(delta)
                c = max(q ** 2, 2 * q ** mpmath.mpf(1.5))
                return c * d ** n * mpmath.sqrt((n + 1) / q ** 2 + d / q ** 3)
        n = em.rounding_horizon(delta)
        assert tail(n) <= mpmath.mpf(2) ** -60 < tail(n - 1)


def test_fixed_horizons_needing_too_much_memory_are_refused_in_one_line():
    mdp = random_mdp(3, 2, gamma=0.9, rng=0)
    pol = policy_from(0, 3, 2)
    for fn in (em.reinforce_moments, em.reinforce_joint_moments,
               lambda m, p, H: em.gpomdp_moments_by_horizon(m, p, H)):
        with pytest.raises(ValueError, match=r"^horizon 1000000000000 needs about [0-9.e+]+ GiB"):
            fn(mdp, pol, 10 ** 12)
