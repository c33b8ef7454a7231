"""Exact moments of every trajectory rule: baselines, any discount, any horizon law, every kind.

Three independent routes are compared: the paper's dedicated recursions (exact_moments), the
general recursion over the horizon law (rule_recursions, ``engine="recursion"``), and brute-force
enumeration of every trajectory (enumeration) of a literal replay of the rule (``rule_estimate``);
Monte Carlo runs of the engine close the loop at a stated family-wise error rate.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tabular_mdps import FiniteMDP, LogLinearPolicy, SoftmaxPolicy, evaluate, random_mdp
from upg_theory import estimators
from upg_theory.estimators import TrajectoryEstimator
from upg_theory.exact_moments import enumerate_moments, rule_moments
from upg_theory.rule_recursions import InfiniteMomentError
from upg_theory.sampling import (DiscreteHorizon, FixedHorizon, GeometricHorizon, TrajectoryRule,
                                 TwoPhaseHorizon, rule_estimate)
from upg_theory.statistics import compare_to_exact
from upg_theory.testing.strategies import any_mdp_and_policy, log_linear_policies

PAPER = [("reinforce", {"horizon": 4}), ("gpomdp", {"horizon": 6}), ("pgt", {"horizon": 3}),
         ("ugpomdp", {}), ("alpha_ugpomdp", {"alpha": 0.3}), ("qpgt", {}),
         ("alpha_qpgt", {"alpha": 0.25}), ("rpg", {})]

#: Both routes are exact; they round differently through O(10) solves and products whose
#: relative error is ~(1+gamma)/(1-gamma) * eps <= 2e-12 for the strategies' gamma <= 0.999.
AGREE_RTOL = 1e-10


def _close(a, b, scale, rtol=AGREE_RTOL):
    return np.all(np.abs(np.asarray(a) - np.asarray(b)) <= rtol * scale)


@settings(max_examples=40, deadline=None)
@given(case=any_mdp_and_policy(), which=st.sampled_from(PAPER))
def test_the_general_recursion_equals_the_dedicated_recursions_of_the_paper_estimators(case, which):
    """Dense, sparse, transition rewards and terminal sinks; gamma at the edges; near-deterministic
    policies (the strategies of upg_theory.testing)."""
    mdp, pol = case
    name, kw = which
    est = estimators.make(name, **kw)
    ded = est.moments(mdp, pol)
    gen = rule_moments(mdp, pol, est.rule(mdp), engine="recursion")
    scale = max(np.abs(ded.mean).max(), 1e-300)
    assert _close(gen.mean, ded.mean, scale)
    assert abs(gen.second_moment - ded.second_moment) <= AGREE_RTOL * max(ded.second_moment, 1e-300)
    assert gen.expected_length == pytest.approx(ded.expected_length, rel=1e-15)


def test_rule_moments_dispatches_the_paper_rules_to_their_dedicated_recursions():
    mdp = random_mdp(4, 3, gamma=0.9, rng=0)
    pol = SoftmaxPolicy(np.random.default_rng(1).standard_normal((4, 3)))
    for name, kw in PAPER:
        rule = estimators.make(name, **kw).rule(mdp)
        auto = rule_moments(mdp, pol, rule)
        ded = rule_moments(mdp, pol, rule, engine="dedicated")
        assert np.array_equal(auto.mean, ded.mean) and auto.second_moment == ded.second_moment
    mine = TrajectoryRule("tail", 0.5, GeometricHorizon(0.3))
    with pytest.raises(ValueError, match="no dedicated recursion"):
        rule_moments(mdp, pol, mine, engine="dedicated")


# ------------------------------------------------------------------------- brute-force enumeration
def _tiny():
    """Two states, two actions, rewards on transitions; one branching pair (few paths per step)."""
    rng = np.random.default_rng(0)
    P = np.zeros((2, 2, 2))
    P[0, 0, 1] = P[0, 1, 0] = P[1, 0, 0] = 1.0
    P[1, 1] = [0.3, 0.7]
    mdp = FiniteMDP(P, rng.uniform(-1, 1, (2, 2, 2)), [0.4, 0.6], 0.6)
    return mdp, SoftmaxPolicy(rng.standard_normal((2, 2)))


LAWS = {
    "fixed": FixedHorizon(3),
    "discrete": DiscreteHorizon([0.2, 0.0, 0.5, 0.3]),
    "geometric": GeometricHorizon(0.95),
}


class _Scores:
    """The policy's scores computed once (``rule_estimate`` reads ``.scores`` per path)."""

    def __init__(self, policy):
        self.scores = np.asarray(policy.scores)


def _baselines(mdp, pol):
    V = evaluate(mdp, pol).V
    return {"none": None, "state V": lambda m, p: V,
            "state-action": np.random.default_rng(3).standard_normal((2, 2))}


