"""The closed-form second moment behind the tightness search equals the exact moments, and its
complex-step gradient equals finite differences.

Three independent routes to the same number: :func:`upg_theory.checks._exact.second_moment_dense`
(a closed form of its own, derived by the Markov property of the pair chain), the recursions of
:mod:`upg_theory.exact_moments`, and (for the gradient) central finite differences.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tabular_mdps import random_mdp
from upg_theory.checks import reward_quadratic_form
from upg_theory.checks._exact import exact_moments, second_moment_dense
from upg_theory.checks.bound_check import bound_value
from upg_theory.checks.tightness import _complex_step_gradient, _dense_quadratic_form, _dense_ratio

from strategies import mdp_and_policy

CONFIGS = [("ugpomdp", None), ("alpha_ugpomdp", 0.3), ("alpha_ugpomdp", 0.8), ("qpgt", None),
           ("rpg", None), ("alpha_qpgt", 0.6)]


@settings(max_examples=20)
@given(inst=mdp_and_policy(max_states=3, max_actions=3), k=st.integers(0, len(CONFIGS) - 1))
def test_closed_form_second_moment_equals_the_exact_moment_recursions(inst, k):
    mdp, pol = inst
    name, alpha = CONFIGS[k]
    expect = exact_moments(name, mdp, pol, alpha).second_moment
    got = second_moment_dense(mdp.to_dense().P, mdp.r, mdp.rho, pol.params.reshape(mdp.n_states, -1),
                              mdp.gamma, name, alpha)
    # both are a handful of solves of size S*A <= 9 with condition number <= (1+g)/(1-g) <= 200
    # (g <= 0.99 in the strategies): rounding ~200 * 1e-16 per solve; 1e-10 relative leaves a
    # factor > 1e3 of slack, while a wrong term of either formula changes the value by O(1)
    assert got == pytest.approx(expect, rel=1e-10, abs=1e-300)


def test_closed_form_differs_between_the_families():
    # power: the same comparison tells the two families apart (a swapped formula would pass above
    # only if the two second moments coincided, which they do not on this instance)
    mdp = random_mdp(2, 2, gamma=0.8, rng=3)
    theta = np.array([[0.3, -0.2], [1.0, 0.0]])
    P, r, rho = mdp.P, mdp.r, mdp.rho
    a = second_moment_dense(P, r, rho, theta, 0.8, "ugpomdp")
    b = second_moment_dense(P, r, rho, theta, 0.8, "qpgt")
    assert abs(a - b) > 0.05 * abs(b)
    assert exact_moments("ugpomdp", mdp, _pol(theta)).second_moment == pytest.approx(a, rel=1e-10)


def _pol(theta):
    from tabular_mdps import SoftmaxPolicy

    return SoftmaxPolicy(theta)


@pytest.mark.parametrize("name, alpha", [("ugpomdp", None), ("alpha_qpgt", 0.5)])
def test_dense_quadratic_form_equals_polarisation_of_exact_moments(name, alpha):
    mdp = random_mdp(3, 2, gamma=0.7, rng=5)
    theta = np.random.default_rng(1).standard_normal((3, 2))
    M_exact = reward_quadratic_form(mdp, _pol(theta), name, alpha)
    M_fast = _dense_quadratic_form(mdp, theta, name, alpha)
    # polarisation subtracts second moments of size ~max|M| * 4: 1e-10 of that scale
    np.testing.assert_allclose(M_fast, M_exact, rtol=0, atol=1e-10 * np.abs(M_exact).max())


@pytest.mark.parametrize("name, alpha", [("ugpomdp", None), ("alpha_ugpomdp", 0.5), ("rpg", None)])
def test_complex_step_gradient_of_the_search_objective_equals_central_differences(name, alpha):
    S, A, g = 2, 2, 0.8
    rng = np.random.default_rng(7)
    n = S * A
    x = np.concatenate([rng.uniform(-0.9, 0.9, n), rng.standard_normal(n + n * S + S)])
    nu1 = bound_value(name, g, alpha, 1.0, 1.0, "printed")
    h = 1e-30
    grad = np.array([np.imag(_dense_ratio(x + 1j * h * e, S, A, g, name, alpha, nu1)) / h
                     for e in np.eye(x.size)])
    eps = 1e-6
    fd = np.array([(_dense_ratio(x + eps * e, S, A, g, name, alpha, nu1)
                    - _dense_ratio(x - eps * e, S, A, g, name, alpha, nu1)) / (2 * eps)
                   for e in np.eye(x.size)])
    # central differences: truncation O(eps^2 f''') ~ 1e-12 and rounding O(eps_mach f / eps) ~ 1e-10
    # relative to the objective (of order 1): 1e-7 absolute leaves a factor >100 of margin, while
    # a wrong derivative of any block (r, theta, P, rho) is off by O(1)
    assert np.max(np.abs(grad)) > 1e-3  # the gradient is not trivially zero
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-7)
    # the search takes all directions in one batched evaluation: the same numbers up to the
    # rounding of stacked vs single products (a few ulps; a wrong step or direction is off by O(1))
    batched = _complex_step_gradient(x, S, A, g, name, alpha, nu1, h)
    np.testing.assert_allclose(batched, grad, rtol=0, atol=1e-13 * np.max(np.abs(grad)))
