"""Exact evaluation (Section 2.1-2.2): V, Q, J, d_rho, the gradient (5) and the Hessian.

Every expectation here is computed independently of ``tabular_mdps.evaluation``: by finite and
complex-step differences of J, by forward propagation of the state-action distribution of the
trajectory (eq. (3) and the definition of d_rho), by Bellman identities, and by hand derivation.
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import GAMMA_MAX, garnet_mdps, mdp_and_policy, policies

from tabular_mdps import (FiniteMDP, SoftmaxPolicy, chain, els_constants, evaluate, policy_gradient,
                          policy_hessian, random_mdp, resolvent, state_kernel)
import tabular_mdps.linalg as linalg_mod
from tabular_mdps.linalg import KRYLOV_RTOL


def _grad_scale(mdp) -> float:
    """``r_max / (1-gamma)^2``: the size of grad J (it is <= r_max G / (1-gamma)^2, G^2 <= 1)."""
    return max(mdp.r_max, 1e-300) / (1.0 - mdp.gamma) ** 2


# ------------------------------------------------------------------ reference computations
def _J(mdp, pol, theta):
    return evaluate(mdp, pol.with_params(theta)).J


def _propagate_state_action(mdp, pi, T):
    """``Pr(s_t = s, a_t = a)`` for t = 0..T-1 by forward propagation, shape (T, S, A)."""
    P = mdp.to_dense().P
    out = np.empty((T,) + pi.shape)
    x = mdp.rho[:, None] * pi
    for t in range(T):
        out[t] = x
        x = np.einsum("sa,sat->t", x, P)[:, None] * pi
    return out


def _finite_horizon_gradients(mdp, pol, H_max):
    """Eq. (3) truncated at horizon H, for every H = 1..H_max, computed exactly.

    ``G_H = E[sum_{t<H} gamma^t r(s_t,a_t) sum_{t'<=t} grad log pi(a_t'|s_t')]``. Forward
    propagation of the joint law ``mu_t(s,a) = Pr(s_t=s, a_t=a)`` and of the score-weighted measure
    ``nu_t(s,a) = E[1{s_t=s, a_t=a} sum_{t'<=t} psi(s_t', a_t')]`` (d-vectors):
    ``nu_{t+1}(s',a') = pi(a'|s') sum_{s,a} P(s'|s,a) nu_t(s,a) + mu_{t+1}(s',a') psi(s',a')``
    (a step either keeps the past score sum and moves, or adds the new action's score).
    Returns an array (H_max, d) whose row H-1 is G_H.
    """
    P = mdp.to_dense().P
    pi, r, g = pol.probs, mdp.r.ravel(), mdp.gamma
    S, A = pi.shape
    psi = pol.scores.reshape(S * A, -1)
    K = np.einsum("sat,tb->satb", P, pi).reshape(S * A, S * A)   # (s,a) -> (s',a') written out
    mu = (mdp.rho[:, None] * pi).ravel()
    nu = mu[:, None] * psi
    out = np.empty((H_max, psi.shape[1]))
    acc = np.zeros(psi.shape[1])
    disc = 1.0
    for t in range(H_max):
        acc = acc + disc * (r @ nu)
        out[t] = acc
        mu = K.T @ mu
        nu = K.T @ nu + mu[:, None] * psi
        disc *= g
    return out


def _tail_bound(gamma: float, H: int) -> float:
    """An upper bound on ``sum_{t>=H} gamma^t sqrt(t+1)``: the terms up to T = H + N summed
    exactly, plus the geometric bound ``term_T q / (1-q)`` on the rest, where the ratio of
    consecutive terms is at most ``q = gamma sqrt((T+2)/(T+1)) < 1`` for t >= T.

    Why it bounds the truncation error of (3): ``||G - G_H|| <= sum_{t>=H} gamma^t
    E[|r_t| ||sum_{t'<=t} psi_t'||] <= r_max sum_{t>=H} gamma^t sqrt(E||sum_{t'<=t} psi_t'||^2)``, and
    the scores are martingale differences (E[psi_t | past] = 0), so ``E||sum psi||^2 =
    sum_{t'<=t} E||psi_t'||^2 <= (t+1) G^2``. Hence ``||G - G_H|| <= r_max G tail(H)`` — a
    ``gamma^H sqrt(H) / (1-gamma)`` rate.
    """
    if gamma == 0.0:
        return 0.0
    N = int(np.ceil(80.0 / (1.0 - gamma)))
    t = np.arange(H, H + N + 1, dtype=float)
    terms = np.exp(t * np.log(gamma)) * np.sqrt(t + 1)
    T = H + N
    q = gamma * np.sqrt((T + 2) / (T + 1))
    return float(terms.sum() + terms[-1] * q / (1 - q))


def test_tail_bound_reference_agrees_with_mpmath_series():
    # the float reference used below against mpmath's extrapolated series (30 digits)
    for g, H in ((0.5, 1), (0.9, 10), (0.99, 100)):
        with mpmath.workdps(30):
            ref = float(mpmath.nsum(lambda t: mpmath.mpf(g) ** t * mpmath.sqrt(t + 1), [H, mpmath.inf]))
        assert abs(_tail_bound(g, H) - ref) <= 1e-12 * ref      # float summation of <= 8000 terms


# ------------------------------------------------------------------ value, Q, J, d_rho
@given(pair=mdp_and_policy())
def test_bellman_identities_hold_for_the_exact_evaluation(pair):
    mdp, pol = pair
    ev = evaluate(mdp, pol)
    P, pi, g = mdp.P, pol.probs, mdp.gamma
    scale = max(mdp.r_max, 1e-300) / (1 - g)          # |V|, |Q| <= r_max / (1-gamma)
    # solves are backward stable: residuals ~ cond * eps * scale, cond <= (1+g)/(1-g) <= 200
    tol = 1e-12 * scale / (1 - g)
    np.testing.assert_allclose(ev.Q, mdp.r + g * np.einsum("sat,t->sa", P, ev.V), rtol=0, atol=tol)
    np.testing.assert_allclose(ev.V, np.sum(pi * ev.Q, axis=1), rtol=0, atol=tol)
    np.testing.assert_allclose(ev.advantage, ev.Q - ev.V[:, None], rtol=0, atol=tol)
    np.testing.assert_allclose(np.sum(pi * ev.advantage, axis=1), 0.0, rtol=0, atol=tol)
    assert abs(ev.J - mdp.rho @ ev.V) <= tol
    # J = (1-gamma)^{-1} sum_{s,a} d_rho(s) pi(a|s) r(s,a) (the occupancy form of J)
    assert abs(ev.J - np.sum(ev.occupancy * mdp.r) / (1 - g)) <= tol
    # |V| <= r_max/(1-gamma) exactly; the computed V may exceed it by the solve's relative rounding
    assert np.all(np.abs(ev.V) <= scale * (1 + 1e-12))


@given(pair=mdp_and_policy())
def test_state_visitation_is_a_distribution_equal_to_discounted_propagation(pair):
    """``d_rho(s) = (1-gamma) sum_t gamma^t Pr(s_t = s)`` (Section 2.1), summed to T terms.

    With T = ceil(log(1e-15) / log(gamma)) the neglected tail is ``(1-gamma) sum_{t>=T} gamma^t
    Pr(.) <= gamma^T <= 1e-15`` per state.
    """
    mdp, pol = pair
    g = mdp.gamma
    d = evaluate(mdp, pol).state_visitation
    # non-negative and normalised up to rounding of the solve (cond <= 2/(1-gamma))
    eps = 1e-13 / (1 - g)
    assert np.all(d >= -eps)
    assert abs(d.sum() - 1.0) <= eps
    T = int(np.ceil(np.log(1e-15) / np.log(g)))
    probs = _propagate_state_action(mdp, pol.probs, T).sum(axis=2)       # (T, S)
    d_ref = (1 - g) * np.einsum("t,ts->s", g ** np.arange(T), probs)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-15 + eps)
    np.testing.assert_allclose(evaluate(mdp, pol).occupancy, d[:, None] * pol.probs, rtol=0, atol=0)


def test_gamma_zero_reduces_to_one_step_hand_derivation():
    # gamma = 0: V = r_pi, d_rho = rho, and grad J = sum_s rho(s) sum_a pi(a|s) r(s,a) psi(s,a)
    mdp = random_mdp(4, 3, gamma=0.0, rng=3)
    pol = SoftmaxPolicy(np.random.default_rng(4).standard_normal((4, 3)))
    ev = evaluate(mdp, pol)
    r_pi = np.sum(pol.probs * mdp.r, axis=1)
    # gamma = 0: the solves are with the identity, so only sums of A = 3 products of numbers <= 1
    # round (a few 1e-17); 1e-15 (1e-16 for d_rho = rho, copied through the identity solve)
    np.testing.assert_allclose(ev.V, r_pi, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ev.state_visitation, mdp.rho, rtol=0, atol=1e-16)
    # d/dtheta[s,b] sum_a pi_a r_a = pi_b (r_b - r_pi(s)), weighted by rho(s)
    hand = mdp.rho[:, None] * pol.probs * (mdp.r - r_pi[:, None])
    np.testing.assert_allclose(policy_gradient(mdp, pol), hand.ravel(), rtol=0, atol=1e-15)


# ------------------------------------------------------------------ gradient
@given(pair=mdp_and_policy())
def test_eq5_gradient_equals_central_and_complex_step_differences_of_J(pair):
    mdp, pol = pair
    theta = pol.params
    G = policy_gradient(mdp, pol)
    scale = _grad_scale(mdp)
    h_cs, h_fd = 1e-30, 1e-5 * (1 - mdp.gamma)
    cs, fd = np.empty_like(G), np.empty_like(G)
    for j in range(theta.size):
        e = np.zeros_like(theta)
        e[j] = 1.0
        cs[j] = _J(mdp, pol, theta + 1j * h_cs * e).imag / h_cs
        fd[j] = (_J(mdp, pol, theta + h_fd * e) - _J(mdp, pol, theta - h_fd * e)) / (2 * h_fd)
    # complex step: no cancellation, error = rounding of the solves (cond <= 2/(1-gamma))
    np.testing.assert_allclose(G, cs, rtol=0, atol=1e-12 * scale)
    # central difference with h = c (1-gamma), c = 1e-5: truncation h^2/6 |J'''| with
    # |J'''| <~ 6 r_max/(1-gamma)^4 gives ~1e-10 * scale; rounding eps |J| / h ~ 2e-11 * scale
    np.testing.assert_allclose(G, fd, rtol=0, atol=1e-7 * scale)


@settings(max_examples=15)
@given(pair=mdp_and_policy(max_states=4, max_actions=3))
def test_eq5_equals_finite_horizon_trajectory_form_3_with_gamma_H_gap(pair):
    """G_H (eq. (3) truncated at H, exact) -> G, with ||G - G_H|| <= r_max G tail(H) (see _tail_bound)."""
    mdp, pol = pair
    g = mdp.gamma
    G = policy_gradient(mdp, pol)
    G2, _ = els_constants(pol)
    # horizon at which the bound is below 1e-10 * scale (the bound decays like gamma^H sqrt(H))
    H_max = 1
    while _tail_bound(g, H_max) * mdp.r_max * np.sqrt(G2) > 1e-10 * _grad_scale(mdp) and H_max < 2**14:
        H_max *= 2
    G_H = _finite_horizon_gradients(mdp, pol, H_max)
    gaps = np.linalg.norm(G_H - G, axis=1)
    for H in sorted({1, 2, 5, 10, 20, 50, 100, H_max // 2, H_max} & set(range(1, H_max + 1))):
        bound = mdp.r_max * np.sqrt(G2) * _tail_bound(g, H)
        # rounding slack: each G_H sums H terms of size <= scale (1e-12 relative per term is ample)
        assert gaps[H - 1] <= bound + 1e-12 * _grad_scale(mdp) * (1 + H * (1 - g)), (H, gaps[H - 1], bound)
    # H_max was chosen so that the bound is <= 1e-10 scale; twice that allows the rounding slack
    assert gaps[-1] <= 2e-10 * _grad_scale(mdp)


def test_finite_horizon_gap_is_not_vacuous():
    """Power check of the truncation test: at short horizons the gap is real and close to the bound's
    order (a gradient that ignores the horizon — e.g. G_H computed with the wrong discount — fails)."""
    mdp = random_mdp(4, 2, gamma=0.9, rng=11)
    pol = SoftmaxPolicy(np.random.default_rng(12).standard_normal((4, 2)))
    G = policy_gradient(mdp, pol)
    G_H = _finite_horizon_gradients(mdp, pol, 200)
    gaps = np.linalg.norm(G_H - G, axis=1)
    assert gaps[4] > 1e-3 * np.linalg.norm(G)          # truncation at H = 5 visibly biased
    assert gaps[199] < 1e-6 * np.linalg.norm(G)         # 0.9^200 ~ 7e-10
    # geometric decay: the gap over 50 more steps shrinks by at least gamma^50 times a sqrt factor
    # (the gap is ~ c gamma^H up to the sqrt(H) of the bound; x10 absorbs the constant's drift
    # between H = 100 and 150 while still excluding a slower rate such as 0.92^50 / 0.9^50 ~ 3)
    assert gaps[149] <= gaps[99] * 0.9 ** 50 * np.sqrt(151) * 10
    wrong = _finite_horizon_gradients(mdp.with_gamma(0.89), pol, 200)[-1]
    assert np.linalg.norm(wrong - G) > 1e-3 * np.linalg.norm(G)


# ------------------------------------------------------------------ Hessian and Lemma 3
@settings(max_examples=15)
@given(pair=mdp_and_policy(max_states=4, max_actions=3))
def test_hessian_equals_central_differences_of_exact_gradient(pair):
    mdp, pol = pair
    theta = pol.params
    Hs = policy_hessian(mdp, pol)
    scale = mdp.r_max / (1 - mdp.gamma) ** 3             # |hess J| <= r_max (G^2+F)/(1-gamma)^2, G^2+F <= 2
    h = 1e-5 * (1 - mdp.gamma)
    fd = np.empty_like(Hs)
    for j in range(theta.size):
        e = np.zeros_like(theta)
        e[j] = h
        fd[:, j] = (policy_gradient(mdp, pol.with_params(theta + e))
                    - policy_gradient(mdp, pol.with_params(theta - e))) / (2 * h)
    np.testing.assert_allclose(Hs, Hs.T, rtol=0, atol=0)
    # as for the gradient, one derivative higher: truncation ~1e-10 and rounding ~2e-11 times scale
    np.testing.assert_allclose(Hs, fd, rtol=0, atol=1e-7 * scale)


def _lemma3_ratio(mdp, pol) -> float:
    G2, F = els_constants(pol)
    L = mdp.r_max * (G2 + F) / (1 - mdp.gamma) ** 2
    H = policy_hessian(mdp, pol)
    norm = np.linalg.norm(H, 2)
    return norm / L if L > 0 else (0.0 if norm == 0 else np.inf)


@given(pair=mdp_and_policy())
def test_lemma3_hessian_norm_is_at_most_L_with_the_policys_own_els_constants(pair):
    """Lemma 3: ``||hess J(theta)||_2 <= r_max (G^2 + F) / (1-gamma)^2``, (G^2, F) of eq. (18) at theta."""
    mdp, pol = pair
    G2, F = els_constants(pol)
    L = mdp.r_max * (G2 + F) / (1 - mdp.gamma) ** 2
    norm = np.linalg.norm(policy_hessian(mdp, pol), 2)
    # relative 1e-12: the Hessian is exact to rounding (complex step of a cancellation-free
    # gradient); absolute 1e-14 r_max/(1-gamma)^3: rounding floor of the solves, for policies so
    # deterministic that L itself is ~1e-15
    assert norm <= L * (1 + 1e-12) + 1e-14 * mdp.r_max / (1 - mdp.gamma) ** 3, \
        f"Lemma 3 violated: ||hess J|| / L = {norm / L}"


def test_lemma3_is_tight_for_a_two_armed_bandit_at_gamma_zero():
    """Hand derivation: S = 1, A = 2, gamma = 0, r = (1, -1), pi = (1-p, p). Then J = 1 - 2p,
    hess J = -2 p(1-p)(1-2p) [[1, -1], [-1, 1]] (norm 4 p(1-p)|1-2p|; with u = theta_0 - theta_1,
    p = sigmoid(-u), dJ/du = 2 p(1-p)), G^2 = F = 2 p(1-p), so
    ||hess J|| / L = |1 - 2p| -> 1 as p -> 0: Lemma 3's constant cannot be lowered in general."""
    mdp = FiniteMDP(np.ones((1, 2, 1)), [[1.0, -1.0]], [1.0], 0.0)
    for x in (0.0, 1.0, 5.0, 20.0, 35.0):
        pol = SoftmaxPolicy(np.array([[x, 0.0]]))
        p = pol.probs[0, 1]
        ratio = _lemma3_ratio(mdp, pol)
        # p down to e^-35 ~ 6e-16: the centred gradient keeps the Hessian's relative accuracy there
        assert abs(ratio - abs(1 - 2 * p)) <= 1e-12, (x, ratio, 1 - 2 * p)
        H = policy_hessian(mdp, pol)
        hand = -2 * p * (1 - p) * (1 - 2 * p) * np.array([[1.0, -1.0], [-1.0, 1.0]])
        np.testing.assert_allclose(H, hand, rtol=1e-12, atol=0)


def test_lemma3_ratio_stays_below_one_over_a_random_sweep(capsys):
    """Print the largest ||hess J||_2 / L over a fixed sweep (a check of the paper, not a tuning knob)."""
    rng = np.random.default_rng(2024)
    worst, where = 0.0, None
    for _ in range(150):
        S, A = int(rng.integers(1, 7)), int(rng.integers(2, 5))
        g = float(rng.choice([0.0, 0.1, 0.5, 0.9, 0.99]))
        mdp = random_mdp(S, A, gamma=g, rng=rng)
        scale = float(rng.choice([0.0, 0.5, 1.0, 2.0, 4.0, 8.0]))
        pol = SoftmaxPolicy(scale * rng.standard_normal((S, A)))
        ratio = _lemma3_ratio(mdp, pol)
        if ratio > worst:
            worst, where = ratio, (S, A, g, scale)
    with capsys.disabled():
        print(f"\n[Lemma 3] max ||hess J||_2 / L over 150 random (MDP, theta): {worst:.4f} "
              f"at (S, A, gamma, logit scale) = {where}")
    # 1e-12: the Hessian is exact to rounding (see the Lemma 3 property test above)
    assert worst <= 1.0 + 1e-12
    assert worst > 0.05      # the sweep is not degenerate (L is not off by orders of magnitude)


# ------------------------------------------------------------------ sparse == dense, back ends
@given(mdp=garnet_mdps(), data=st.data())
def test_sparse_and_dense_mdps_give_identical_evaluation_and_gradient(mdp, data):
    pol = data.draw(policies(mdp.n_states, mdp.n_actions))
    dense, sparse = mdp.to_dense(), mdp.to_sparse()
    a, b = evaluate(dense, pol), evaluate(sparse, pol)
    g = mdp.gamma
    # LAPACK LU vs SuperLU on the same matrix: both backward stable, cond <= 2/(1-gamma)
    tol = 1e-13 * max(mdp.r_max, 1e-300) / (1 - g) ** 2
    for name in ("V", "Q", "advantage", "state_visitation", "occupancy"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=tol, err_msg=name)
    assert abs(a.J - b.J) <= tol
    np.testing.assert_allclose(policy_gradient(dense, pol), policy_gradient(sparse, pol),
                               rtol=0, atol=tol / (1 - g))


def test_sparse_hessian_equals_dense_hessian():
    mdp = random_mdp(5, 3, gamma=0.9, branching=2, rng=5)
    pol = SoftmaxPolicy(np.random.default_rng(6).standard_normal((5, 3)))
    scale = mdp.r_max / (1 - mdp.gamma) ** 3
    # LAPACK LU vs SuperLU, both backward stable with cond <= 2/(1-gamma) = 20: ~1e-14 of the
    # Hessian's scale r_max/(1-gamma)^3; 1e-12 leaves margin
    np.testing.assert_allclose(policy_hessian(mdp.to_sparse(), pol), policy_hessian(mdp, pol),
                               rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("gamma", [0.5, 0.99])
def test_krylov_resolvent_agrees_with_lu(gamma):
    """The Krylov back end (used for large expander-like sparse kernels) solves to its stated
    accuracy: relative error <= KRYLOV_RTOL (1+c)/(1-c), for N, T, several and complex right-hand
    sides and for a complex (complex-step) matrix."""
    mdp = random_mdp(60, 3, gamma=gamma, branching=4, rng=1, sparse=True)
    pol = SoftmaxPolicy(np.random.default_rng(2).standard_normal((60, 3)))
    K = state_kernel(mdp, pol.probs)
    lu, kr = resolvent(K, gamma, method="lu"), resolvent(K, gamma, method="krylov")
    assert (lu.method, kr.method) == ("lu", "krylov")
    rng = np.random.default_rng(3)
    B = rng.standard_normal((60, 3))
    bound = 10 * KRYLOV_RTOL * (1 + gamma) / (1 - gamma)   # x10: residual vs 2-norm/inf-norm slack
    for tr in (False, True):
        x_lu, x_kr = lu.solve(B, transpose=tr), kr.solve(B, transpose=tr)
        assert np.linalg.norm(x_kr - x_lu) <= bound * np.linalg.norm(x_lu)
        bc = B[:, 0] + 1j * B[:, 1]
        assert np.linalg.norm(kr.solve(bc, transpose=tr) - lu.solve(bc, transpose=tr)) \
            <= bound * np.linalg.norm(lu.solve(bc, transpose=tr))
    # complex matrix as in complex-step differentiation: the O(h) imaginary part is resolved
    th = pol.params.astype(complex)
    th[7] += 1e-30j
    Kc = state_kernel(mdp, pol.with_params(th).probs)
    b = rng.standard_normal(60)
    y_lu = resolvent(Kc, gamma, method="lu").solve(b)
    y_kr = resolvent(Kc, gamma, method="krylov").solve(b)
    assert np.linalg.norm(y_kr.real - y_lu.real) <= bound * np.linalg.norm(y_lu.real)
    assert np.linalg.norm(y_kr.imag - y_lu.imag) <= bound * np.linalg.norm(y_lu.imag)
    assert np.linalg.norm(y_lu.imag) > 0                   # the derivative is not trivially zero


def test_auto_back_end_factors_banded_kernels_and_iterates_on_expanders():
    small = random_mdp(50, 2, branching=3, rng=0, sparse=True)
    pol = lambda m: SoftmaxPolicy(np.zeros(m.shape))      # noqa: E731
    assert resolvent(state_kernel(small, pol(small).probs), 0.9).method == "lu"
    river = chain(5000, gamma=0.99)                         # tridiagonal: bandwidth 1 -> LU
    assert river.is_sparse
    assert resolvent(state_kernel(river, pol(river).probs), 0.99).method == "lu"
    garnet = random_mdp(3000, 2, branching=3, rng=0)        # expander: LU would fill in -> Krylov
    assert resolvent(state_kernel(garnet, pol(garnet).probs), 0.9).method == "krylov"
    with pytest.raises(ValueError, match="method is 'qr'"):
        resolvent(sp.identity(3, format="csr"), 0.5, method="qr")


def test_sparse_evaluation_through_the_krylov_back_end_matches_dense_lu(monkeypatch):
    # lower the LU threshold so that "auto" picks the Krylov solver for this 400-state Garnet
    # kernel, as it does by itself above LU_DIRECT_MAX = 2000 states
    monkeypatch.setattr(linalg_mod, "LU_DIRECT_MAX", 100)
    monkeypatch.setattr(linalg_mod, "LU_FLOP_BUDGET", 0.0)
    mdp = random_mdp(400, 3, gamma=0.95, branching=3, rng=8, sparse=True)
    assert resolvent(state_kernel(mdp, np.full(mdp.shape, 1 / 3)), 0.95).method == "krylov"
    pol = SoftmaxPolicy(np.random.default_rng(9).standard_normal(mdp.shape))
    a, b = evaluate(mdp, pol), evaluate(mdp.to_dense(), pol)
    rel = 10 * KRYLOV_RTOL * (1 + mdp.gamma) / (1 - mdp.gamma)   # Krylov accuracy (linalg docstring)
    assert np.linalg.norm(a.V - b.V) <= rel * np.linalg.norm(b.V)
    assert np.linalg.norm(a.state_visitation - b.state_visitation) <= rel * np.linalg.norm(b.state_visitation)
    ga, gb = policy_gradient(mdp, pol), policy_gradient(mdp.to_dense(), pol)
    assert np.linalg.norm(ga - gb) <= 2 * rel * np.linalg.norm(gb)


def test_policy_of_wrong_size_is_rejected():
    mdp = random_mdp(3, 2, rng=0)
    with pytest.raises(ValueError,
                       match=r"policy is for \(S, A\) = \(3, 3\) but the MDP has \(S, A\) = \(3, 2\)"):
        evaluate(mdp, SoftmaxPolicy(np.zeros((3, 3))))


def test_near_one_discount_is_stable():
    # gamma = 1 - 1e-9: V ~ 1e9 r; the factorisation of I - gamma P_pi stays accurate because the
    # smallest singular direction (the constant vector) is resolved exactly by LU with pivoting
    mdp = random_mdp(5, 2, gamma=1 - 1e-9, rng=4)
    pol = SoftmaxPolicy(np.zeros((5, 2)))
    ev = evaluate(mdp, pol)
    d = ev.state_visitation
    assert np.all(d >= -1e-6) and abs(d.sum() - 1) <= 1e-6   # cond ~ 2e9: 1e-6 ~ 1e4 * cond * eps
    # (1-gamma) J -> average reward = stationary distribution . r_pi (ergodic Dirichlet kernel)
    P_pi = np.einsum("sa,sat->st", pol.probs, mdp.P)
    w, v = np.linalg.eig(P_pi.T)
    stat = np.real(v[:, np.argmin(np.abs(w - 1))])
    stat /= stat.sum()
    avg = stat @ np.sum(pol.probs * mdp.r, axis=1)
    assert abs((1 - mdp.gamma) * ev.J - avg) <= 1e-6      # O(1-gamma) bias + rounding
    # this test covers discounts beyond the range of the property tests (gamma <= GAMMA_MAX)
    assert GAMMA_MAX < mdp.gamma < 1


# ------------------------------------------------------------------ one factorisation per policy
@pytest.mark.parametrize("sparse", [False, True])
def test_policy_evaluation_factors_once_and_equals_evaluate_and_policy_gradient(sparse, monkeypatch):
    import tabular_mdps.evaluation as ev_mod
    from tabular_mdps import PolicyEvaluation

    mdp = random_mdp(30, 4, gamma=0.9, branching=3 if sparse else None, rng=5, sparse=sparse)
    pol = SoftmaxPolicy(np.random.default_rng(6).standard_normal((30, 4)))
    ref = evaluate(mdp, pol)
    ref_grad = policy_gradient(mdp, pol)
    calls = []
    real = ev_mod.resolvent
    monkeypatch.setattr(ev_mod, "resolvent", lambda *a, **k: calls.append(1) or real(*a, **k))
    pe = PolicyEvaluation(mdp, pol)
    got = (pe.J, pe.V, pe.Q, pe.state_visitation, pe.occupancy, pe.advantage, pe.gradient)
    assert len(calls) == 1  # V, Q, d_rho, J and grad J share one factorisation
    # the same solves in the same order: bitwise equal to the separate functions
    assert got[0] == ref.J
    for a, b in zip(got[1:6], (ref.V, ref.Q, ref.state_visitation, ref.occupancy, ref.advantage)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(got[6], ref_grad)
    # and the separate path factors twice (what the shared object saves)
    calls.clear()
    evaluate(mdp, pol)
    policy_gradient(mdp, pol)
    assert len(calls) == 2


def test_block_triangular_sparse_systems_are_factored_directly():
    """A time-augmented-like kernel (a random DAG i -> j > i plus an absorbing last state) has a
    large bandwidth but only one-state strong components: auto picks LU, and the solution solves
    the system (residual at rounding of O(1/(1-c)) values)."""
    import scipy.sparse as sp

    from tabular_mdps.linalg import resolvent

    rng = np.random.default_rng(0)
    n = 6000
    rows = np.repeat(np.arange(n - 1), 3)
    cols = np.minimum(rows + rng.integers(1, n, rows.size), n - 1)
    K = sp.csr_matrix((np.full(rows.size, 1 / 3), (rows, cols)), shape=(n, n))
    K = (K + sp.csr_matrix(([1.0], ([n - 1], [n - 1])), shape=(n, n))).tocsr()
    res = resolvent(K, 0.95)
    assert res.method == "lu"
    b = rng.standard_normal(n)
    x = res.solve(b)
    assert np.max(np.abs(x - 0.95 * (K @ x) - b)) < 1e-10


@pytest.mark.parametrize("dtype", [np.float64, np.complex128])
@pytest.mark.parametrize("transpose", [False, True])
def test_dense_resolvent_solves_bitwise_as_scipy_lu_factor_and_lu_solve(dtype, transpose):
    # the dense back end calls LAPACK getrf/getrs directly (no wrapper overhead): the same routines
    # scipy.linalg.lu_factor/lu_solve call, so every exact quantity is unchanged bit for bit
    import scipy.linalg as sla

    rng = np.random.default_rng(3)
    K = rng.random((7, 7))
    K /= K.sum(axis=1, keepdims=True)
    if dtype is np.complex128:
        K = K + 1e-30j * rng.standard_normal((7, 7))  # a complex step, as policy_hessian uses
    M = np.eye(7, dtype=dtype) - 0.9 * K
    lu = sla.lu_factor(M, check_finite=False)
    res = linalg_mod.resolvent(K, 0.9)
    for b in (rng.standard_normal(7), rng.standard_normal((7, 3)),
              rng.standard_normal(7) + 1j * rng.standard_normal(7)):
        want = sla.lu_solve(lu, b, trans=1 if transpose else 0, check_finite=False)
        np.testing.assert_array_equal(res.solve(b, transpose=transpose), want)
        # and it is a solution (not merely a copy of scipy's): residual at rounding level
        x = res.solve(b, transpose=transpose)
        assert np.max(np.abs((M.T if transpose else M) @ x - b)) < 1e-13  # cond(M) <= 19