def _bound(rule, b, beta_max=1.0):
    """``||g|| <= scale l max||psi|| (l r_max + max|b|) max(1, beta)^l`` on paths of l pairs."""
    bmax = 0.0 if b is None else float(np.abs(b).max())

    def bound(l):
        growth = max(1.0, rule.discount) ** l
        return abs(rule.scale) * l * 2.0 * (l * 1.0 + bmax) * growth   # ||psi|| <= 2, |R| <= 1
    return bound


@pytest.mark.parametrize("kind", ["tail", "total", "q"])
@pytest.mark.parametrize("law", sorted(LAWS))
def test_enumeration_of_every_path_equals_rule_moments(kind, law):
    """Every kind x horizon law x baseline, rewards on transitions, discount 0.8, scale 1.3."""
    mdp, pol = _tiny()
    horizons = LAWS[law]
    scores = _Scores(pol)
    if kind == "q":
        first = GeometricHorizon(0.99) if law == "discrete" else FixedHorizon(2)
        horizons = TwoPhaseHorizon(first, horizons)
    for bname, base in _baselines(mdp, pol).items():
        rule = TrajectoryRule(kind, discount=0.8, horizons=horizons, scale=1.3, baseline=base)
        b = rule.baseline_table(mdp, pol)
        ex = rule_moments(mdp, pol, rule)
        en = enumerate_moments(mdp, pol, lambda path, p: rule_estimate(path, scores, rule, b),
                               horizons, tol=1e-7, bound=_bound(rule, b))
        # the enumeration neglects at most its reported tail bounds; the rest is the rounding of
        # its n_paths-term sums (recursive summation: at most n eps times the sum of |terms|)
        rounding = en.n_paths * np.finfo(float).eps
        assert np.linalg.norm(ex.mean - en.mean) <= \
            en.mean_error_bound + rounding * max(np.linalg.norm(en.mean), 1.0), bname
        assert abs(ex.second_moment - en.second_moment) <= \
            en.second_moment_error_bound + rounding * en.second_moment, bname


def test_enumeration_equals_rule_moments_for_a_log_linear_policy():
    mdp, _ = _tiny()
    rng = np.random.default_rng(5)
    pol = LogLinearPolicy(rng.standard_normal((2, 2, 3)), rng.standard_normal(3))
    rule = TrajectoryRule("tail", 0.9, FixedHorizon(4), baseline=rng.standard_normal(2))
    b = rule.baseline_table(mdp, pol)
    ex = rule_moments(mdp, pol, rule)
    en = enumerate_moments(mdp, pol, lambda path, p: rule_estimate(path, p, rule, b),
                           rule.horizons)
    assert en.tail_mass == 0.0
    # both exact: the sums differ only by rounding of O(100) terms of size O(10)
    assert np.allclose(ex.mean, en.mean, rtol=0, atol=1e-12)
    assert ex.second_moment == pytest.approx(en.second_moment, rel=1e-12)


def test_enumeration_refuses_up_front_beyond_its_path_count():
    mdp = random_mdp(4, 3, gamma=0.9, rng=0)
    pol = SoftmaxPolicy(np.zeros((4, 3)))
    calls = []
    with pytest.raises(ValueError, match=r"enumeration needs .* path evaluations"):
        enumerate_moments(mdp, pol, lambda path, p: calls.append(1) or np.zeros(12),
                          FixedHorizon(12), max_paths=10_000)
    assert calls == []


# ------------------------------------------------------------------------------------- baselines
def _ugpomdp_v():
    """UGPOMDP with the state baseline V^pi -- in five lines, as the README shows."""
    return TrajectoryEstimator(
        "ugpomdp_v", lambda mdp: TrajectoryRule(
            "tail", 1.0, GeometricHorizon(1 - mdp.gamma),
            baseline=lambda mdp, pol: evaluate(mdp, pol).V), unbiased=True)


def test_ugpomdp_with_the_state_baseline_v_is_exactly_unbiased(suite_cases):
    est = _ugpomdp_v()
    for name, (mdp, pol) in suite_cases.items():
        m = est.moments(mdp, pol)
        # exact to rounding of the solves (relative ~1e-15 on these MDPs)
        assert np.linalg.norm(m.bias) <= 1e-12 * np.linalg.norm(m.gradient), name


def test_the_v_baseline_lowers_ugpomdp_second_moment_on_the_suite(suite_cases):
    """Claimed, not guaranteed: V^pi is not the variance-optimal baseline. On the suite it holds
    everywhere; the test names any MDP where it would not."""
    plain, with_v = estimators.make("ugpomdp"), _ugpomdp_v()
    worse = [name for name, (mdp, pol) in suite_cases.items()
             if with_v.moments(mdp, pol).second_moment > plain.moments(mdp, pol).second_moment]
    assert worse == []


