"""The optimal value J* (Section 2.2): occupancy LP, policy iteration and value iteration.

Independent references: exhaustive enumeration of deterministic policies, the Bellman optimality
equation, the LP's own constraints, and the published optimal values of Sutton & Barto's gridworld.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from strategies import mdp_and_policy, mdps

import tabular_mdps.optimal as optimal_mod
from tabular_mdps import (FiniteMDP, SoftmaxPolicy, chain, evaluate, optimal_value,
                          policy_iteration, random_mdp, value_iteration)


def _scale(mdp) -> float:
    return max(mdp.r_max, 1e-300) / (1.0 - mdp.gamma)     # |V| <= r_max / (1-gamma)


def _brute_force_J_star(mdp) -> float:
    """``max`` over all A^S deterministic policies of rho^T V^pi (an optimal one is deterministic,
    Puterman 1994, Theorem 6.2.10), each evaluated by a dense solve written out here."""
    S, A = mdp.shape
    P, r, g = mdp.to_dense().P, mdp.r, mdp.gamma
    best = -np.inf
    for pol in itertools.product(range(A), repeat=S):
        idx = np.arange(S), np.array(pol)
        V = np.linalg.solve(np.eye(S) - g * P[idx], r[idx])
        best = max(best, float(mdp.rho @ V))
    return best


# LP (HiGHS simplex) reaches ~1e-12 relative; Clarabel would give ~1e-8. 1e-9 * r_max/(1-gamma)
# covers both with room, and is far below any gap between distinct deterministic policies' values
# seen on these MDPs.
LP_TOL = 1e-9


@settings(max_examples=20)
@given(mdp=mdps(max_states=4, max_actions=3))
def test_lp_pi_vi_and_enumeration_agree_on_J_star(mdp):
    ref = _brute_force_J_star(mdp)
    lp, pi = optimal_value(mdp, "lp"), optimal_value(mdp, "pi")
    vi = optimal_value(mdp, "vi", tol=1e-11)
    s = _scale(mdp)
    assert abs(lp.J_star - ref) <= LP_TOL * s
    # PI: exact evaluation, stops at an exactly optimal policy (rounding ~ cond * eps)
    assert abs(pi.J_star - ref) <= 1e-12 * s / (1 - mdp.gamma)
    # VI: its greedy policy is tol-optimal in sup norm (value_iteration docstring), tol = 1e-11
    assert ref - 1e-11 - 1e-12 * s / (1 - mdp.gamma) <= vi.J_star <= ref + 1e-12 * s / (1 - mdp.gamma)
    np.testing.assert_allclose(lp.V_star, pi.V_star, rtol=0, atol=1e-12 * s / (1 - mdp.gamma))


@given(pair=mdp_and_policy())
def test_J_of_any_softmax_policy_is_at_most_J_star(pair):
    mdp, pol = pair
    J = evaluate(mdp, pol).J
    res = optimal_value(mdp, "pi")
    assert J <= res.J_star + 1e-12 * _scale(mdp) / (1 - mdp.gamma)    # rounding of two solves
    # and also statewise: V^pi <= V* (the optimal policy is optimal from every state)
    assert np.all(evaluate(mdp, pol).V <= res.V_star + 1e-12 * _scale(mdp) / (1 - mdp.gamma))


@given(mdp=mdps())
def test_V_star_solves_the_bellman_optimality_equation(mdp):
    res = optimal_value(mdp, "pi")
    Q = mdp.r + mdp.gamma * np.einsum("sat,t->sa", mdp.P, res.V_star)
    tol = 1e-12 * _scale(mdp) / (1 - mdp.gamma)
    np.testing.assert_allclose(res.V_star, Q.max(axis=1), rtol=0, atol=tol)
    np.testing.assert_allclose(Q[np.arange(mdp.n_states), res.policy], Q.max(axis=1), rtol=0, atol=tol)
    assert res.policy.dtype.kind == "i" and res.policy.shape == (mdp.n_states,)


@settings(max_examples=15)
@given(mdp=mdps())
def test_lp_occupancy_is_feasible_and_attains_J_star(mdp):
    """mu >= 0, sum_a mu(s', a) = (1-g) rho(s') + g sum P(s'|s,a) mu(s,a), sum mu = 1, J* = r.mu/(1-g)."""
    res = optimal_value(mdp, "lp")
    mu, g = res.occupancy, mdp.gamma
    assert np.all(mu >= 0)
    # HiGHS primal feasibility tolerance is 1e-7 (absolute, on rows of size ~1)
    np.testing.assert_allclose(mu.sum(axis=1), (1 - g) * mdp.rho + g * np.einsum("sat,sa->t", mdp.P, mu),
                               rtol=0, atol=1e-7)
    assert abs(mu.sum() - 1) <= 1e-6                     # sum of S equality rows / (1-g)
    # J* is reported as the LP objective r.mu/(1-g) itself: only summation order differs (1e-12)
    assert abs(res.J_star - np.sum(mdp.r * mu) / (1 - g)) <= 1e-12 * _scale(mdp)
    # the returned deterministic policy attains J* (its exact evaluation)
    pol_J = float(mdp.rho @ optimal_mod.evaluate_deterministic(mdp, res.policy)[0])
    assert abs(pol_J - res.J_star) <= LP_TOL * _scale(mdp)


def test_sutton_barto_gridworld_optimal_values_match_figure_3_5():
    """Golden test: Sutton & Barto, Reinforcement Learning: An Introduction (2nd ed., 2018),
    Example 3.5 (5x5 gridworld, gamma = 0.9) and Example 3.8 / Figure 3.5 (v*, printed to one
    decimal). Dynamics (from the text): four moves; off-grid moves leave the state unchanged with
    reward -1; every action in A = (0,1) gives +10 and moves to A' = (4,1); in B = (0,3) gives +5 and
    moves to B' = (2,3); all other rewards 0. Also checks the random policy's v_pi of Figure 3.2."""
    n, g = 5, 0.9
    S, A = n * n, 4
    moves = [(-1, 0), (0, 1), (1, 0), (0, -1)]
    P, r = np.zeros((S, A, S)), np.zeros((S, A))
    for i, j in itertools.product(range(n), range(n)):
        s = i * n + j
        for a, (di, dj) in enumerate(moves):
            if (i, j) == (0, 1):
                P[s, a, 4 * n + 1], r[s, a] = 1.0, 10.0
            elif (i, j) == (0, 3):
                P[s, a, 2 * n + 3], r[s, a] = 1.0, 5.0
            elif 0 <= i + di < n and 0 <= j + dj < n:
                P[s, a, (i + di) * n + j + dj] = 1.0
            else:
                P[s, a, s], r[s, a] = 1.0, -1.0
    mdp = FiniteMDP(P, r, np.full(S, 1.0 / S), g)
    v_star_published = np.array([[22.0, 24.4, 22.0, 19.4, 17.5],
                                 [19.8, 22.0, 19.8, 17.8, 16.0],
                                 [17.8, 19.8, 17.8, 16.0, 14.4],
                                 [16.0, 17.8, 16.0, 14.4, 13.0],
                                 [14.4, 16.0, 14.4, 13.0, 11.7]])
    v_random_published = np.array([[3.3, 8.8, 4.4, 5.3, 1.5],
                                   [1.5, 3.0, 2.3, 1.9, 0.5],
                                   [0.1, 0.7, 0.7, 0.4, -0.4],
                                   [-1.0, -0.4, -0.4, -0.6, -1.2],
                                   [-1.9, -1.3, -1.2, -1.4, -2.0]])
    for method in ("lp", "pi", "vi"):
        res = optimal_value(mdp, method)
        # published to one decimal: |exact - printed| <= 0.05 (+ 1e-9 for the LP/VI accuracy)
        np.testing.assert_allclose(res.V_star.reshape(n, n), v_star_published, rtol=0, atol=0.05 + 1e-9,
                                   err_msg=method)
    v_random = evaluate(mdp, SoftmaxPolicy(np.zeros((S, A)))).V.reshape(n, n)
    np.testing.assert_allclose(v_random, v_random_published, rtol=0, atol=0.05 + 1e-12)


def test_riverswim_optimal_policy_swims_right():
    # Strehl & Littman (2008): with the large reward at the far bank, the optimal policy is "right"
    # everywhere (the small reward at state 0 is a local trap). 6 states, gamma = 0.95.
    mdp = chain()
    for method in ("lp", "pi"):
        res = optimal_value(mdp, method)
        np.testing.assert_array_equal(res.policy, np.ones(6, dtype=int), err_msg=method)


def test_policy_iteration_on_large_sparse_mdp_satisfies_bellman_optimality_and_matches_vi():
    """PI on a 2,500-state Garnet kernel (stored CSR; solves by the Krylov back end) reaches a
    policy satisfying the Bellman optimality equation, and matches value iteration (no solves)."""
    mdp = random_mdp(2500, 3, gamma=0.9, branching=3, rng=0)
    assert mdp.is_sparse
    res = optimal_value(mdp, "pi")
    Q = mdp.r + mdp.gamma * np.asarray(mdp.P_matrix @ res.V_star).reshape(mdp.shape)
    # Krylov solves: relative error <= 1e-12 (1+g)/(1-g) ~ 2e-11 of |V| <= 10
    np.testing.assert_allclose(res.V_star, Q.max(axis=1), rtol=0, atol=1e-9)
    vi = value_iteration(mdp, tol=1e-10)
    # VI's greedy policy is 1e-10-optimal; its evaluation uses the same back end (2e-11 relative)
    assert abs(res.J_star - vi.J_star) <= 1e-9
    assert np.mean(res.policy == vi.policy) > 0.99         # ties aside, the same policy


def test_lp_falls_back_to_policy_iteration_with_a_message_when_too_big(monkeypatch):
    mdp = random_mdp(6, 2, rng=1)
    monkeypatch.setattr(optimal_mod, "LP_MAX_VARIABLES", 5)
    with pytest.warns(UserWarning, match=r"LP with S\*A = 12 variables exceeds LP_MAX_VARIABLES = 5; "
                                         r"using policy iteration instead"):
        res = optimal_value(mdp, "lp")
    assert res.method == "pi"
    # PI is exact up to the rounding of its solves, as in the agreement test above
    assert abs(res.J_star - _brute_force_J_star(mdp)) <= 1e-12 * _scale(mdp) / (1 - mdp.gamma)


def test_lp_handles_sparse_mdps_and_unreached_states():
    # state 2 is unreachable from rho (rho = e_0, no transitions into 2): the LP says nothing there;
    # the returned V* and policy are still optimal everywhere (completed by policy improvement)
    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = P[0, 1, 1] = P[1, :, 0] = 1.0
    P[2, 0, 2] = 1.0
    P[2, 1, 0] = 1.0
    r = np.array([[0.0, 1.0], [0.5, 0.0], [-1.0, 2.0]])
    mdp = FiniteMDP(P, r, [1.0, 0.0, 0.0], 0.9).to_sparse()
    lp, pi = optimal_value(mdp, "lp"), optimal_value(mdp, "pi")
    assert abs(lp.J_star - pi.J_star) <= LP_TOL * _scale(mdp)
    # both V* are exact evaluations (LU, cond <= 19) of the same deterministic policy: |V| <= 20,
    # so rounding ~1e-14; 1e-12 absolute
    np.testing.assert_allclose(lp.V_star, pi.V_star, rtol=0, atol=1e-12)
    # the unreached state has zero occupancy up to the LP's feasibility tolerance (1e-7 on rows
    # scaled by 1 - gamma = 0.1 gives ~1e-8 at worst; HiGHS returns a vertex, here <= 1e-9)
    assert lp.policy[2] == 1 and np.all(lp.occupancy[2] <= 1e-9)
    # hand value: alternate 0 -> 1 -> 0 with rewards 1, 0.5: V(0) = (1 + 0.9*0.5) / (1 - 0.81)
    # V(0) ~ 7.6 from an LU solve with cond <= 19: ~1e-14 rounding; 1e-12 absolute
    assert abs(pi.V_star[0] - (1 + 0.45) / 0.19) <= 1e-12


def test_unknown_method_and_bad_start_policy_are_rejected():
    mdp = random_mdp(3, 2, rng=0)
    with pytest.raises(ValueError, match="method is 'simplex', expected 'lp', 'pi' or 'vi'"):
        optimal_value(mdp, "simplex")
    with pytest.raises(ValueError, match=r"policy0 must be 3 action indices in \[0, 2\)"):
        policy_iteration(mdp, policy0=[0, 1, 2])


def test_value_iteration_with_gamma_zero_is_greedy():
    mdp = random_mdp(4, 3, gamma=0.0, rng=2)
    res = value_iteration(mdp)
    np.testing.assert_array_equal(res.policy, np.argmax(mdp.r, axis=1))
    # gamma = 0: V* = max_a r exactly, J* a 4-term dot product with rho (values <= 1): 1e-15
    assert abs(res.J_star - mdp.rho @ mdp.r.max(axis=1)) <= 1e-15
