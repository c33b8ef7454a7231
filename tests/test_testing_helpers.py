"""``upg_theory.testing``: the assertions users run on their own estimators, and their power."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from tabular_mdps import FiniteMDP, SoftmaxPolicy, els_constants, random_mdp
from upg_theory import bounds, estimators
from upg_theory.estimators import TrajectoryEstimator
from upg_theory.sampling import GeometricHorizon, TrajectoryRule
from upg_theory.testing import (EXACT_RTOL, assert_second_moment_below, assert_unbiased,
                                declared_bound, nu_bound)
from upg_theory.testing.strategies import any_mdp_and_policy


def _case():
    mdp = random_mdp(4, 2, gamma=0.9, rng=0)
    return mdp, SoftmaxPolicy(np.random.default_rng(2).standard_normal((4, 2)))


def _double_discount():
    """The README's tempting mistake: gamma-discounted rewards *and* a Geom(1 - gamma) horizon."""
    return TrajectoryEstimator("double_discount", lambda mdp: TrajectoryRule(
        "tail", mdp.gamma, GeometricHorizon(1 - mdp.gamma)))


def _slightly_short_horizon():
    """UGPOMDP whose horizon continues with 0.995 gamma instead of gamma: a small bias."""
    return TrajectoryEstimator("short_horizon", lambda mdp: TrajectoryRule(
        "tail", 1.0, GeometricHorizon(1 - 0.995 * mdp.gamma)))


@settings(max_examples=20, deadline=None)
@given(case=any_mdp_and_policy())
def test_assert_unbiased_passes_the_paper_unbiased_estimators_exactly(case):
    mdp, pol = case
    for name in ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg"):
        assert assert_unbiased(estimators.make(name), mdp, pol).method == "exact"


@pytest.mark.parametrize("make", [_double_discount, _slightly_short_horizon])
@pytest.mark.parametrize("n", [None, 200_000])
def test_assert_unbiased_catches_the_double_discount_and_the_0995_gamma_horizon(make, n):
    mdp, pol = _case()
    with pytest.raises(AssertionError, match="worst (coordinate|mean)"):
        assert_unbiased(make(), mdp, pol, n=n)


def test_assert_unbiased_monte_carlo_passes_a_correct_estimator_and_says_its_power():
    """FWER 1e-3, seeded; the same call rejects the biased estimators above (their power check)."""
    mdp, pol = _case()
    v = assert_unbiased(estimators.make("ugpomdp"), mdp, pol, n=200_000)
    assert v.method == "monte carlo" and v.statistic <= v.threshold
    assert "smallest bias detected with probability 0.8" in v.detail


def test_the_failure_message_names_the_worst_coordinate_with_exact_and_sampled_values():
    mdp, pol = _case()
    with pytest.raises(AssertionError) as exc:
        assert_unbiased(_slightly_short_horizon(), mdp, pol)
    msg = str(exc.value)
    assert "exact ||E g - grad J||" in msg and "grad J = " in msg and "tolerance" in msg
    with pytest.raises(AssertionError) as exc:
        assert_unbiased(_double_discount(), mdp, pol, n=100_000)
    assert "sampled" in str(exc.value) and "z = " in str(exc.value)


def _near_deterministic(logit):
    """S = 1, A = 2: the case where compare_to_exact without contributions rejected at z = 97."""
    mdp = FiniteMDP(np.ones((1, 2, 1)), [[1.0, 0.0]], [1.0], 0.9)
    return mdp, SoftmaxPolicy(np.array([[logit, 0.0]]))


def test_assert_unbiased_passes_the_near_deterministic_single_state_case():
    mdp, pol = _near_deterministic(9.0)                   # pi = (1 - 1.2e-4, 1.2e-4)
    assert assert_unbiased(estimators.make("ugpomdp"), mdp, pol).method == "exact"
    # Monte Carlo at pi_min = 1e-3: testable (n v = 2e5 * 1e-3 * 10 = 2000 >= 1000) and passes
    mdp, pol = _near_deterministic(np.log(999.0))
    assert assert_unbiased(estimators.make("ugpomdp"), mdp, pol, n=200_000).passed


def test_monte_carlo_says_when_no_coordinate_can_be_tested_instead_of_rejecting():
    mdp, pol = _near_deterministic(9.0)
    with pytest.raises(AssertionError, match=r"no coordinate is testable .* n >= \d+"):
        assert_unbiased(estimators.make("ugpomdp"), mdp, pol, n=20_000)


def test_assert_second_moment_below_passes_nu_and_catches_a_bound_below_the_exact_value():
    mdp, pol = _case()
    est = estimators.make("alpha_ugpomdp", alpha=0.5)
    nu = nu_bound("alpha_ugpomdp", mdp, pol, alpha=0.5)
    exact = est.moments(mdp, pol).second_moment
    assert assert_second_moment_below(est, mdp, pol, nu).statistic == exact
    with pytest.raises(AssertionError, match="ratio"):
        assert_second_moment_below(est, mdp, pol, exact * (1 - 1e-6))
    assert assert_second_moment_below(est, mdp, pol, exact * (1 + EXACT_RTOL / 2)).passed
    # Monte Carlo: passes the (loose) bound, rejects 0.8 E||g||^2 (one-sided, error rate 1e-3)
    assert assert_second_moment_below(est, mdp, pol, nu, n=200_000).passed
    with pytest.raises(AssertionError, match="one-sided z"):
        assert_second_moment_below(est, mdp, pol, 0.8 * exact, n=200_000)


def test_nu_bound_is_eq29_at_the_policy_g2_and_the_mdp_r_max():
    mdp, pol = _case()
    G2, _ = els_constants(pol)
    assert nu_bound("rpg", mdp, pol) == bounds.nu("rpg", mdp.gamma, G2=G2, r_max=mdp.r_max)


def test_declared_bound_of_the_paper_estimators_and_of_a_user_estimator():
    assert declared_bound(estimators.make("alpha_qpgt", alpha=0.25)) == ("alpha_qpgt", 0.25)
    assert declared_bound(estimators.make("gpomdp")) is None
    mine = _slightly_short_horizon()
    mine.nu_family = ("ugpomdp", None)
    assert declared_bound(mine) == ("ugpomdp", None)


def test_the_tests_draw_from_the_shipped_strategies():
    import strategies
    import upg_theory.testing.strategies as shipped

    assert strategies.mdp_and_policy is shipped.mdp_and_policy
    assert set(strategies.__all__) == set(shipped.__all__)