def test_a_state_action_baseline_is_biased_by_exactly_its_expected_score_weight():
    """E[sum_t beta^t b(s_t,a_t) psi_t] = sum_x d_t(x) b(x) psi_x: the exact bias, two ways."""
    mdp = random_mdp(3, 2, gamma=0.8, rng=2)
    pol = SoftmaxPolicy(np.random.default_rng(3).standard_normal((3, 2)))
    b = np.random.default_rng(4).standard_normal((3, 2))
    rule = TrajectoryRule("tail", 1.0, GeometricHorizon(1 - mdp.gamma), baseline=b)
    m = rule_moments(mdp, pol, rule)
    # independent: -sum_t gamma^t E[b psi] = -(1/(1-gamma)) sum_s d_rho(s) sum_a pi b psi
    occ = evaluate(mdp, pol).occupancy / (1 - mdp.gamma)
    expected_bias = -pol.score_sum(occ * b)
    assert np.allclose(m.bias, expected_bias, rtol=0, atol=1e-12)   # rounding of two solves
    assert np.linalg.norm(m.bias) > 1e-2                             # really biased
    est = TrajectoryEstimator("sa_baseline", lambda _: rule)
    mc = est.monte_carlo(mdp, pol, 200_000, rng=11)
    # Monte Carlo agrees with the exact (biased) mean at FWER 1e-3 ...
    assert not compare_to_exact(mc, m, 1e-3).reject
    # ... and rejects the unbiased hypothesis (the power check of the same test)
    assert compare_to_exact(mc, m, 1e-3, mean=m.gradient, check=("mean",)).reject


@pytest.mark.parametrize("kind, law", [("tail", GeometricHorizon(0.1)), ("total", FixedHorizon(5)),
                                       ("q", TwoPhaseHorizon(GeometricHorizon(0.1),
                                                             DiscreteHorizon([0.5, 0.25, 0.25])))])
def test_monte_carlo_of_baseline_rules_agrees_with_their_exact_moments(kind, law):
    """FWER 1e-3 per rule (3 rules: 3e-3 for the file); the power check is the next test."""
    mdp = random_mdp(3, 2, gamma=0.9, rng=7)
    pol = SoftmaxPolicy(np.random.default_rng(8).standard_normal((3, 2)))
    rule = TrajectoryRule(kind, 0.95, law, baseline=lambda m, p: evaluate(m, p).V)
    est = TrajectoryEstimator("mine", lambda _: rule)
    cmp = compare_to_exact(est.monte_carlo(mdp, pol, 400_000, rng=5), est.moments(mdp, pol), 1e-3)
    assert not cmp.reject, cmp.summary()


def test_monte_carlo_comparison_rejects_moments_of_the_rule_without_its_baseline():
    """Power: the sampler's baseline really reaches the estimates."""
    mdp = random_mdp(3, 2, gamma=0.9, rng=7)
    pol = SoftmaxPolicy(np.random.default_rng(8).standard_normal((3, 2)))
    V = evaluate(mdp, pol).V
    rule = TrajectoryRule("tail", 1.0, GeometricHorizon(0.1), baseline=V)
    est = TrajectoryEstimator("mine", lambda _: rule)
    wrong = rule_moments(mdp, pol, TrajectoryRule("tail", 1.0, GeometricHorizon(0.1)))
    assert compare_to_exact(est.monte_carlo(mdp, pol, 400_000, rng=5), wrong, 1e-3).reject


def test_a_zero_baseline_samples_the_same_estimates_as_none():
    mdp = random_mdp(3, 2, gamma=0.9, rng=7)
    pol = SoftmaxPolicy(np.random.default_rng(8).standard_normal((3, 2)))
    for kind, law in (("tail", GeometricHorizon(0.2)), ("q", TwoPhaseHorizon(FixedHorizon(2),
                                                                             FixedHorizon(3)))):
        a = TrajectoryEstimator("a", lambda _: TrajectoryRule(kind, 0.9, law))
        b = TrajectoryEstimator("b", lambda _: TrajectoryRule(kind, 0.9, law, baseline=np.zeros(3)))
        sa, sb = a.sample(mdp, pol, 2000, rng=1), b.sample(mdp, pol, 2000, rng=1)
        assert np.array_equal(sa.lengths, sb.lengths)
        assert np.allclose(sa.grads, sb.grads, rtol=0, atol=0)   # x - 0 is x exactly


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_baseline_estimates_are_bitwise_the_same_in_both_engine_backends(backend):
    pytest.importorskip("numba")
    mdp = random_mdp(5, 3, gamma=0.9, rng=1)
    pol = SoftmaxPolicy(np.random.default_rng(2).standard_normal((5, 3)))
    b = np.random.default_rng(3).standard_normal((5, 3))
    for kind, law in (("tail", GeometricHorizon(0.2)), ("total", FixedHorizon(4)),
                      ("q", TwoPhaseHorizon(GeometricHorizon(0.3), GeometricHorizon(0.2)))):
        est = TrajectoryEstimator("e", lambda _: TrajectoryRule(kind, 0.9, law, baseline=b))
        ref = est.with_backend("numpy").monte_carlo(mdp, pol, 5000, rng=4)
        got = est.with_backend(backend).monte_carlo(mdp, pol, 5000, rng=4, chunk_size=1000)
        assert np.array_equal(ref.mean, got.mean) and ref.second_moment == got.second_moment


