"""The exact law of how often scores reach each coordinate, and the rare-coordinate rule of the
exact-vs-Monte-Carlo test that rests on it (upg_theory.score_visits, statistics.compare_to_exact).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from strategies import mdp_and_policy
from tabular_mdps import SoftmaxPolicy, evaluate, random_mdp
from tabular_mdps.evaluation import state_kernel
from upg_theory import estimators
from upg_theory.estimators import MonteCarlo
from upg_theory.score_visits import expected_score_visits, minority_mass, state_score_visits
from upg_theory.statistics import MIN_EXPECTED_CONTRIBUTIONS, compare_to_exact


def _power_series_visits(mdp, pi, survival, n_terms):
    """sum_t survival(t) rho^T P_pi^t by explicit matrix powers (no solve)."""
    K = state_kernel(mdp, pi)
    mu, total = mdp.rho.copy(), np.zeros(mdp.n_states)
    for t in range(n_terms):
        total += survival(t) * mu
        mu = mu @ K
    return total


@settings(max_examples=25, deadline=None)
@given(mdp_and_policy(max_states=5, max_actions=3))
def test_geometric_score_visits_equal_the_power_series_of_the_state_law(mp):
    mdp, pol = mp
    est = estimators.make("alpha_ugpomdp", alpha=0.5)
    law = est.rule(mdp).horizons
    c = 1.0 - law.q
    # the series' tail after n terms is below c^n / (1 - c); 2000 terms at c <= 0.995 leave < 1e-2
    # relative, so take terms until c^n < 1e-14 and compare at a few ulps of the sum's size
    n_terms = int(np.ceil(np.log(1e-14) / np.log(c))) if c > 0 else 1
    series = _power_series_visits(mdp, pol.probs, lambda t: c ** t, n_terms)
    v = state_score_visits(est.rule(mdp), mdp, pol.probs)
    scale = 1.0 / (1.0 - c)
    np.testing.assert_allclose(v, series, rtol=0, atol=1e-11 * scale)


def test_q_rule_visits_are_the_discounted_state_visitation():
    mdp = random_mdp(6, 3, gamma=0.9, rng=3)
    pol = SoftmaxPolicy(np.random.default_rng(4).standard_normal((6, 3)))
    v = state_score_visits(estimators.make("qpgt").rule(mdp), mdp, pol.probs)
    # two different solves of the same linear system: agreement to rounding of O(1) numbers
    np.testing.assert_allclose(v, evaluate(mdp, pol).state_visitation, rtol=0, atol=1e-13)


def test_state_visits_bound_the_empirical_frequency_of_nonzero_coordinates():
    """P(g_j != 0) <= v_s for the coordinates j of state s (union bound), with equality for the
    one-score Q rule; checked against the sampler's own draws at FWER 1e-3 (binomial z,
    Bonferroni over 2 d = 20 tests)."""
    mdp = random_mdp(5, 2, gamma=0.8, branching=2, rng=7)
    pol = SoftmaxPolicy(np.random.default_rng(8).standard_normal((5, 2)))
    n = 40_000
    z = 4.06
    for name, exact in (("qpgt", True), ("gpomdp", False)):
        est = estimators.make(name)
        v = np.repeat(state_score_visits(est.rule(mdp), mdp, pol.probs), 2)
        freq = (est.sample(mdp, pol, n=n, rng=11).grads != 0).mean(axis=0)
        se = np.sqrt(np.clip(v, 1e-12, 1) * (1 - np.clip(v, 0, 1)) / n) + 1e-12
        assert np.all(freq <= np.minimum(v, 1.0) + z * se)
        if exact:
            assert np.all(np.abs(freq - v) <= z * se)


def test_tabular_softmax_minority_mass_is_the_smaller_of_pi_and_one_minus_pi():
    pol = SoftmaxPolicy(np.log(np.array([[0.7, 0.2, 0.1], [1e-4, 0.5, 0.5 - 1e-4]])))
    m = minority_mass(pol.probs, pol.scores)
    p = pol.probs
    expected = np.zeros((2, 6))
    expected[0, :3] = np.minimum(p[0], 1 - p[0])
    expected[1, 3:] = np.minimum(p[1], 1 - p[1])
    np.testing.assert_allclose(m, expected, rtol=1e-12, atol=1e-15)   # a few ulps of 1 - pi


def test_a_rare_action_at_a_common_state_makes_its_coordinate_untestable():
    """The garnet case of the suite: state 3 is reached by ~23,000 of 2e5 trajectories, but its
    action 2 has pi = 6.9e-5, so ~1.6 draws carry coordinate (3, 2); the z-test rejected a correct
    sampler there (|z| = 86). The rule sets it aside; the state's common actions stay tested."""
    from upg_theory.verify import suite

    mdps = suite.build_mdps(seed=0, quick=False)
    sm = mdps["garnet_s12a3b3_g0.9"]
    pol = SoftmaxPolicy(sm.theta)
    est = estimators.make("alpha_qpgt", alpha=0.25)
    n_v = 200_000 * expected_score_visits(est, sm.mdp, pol)
    assert n_v[11] < MIN_EXPECTED_CONTRIBUTIONS <= min(n_v[9], n_v[10])


