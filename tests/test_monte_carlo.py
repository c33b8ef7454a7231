"""Monte Carlo of every estimator agrees with its exact moments, and the test used can say no.

Statistical design (see :mod:`upg_theory.statistics`): each agreement check is one Bonferroni
family of ``d + 2`` two-sided z-tests (``d`` mean coordinates, ``E||g||^2``, ``E[length]``) at
family-wise error rate ``ALPHA_FW = 1e-3``. The default run has 25 families that a correct
implementation must pass (16 estimator x MDP cases, 4 centring checks against grad J, 2 GPOMDP
self-consistency checks in the power test, batch, log-linear and sparse/two-stage), so it fails
with probability at most 2.5e-2 for a random choice of seeds; the seeds are fixed, so the run is
deterministic. The level of the E||g||^2 z-test is asymptotic; it is liberal for the heavy-tailed
geometric-horizon estimators at small n, hence n = 5e5 (measured: nominal at n = 2e5, see the
slow calibration test). The power checks use the same test at the same sample sizes.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tabular_mdps import LogLinearPolicy, SoftmaxPolicy, policy_gradient, random_mdp
from upg_theory import estimators
from upg_theory import exact_moments, sampling
from upg_theory.estimators import MonteCarlo, Sample
from upg_theory.sampling import GeometricHorizon, TrajectoryRule
from upg_theory.statistics import compare_to_exact, geometric_gof

ALPHA_FW = 1e-3

#: Trajectories per agreement check (about 1e7 transitions at most, ~1 s). Large because the
#: z-test of E||g||^2 is liberal for the heavy-tailed geometric-horizon estimators at small n (see
#: upg_theory.statistics: measured 7% instead of 5% at n = 2e4, nominal at n = 2e5).
N_MC = 500_000


def _mdp_a():
    """Dense Dirichlet MDP, S = 3, A = 2, gamma = 0.8."""
    return random_mdp(3, 2, gamma=0.8, rng=11), SoftmaxPolicy(
        np.random.default_rng(1).standard_normal((3, 2)))


def _mdp_b():
    """Garnet MDP (2 successors per pair), S = 5, A = 3, gamma = 0.6."""
    return random_mdp(5, 3, gamma=0.6, branching=2, rng=12), SoftmaxPolicy(
        np.random.default_rng(2).standard_normal((5, 3)))


MDPS = {"dense_g08": _mdp_a, "garnet_g06": _mdp_b}

CONFIGS = [("reinforce", {}), ("gpomdp", {"horizon": 3}), ("pgt", {}), ("ugpomdp", {}),
           ("alpha_ugpomdp", {"alpha": 0.5}), ("qpgt", {}), ("alpha_qpgt", {"alpha": 0.3}),
           ("rpg", {})]


def _assert_consistent_with_power(res, mom):
    """``res`` does not reject, and the test resolves a 10% error in each tested quantity."""
    assert not res.reject, res.summary()
    # power at this n: the smallest deviation the test rejects (critical_z * se) must be below
    # 10% of the exact magnitude, i.e. the agreement is not bought with a too small sample
    zc = res.critical_z
    assert zc * res.test("second_moment").se < 0.1 * mom.second_moment
    # and a deviation of 10% of ||E g|| in any single coordinate of the mean
    se_max = max(t.se for t in res.tests if t.name.startswith("mean["))
    assert zc * se_max < 0.1 * float(np.linalg.norm(mom.mean))


# ----------------------------------------------------------------------------- agreement
@pytest.mark.parametrize("mdp_name", sorted(MDPS))
@pytest.mark.parametrize("name, params", CONFIGS)
def test_monte_carlo_agrees_with_exact_moments(name, params, mdp_name):
    mdp, pol = MDPS[mdp_name]()
    est = estimators.make(name, **params)
    mom = est.moments(mdp, pol)
    mc = est.monte_carlo(mdp, pol, N_MC, rng=zlib.crc32(f"{name}/{mdp_name}".encode()))
    res = compare_to_exact(mc, mom, ALPHA_FW)
    _assert_consistent_with_power(res, mom)


def test_unbiased_estimators_are_centred_on_the_exact_policy_gradient():
    # Lemmas 1-2 through the sampler alone: test the Monte Carlo mean against grad J (eq. 5)
    # directly; ALPHA_FW per estimator (4 families, FWER 4e-3 in total)
    mdp, pol = _mdp_a()
    G = policy_gradient(mdp, pol)
    for k, (name, params) in enumerate([("ugpomdp", {}), ("alpha_ugpomdp", {"alpha": 0.8}),
                                        ("qpgt", {}), ("rpg", {})]):
        mc = estimators.make(name, **params).monte_carlo(mdp, pol, N_MC, rng=500 + k)
        res = compare_to_exact(mc, None, ALPHA_FW, mean=G, check=("mean",))
        assert not res.reject, (name, res.summary())


def test_log_linear_policy_monte_carlo_agrees_with_exact_moments():
    mdp = random_mdp(4, 3, gamma=0.7, rng=13)
    rng = np.random.default_rng(3)
    pol = LogLinearPolicy(rng.standard_normal((4, 3, 5)), rng.standard_normal(5))
    est = estimators.make("alpha_ugpomdp", alpha=0.4)
    mom = est.moments(mdp, pol)
    res = compare_to_exact(est.monte_carlo(mdp, pol, N_MC, rng=31), mom, ALPHA_FW)
    _assert_consistent_with_power(res, mom)


def test_sparse_kernel_and_two_stage_sampler_agree_with_exact_moments():
    mdp = random_mdp(6, 2, gamma=0.75, branching=2, rng=14, sparse=True)
    pol = SoftmaxPolicy(np.random.default_rng(4).standard_normal((6, 2)))
    base = estimators.make("qpgt")
    est = estimators.TrajectoryEstimator("qpgt", base.rule, base.moments, method="two_stage")
    mom = base.moments(mdp, pol)
    res = compare_to_exact(est.monte_carlo(mdp, pol, N_MC, rng=32), mom, ALPHA_FW)
    _assert_consistent_with_power(res, mom)


def test_batch_estimator_moments_follow_eq32():
    mdp, pol = _mdp_b()
    est = estimators.make("ugpomdp").batch(4)
    mom = est.moments(mdp, pol)
    base = estimators.make("ugpomdp").moments(mdp, pol)
    # eq. (32) computed here from the one-trajectory moments: ||Eg||^2 + Var(g)/m
    mean_sq = float(base.mean @ base.mean)
    # closed form of the same exact numbers: a handful of roundings (no cancellation, the variance
    # is ~0.9 E||g||^2 here), so 1e-12; the length is m E[H], a single exact multiplication by 4
    assert mom.second_moment == pytest.approx(mean_sq + (base.second_moment - mean_sq) / 4,
                                              rel=1e-12)
    assert mom.expected_length == pytest.approx(4 * base.expected_length, rel=1e-15)
    res = compare_to_exact(est.monte_carlo(mdp, pol, N_MC // 4, rng=33), mom, ALPHA_FW)
    _assert_consistent_with_power(res, mom)


def test_batch_estimate_is_the_average_of_consecutive_trajectories():
    mdp, pol = _mdp_a()
    m = 8
    base = estimators.make("alpha_qpgt", alpha=0.2)
    b = base.batch(m).sample(mdp, pol, 700, rng=6)
    one = base.sample(mdp, pol, 700 * m, rng=6)
    d = one.grads.shape[1]
    # a mean of 8 numbers: 8 roundings of magnitude |g|
    np.testing.assert_allclose(b.grads, one.grads.reshape(700, m, d).mean(axis=1),
                               rtol=0, atol=1e-13 * np.abs(one.grads).max())
    np.testing.assert_array_equal(b.lengths, one.lengths.reshape(700, m).sum(axis=1))
    assert base.batch(2).batch(4).params["m"] == m


# ----------------------------------------------------------------------------- power
def test_comparison_rejects_gpomdp_with_horizon_two_against_the_policy_gradient():
    # GPOMDP is biased by truncation; tested as if unbiased (mean = grad J) it must be rejected
    for mdp, pol in (_mdp_a(), _mdp_b()):
        est = estimators.make("gpomdp", horizon=2)
        mom = est.moments(mdp, pol)
        mc = est.monte_carlo(mdp, pol, N_MC, rng=41)
        assert not compare_to_exact(mc, mom, ALPHA_FW).reject
        res = compare_to_exact(mc, mom, ALPHA_FW, mean=policy_gradient(mdp, pol))
        assert res.reject and any(t.startswith("mean[") for t in res.rejected), res.summary()


class _ShiftedGeometric(GeometricHorizon):
    """A wrong horizon law: H - 1 ~ Geom(q) + 1 (the horizon shifted by one)."""

    def draw(self, rng, n):
        return super().draw(rng, n) + 1


def test_comparison_rejects_a_sampler_with_the_horizon_shifted_by_one():
    mdp, pol = _mdp_a()
    wrong = estimators.TrajectoryEstimator(
        "ugpomdp_shifted",
        lambda m: TrajectoryRule(kind="tail", discount=1.0, horizons=_ShiftedGeometric(1 - m.gamma)))
    mom = estimators.make("ugpomdp").moments(mdp, pol)
    mc = wrong.monte_carlo(mdp, pol, N_MC, rng=42)
    res = compare_to_exact(mc, mom, ALPHA_FW)
    assert res.reject and "length" in res.rejected
    # also without the (trivially shifted) length: mean and second moment are wrong too
    res2 = compare_to_exact(mc, mom, ALPHA_FW, check=("mean", "second_moment"))
    assert res2.reject, res2.summary()


def test_comparison_rejects_qpgt_whose_q_estimate_misses_the_first_reward():
    # an off-by-one in Algorithm 4 (Q-hat starting at t = H1 instead of H1 - 1): kind "q" with
    # the pair recorded one step later is a different estimator and must be rejected
    mdp, pol = _mdp_b()

    class _Late(sampling.TwoPhaseGeometricHorizon):
        def starts(self, horizons):
            return np.minimum(horizons[:, 0], self.lengths(horizons) - 1)

    g = mdp.gamma
    wrong = estimators.TrajectoryEstimator(
        "qpgt_late", lambda m: TrajectoryRule(kind="q", discount=1.0, scale=1 / (1 - g),
                                              horizons=_Late(1 - g, 1 - g)))
    mom = estimators.make("qpgt").moments(mdp, pol)
    res = compare_to_exact(wrong.monte_carlo(mdp, pol, N_MC, rng=43), mom, ALPHA_FW,
                           check=("mean", "second_moment"))
    assert res.reject, res.summary()


# ----------------------------------------------------------------------------- streaming
@pytest.mark.parametrize("name, params", [("ugpomdp", {}), ("reinforce", {"horizon": 4}),
                                          ("alpha_qpgt", {"alpha": 0.6})])
def test_monte_carlo_is_bitwise_identical_for_every_chunk_size(name, params):
    mdp, pol = _mdp_a()
    est = estimators.make(name, **params)
    n = 5 * sampling.BLOCK_SIZE + 123
    ref = est.monte_carlo(mdp, pol, n, rng=77)
    for chunk in (1, sampling.BLOCK_SIZE, 2 * sampling.BLOCK_SIZE + 1, 10**7):
        mc = est.monte_carlo(mdp, pol, n, rng=77, chunk_size=chunk)
        for field in ("mean", "mean_se"):
            np.testing.assert_array_equal(getattr(mc, field), getattr(ref, field))
        for field in ("second_moment", "second_moment_se", "mean_length", "mean_length_se",
                      "variance", "second_moment_skewness", "n"):
            assert getattr(mc, field) == getattr(ref, field), field
    # and equal to the summary of the full sample drawn with the same seed
    full = MonteCarlo.from_sample(est.sample(mdp, pol, n, rng=77))
    np.testing.assert_array_equal(full.mean, ref.mean)
    assert full.second_moment == ref.second_moment


def test_streaming_moments_match_a_direct_two_pass_computation():
    mdp, pol = _mdp_b()
    s = estimators.make("qpgt").sample(mdp, pol, 3 * sampling.BLOCK_SIZE + 5, rng=9)
    mc = MonteCarlo.from_sample(s)
    g = s.grads
    x = np.einsum("ij,ij->i", g, g)
    n = g.shape[0]
    # direct formulas; merging blocks changes only the rounding (a few ulps of the sums over
    # ~1.2e4 draws, ~1e-13 relative): 1e-12 for means (atol 1e-14 for near-zero coordinates), 1e-14
    # for the mean length (integer sums, exact up to the final division). Chan's pairwise update of
    # central sums (M2, M3) vs numpy's two-pass central moments can differ by cancellation of order
    # eps * mean^2 / var (M2) and more for M3, hence 1e-10 for standard errors and variance and
    # 1e-9 for the skewness -- still ~6 orders below any formula error (a ddof or n off by one
    # changes them by >= 1/n ~ 8e-5).
    np.testing.assert_allclose(mc.mean, g.mean(axis=0), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(mc.mean_se, g.std(axis=0, ddof=1) / math.sqrt(n), rtol=1e-10)
    assert mc.second_moment == pytest.approx(x.mean(), rel=1e-12)
    assert mc.second_moment_se == pytest.approx(x.std(ddof=1) / math.sqrt(n), rel=1e-10)
    assert mc.variance == pytest.approx(g.var(axis=0, ddof=1).sum(), rel=1e-10)
    dx = x - x.mean()
    skew = (dx**3).mean() / (dx**2).mean() ** 1.5
    assert mc.second_moment_skewness == pytest.approx(skew, rel=1e-9)
    assert mc.mean_length == pytest.approx(s.lengths.mean(), rel=1e-14)


def test_single_trajectory_has_undefined_standard_errors():
    mdp, pol = _mdp_a()
    mc = estimators.make("ugpomdp").monte_carlo(mdp, pol, 1, rng=0)
    assert mc.n == 1 and np.all(np.isnan(mc.mean_se)) and math.isnan(mc.second_moment_se)


# ----------------------------------------------------------------------------- the test itself
def test_comparison_test_holds_its_family_wise_level_on_gaussian_data():
    # 400 replicates of d = 3 Gaussian coordinates + 2 scalars, true H0, FWER 0.2: Bonferroni
    # guarantees a rejection rate <= 0.2; allow 3 binomial standard errors (0.06) above it.
    # Power: a shift of 6 standard errors in one coordinate is rejected in >= 99% of replicates.
    rng = np.random.default_rng(2024)
    d, n, reps = 3, 2000, 400
    exact = exact_moments.Moments(mean=np.zeros(d), second_moment=float(d), expected_length=5.0)
    rejections = detections = 0
    for _ in range(reps):
        g = rng.standard_normal((n, d))
        L = 5 + rng.integers(-2, 3, n)
        rejections += compare_to_exact(Sample(g, L), exact, 0.2).reject
        g[:, 0] += 6.0 / math.sqrt(n)
        detections += compare_to_exact(Sample(g, L), exact, 0.2, check=("mean",)).reject
    assert rejections / reps <= 0.2 + 3 * math.sqrt(0.2 * 0.8 / reps)
    assert rejections > 0  # not vacuous: the level is used, not ~0
    assert detections / reps >= 0.99


def test_comparison_reports_structured_results_and_validates_input():
    mdp, pol = _mdp_a()
    est = estimators.make("gpomdp", horizon=3)
    mom = est.moments(mdp, pol)
    res = compare_to_exact(est.monte_carlo(mdp, pol, 20_000, rng=1), mom, 0.01)
    assert len(res.tests) == mom.mean.size + 2
    # Bonferroni split of 0.01 over d + 2 tests (one division): default approx rel 1e-6 suffices
    assert res.per_test_alpha == pytest.approx(0.01 / (mom.mean.size + 2))
    # fixed horizon: the length is deterministic (se = 0) and equal, so p = 1
    assert res.test("length").se == 0 and res.test("length").p_value == 1.0
    assert "FWER" in res.summary() and res.verdict in ("reject", "consistent")
    with pytest.raises(ValueError, match="alpha_fw"):
        compare_to_exact(res, mom, 1.5)
    with pytest.raises(ValueError, match="check"):
        compare_to_exact(est.monte_carlo(mdp, pol, 10, rng=1), mom, check=("bias",))


def test_geometric_gof_is_calibrated_and_has_power():
    # 200 replicates at level 0.05: rejection rate within 3 binomial s.e. of 0.05 under H0, and
    # a 5% relative error in p is detected at n = 20000 in >= 95% of replicates
    rng = np.random.default_rng(7)
    p = 0.85
    null = [geometric_gof(rng.geometric(1 - p, 5000), p).p_value < 0.05 for _ in range(200)]
    assert abs(np.mean(null) - 0.05) <= 3 * math.sqrt(0.05 * 0.95 / 200)
    alt = [geometric_gof(rng.geometric(1 - 0.95 * p, 20000), p).p_value < 0.05 for _ in range(40)]
    assert np.mean(alt) >= 0.95


@pytest.mark.slow
def test_second_moment_z_test_holds_its_level_for_heavy_tailed_ugpomdp_at_large_n():
    # ||g||^2 of UGPOMDP is very skewed; the studentised test is liberal at small n. At n = 2e5
    # its two-sided 5% level must hold: 300 replicates, rejection rate within 3 binomial standard
    # errors of 0.05 (a correct sampler fails this check with probability ~3e-3)
    mdp, pol = _mdp_a()
    est = estimators.make("ugpomdp")
    mom = est.moments(mdp, pol)
    gen = np.random.default_rng(99)
    reps = 300
    rej = sum(compare_to_exact(est.monte_carlo(mdp, pol, 200_000, rng=gen), mom, 0.05,
                               check=("second_moment",)).reject for _ in range(reps))
    assert abs(rej / reps - 0.05) <= 3 * math.sqrt(0.05 * 0.95 / reps)


# ----------------------------------------------------------------------------- slow sweep
@pytest.mark.slow
@settings(max_examples=20)
@given(seed=st.integers(0, 2**32 - 1), gamma=st.sampled_from([0.5, 0.7, 0.9]),
       alpha=st.sampled_from([0.0, 0.25, 0.5, 0.9]))
def test_monte_carlo_agrees_with_exact_on_random_mdps(seed, gamma, alpha):
    # each example: 2 families at FWER 1e-3 (40 families in all, FWER <= 4e-2 per run)
    rng = np.random.default_rng(seed)
    S, A = int(rng.integers(2, 6)), int(rng.integers(2, 4))
    mdp = random_mdp(S, A, gamma=gamma, rng=rng)
    pol = SoftmaxPolicy(2.0 * rng.standard_normal((S, A)))
    for name in ("alpha_ugpomdp", "alpha_qpgt"):
        est = estimators.make(name, alpha=alpha)
        mom = est.moments(mdp, pol)
        res = compare_to_exact(est.monte_carlo(mdp, pol, 10**6, rng=rng), mom, ALPHA_FW)
        assert not res.reject, (name, res.summary())