# ------------------------------------------------------------------------------ bad rules
def test_an_infinite_second_moment_is_refused_naming_the_condition():
    mdp = random_mdp(3, 2, gamma=0.9, rng=0)
    pol = SoftmaxPolicy(np.zeros((3, 2)))
    rule = TrajectoryRule("tail", 1.2, GeometricHorizon(0.2))          # p beta^2 = 1.152
    with pytest.raises(InfiniteMomentError, match=r"second moment is infinite .*p\*beta\^2 = 1.152"):
        rule_moments(mdp, pol, rule)
    finite = TrajectoryRule("tail", 1.1, GeometricHorizon(0.2))        # p beta^2 = 0.968 < 1
    assert np.isfinite(rule_moments(mdp, pol, finite).second_moment)


@pytest.mark.parametrize("pmf, match", [([0.5, 0.6], "sums to"), ([], "non-empty"),
                                        ([0.5, -0.5, 1.0], "non-negative"),
                                        ("abc", "probabilities")])
def test_a_malformed_discrete_horizon_is_refused(pmf, match):
    with pytest.raises(ValueError, match=match):
        DiscreteHorizon(pmf)


@pytest.mark.parametrize("baseline, match", [(np.zeros(5), r"shape \(5,\)"),
                                             (np.full(3, np.nan), "non-finite"),
                                             (lambda m, p: np.zeros((2, 2)), r"shape \(2, 2\)")])
def test_a_baseline_of_the_wrong_shape_or_not_finite_is_refused(baseline, match):
    mdp = random_mdp(3, 2, gamma=0.9, rng=0)
    rule = TrajectoryRule("tail", 1.0, GeometricHorizon(0.1), baseline=baseline)
    with pytest.raises(ValueError, match=match):
        rule_moments(mdp, SoftmaxPolicy(np.zeros((3, 2))), rule)


def test_a_discrete_horizon_draws_its_pmf():
    """Chi-square goodness of fit at level 1e-3 (5 cells), and its power against a shifted pmf."""
    from upg_theory.distributions import chi2_sf

    law = DiscreteHorizon([0.1, 0.0, 0.4, 0.2, 0.3])
    h = law.draw(np.random.default_rng(0), 100_000)[:, 0]
    obs = np.bincount(h, minlength=6)[1:]
    keep = law.pmf > 0
    for pmf, should_reject in ((law.pmf, False), (np.array([0.12, 0.0, 0.38, 0.2, 0.3]), True)):
        exp = 100_000 * pmf
        stat = float(np.sum((obs[keep] - exp[keep]) ** 2 / exp[keep]))
        assert (chi2_sf(stat, int(keep.sum()) - 1) < 1e-3) == should_reject
    assert obs[1] == 0 and law.mean_length() == pytest.approx(3.6, rel=1e-15)   # 0.1 + 1.2 + 0.8 + 1.5


@settings(max_examples=15, deadline=None)
@given(case=any_mdp_and_policy(max_states=3, max_actions=2), data=st.data())
def test_rule_moments_of_a_log_linear_policy_equal_the_dense_engine_of_the_paper(case, data):
    """The general recursion with explicit scores vs the dedicated recursion for log-linear policies."""
    mdp, _ = case
    pol = data.draw(log_linear_policies(mdp.n_states, mdp.n_actions))
    est = estimators.make("alpha_ugpomdp", alpha=0.5)
    ded = est.moments(mdp, pol)
    gen = rule_moments(mdp, pol, est.rule(mdp), engine="recursion")
    assert _close(gen.mean, ded.mean, max(np.abs(ded.mean).max(), 1e-300))
    assert gen.second_moment == pytest.approx(ded.second_moment, rel=AGREE_RTOL, abs=1e-300)


@pytest.fixture(scope="module")
def suite_cases():
    """The built-in suite of ``upg-theory verify`` (seed 0): every MDP with its policy."""
    from upg_theory.verify.suite import build_mdps

    return {name: (s.mdp, SoftmaxPolicy(s.theta)) for name, s in build_mdps(seed=0).items()}