def _fake_mc(mean, se, n):
    return MonteCarlo(mean=mean, mean_se=se, second_moment=1.0, second_moment_se=0.1,
                      mean_length=1.0, mean_length_se=0.1, n=n)


class _Exact:
    def __init__(self, mean):
        self.mean, self.second_moment, self.expected_length = mean, 1.0, 1.0


def test_rare_coordinates_are_untestable_and_the_others_still_reject():
    n = 10_000
    exact = _Exact(np.array([1.0, 1.0, 1.0]))
    # coordinate 0 is far off but reached by 0.5 expected trajectories: untestable, not rejected
    visits = np.array([0.5 / n, 1.0, 1.0])
    mc = _fake_mc(np.array([0.0, 1.0, 1.0]), np.full(3, 1e-3), n)
    cmp = compare_to_exact(mc, exact, contributions=visits)
    assert cmp.rejected == () and "mean[0]" in cmp.untestable
    # power: the same miss on a coordinate the exact law says is visited often is rejected
    cmp = compare_to_exact(mc, exact, contributions=np.ones(3))
    assert cmp.rejected == ("mean[0]",)
    # the floor is exact: n * v = MIN is tested
    cmp = compare_to_exact(mc, exact, contributions=np.array([MIN_EXPECTED_CONTRIBUTIONS / n, 1, 1]))
    assert cmp.rejected == ("mean[0]",)


def test_a_biased_estimator_is_still_rejected_with_the_rare_rule():
    """Power check: GPOMDP with H = 2 tested as if unbiased (mean = grad J) is rejected."""
    mdp = random_mdp(4, 2, gamma=0.9, rng=1)
    pol = SoftmaxPolicy(np.random.default_rng(2).standard_normal((4, 2)))
    est = estimators.make("gpomdp", horizon=2)
    from tabular_mdps import policy_gradient

    mc = est.monte_carlo(mdp, pol, n=100_000, rng=5)
    cmp = compare_to_exact(mc, est.moments(mdp, pol), mean=policy_gradient(mdp, pol),
                           contributions=expected_score_visits(est, mdp, pol))
    assert cmp.reject


def test_contributions_of_the_wrong_shape_are_named():
    with pytest.raises(ValueError, match=r"contributions has shape \(2,\), expected \(3,\)"):
        compare_to_exact(_fake_mc(np.zeros(3), np.ones(3), 10), _Exact(np.zeros(3)),
                         contributions=np.ones(2))


def test_cliffwalking_pgt_case_is_consistent_with_its_rare_coordinates_set_aside():
    """On the suite's CliffWalking (cliff reward -100) GPOMDP/PGT coordinates of states more than
    20 steps from the start are reached by a handful of the 2e5 trajectories; their z-tests
    rejected a correct sampler (|z| up to 24). With the rule they are reported, not tested."""
    from upg_theory.verify import cases, suite

    mdps = suite.build_mdps(seed=0, quick=False)
    case = next(c for c in suite.build_cases(mdps) if c.id == "estimator.cliffwalking.pgt")
    r = cases.CASE_KINDS["estimator"](case.params, suite.payload(mdps["cliffwalking"]),
                                      np.random.SeedSequence(0))
    assert r["test"]["verdict"] == "consistent" and r["test"]["rejected"] == []
    assert len(r["test"]["rare_coordinates"]) > 0
