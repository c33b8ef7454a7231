"""Tests of upg_theory.bounds against independent transcriptions of the paper's formulas.

Reference values are computed here, never taken from the module under test: the printed
expressions are transcribed again (in mpmath at high precision, or as plain floats where the
printed form is well conditioned), and the series of the proofs are summed directly.
"""

from __future__ import annotations

import math
import warnings

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import upg_theory.bounds as bounds

# The stable forms are ratios of sums of non-negative terms (about a dozen roundings, no
# subtraction of nearly equal numbers); their measured worst error against 160-digit mpmath is
# 3 ulp.  1e-14 (~45 ulp) leaves room for libm differences in log/expm1 without hiding a
# cancellation, which would cost many orders of magnitude near gamma -> 1, alpha -> 0.
RTOL_STABLE = 1e-14

# Working precision for the printed forms: at alpha = 1e-12, gamma = 0.9999 the two terms of
# eq. (30) are ~1e44 times larger than their sum, so 160 digits still leave > 100 correct digits,
# far beyond the 50 digits at which we compare.
MP_DPS = 160

EDGE_ALPHAS = (1e-12, 1e-8, 1e-4, 0.0)
EDGE_GAMMAS = (0.0, 0.5, 0.99, 0.999, 0.9999)

gammas_st = st.floats(min_value=0.0, max_value=0.9999, allow_nan=False)
alphas_interior_st = st.floats(min_value=1e-3, max_value=0.999, allow_nan=False)
positive_st = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False)


# ----------------------------------------------------------------------------------------
# independent transcriptions of the printed formulas (mpmath)
# ----------------------------------------------------------------------------------------
def mp_f1_printed(x, g):
    """Eq. (30) transcribed (mpmath arguments)."""
    return (((1 - x) ** 2 - (1 - x) * (x - g) - (x - g) ** 2) / ((1 - g) ** 2 * (1 - x) ** 3)
            + x * (x - g) * ((1 - x) + (1 - g * x)) / ((1 - x) ** 3 * (1 - g * x) ** 2))


def mp_f2_printed(x, g):
    """Eq. (31) transcribed (mpmath arguments)."""
    return ((1 - g) - 2 * (x - g)) / ((1 - g) * (1 - x) ** 2) + x * (x - g) / ((1 - x) ** 2 * (1 - g * x))


def mp_f1_at_one(g):
    """Value at x = 1: last line of (33) with the equality of (60), (1-g)/2 * (6/(1-g)^4 - 4/(1-g)^3)."""
    return (1 - g) / 2 * (6 / (1 - g) ** 4 - 4 / (1 - g) ** 3)


def mp_f2_at_one(g):
    """Value at x = 1: (1-g) * sum (k+1)^2 g^k with the equality of (59)."""
    return (1 - g) * (2 / (1 - g) ** 3 - 1 / (1 - g) ** 2)


def mp_f1_of(g, a):
    """f1(gamma^alpha) in mpmath for float gamma, alpha (x = 1 handled by its limit)."""
    G, A = mp.mpf(g), mp.mpf(a)
    X = G**A  # mpmath: 0**0 == 1
    return mp_f1_at_one(G) if X == 1 else mp_f1_printed(X, G)


def mp_f2_of(g, a):
    G, A = mp.mpf(g), mp.mpf(a)
    X = G**A
    return mp_f2_at_one(G) if X == 1 else mp_f2_printed(X, G)


def rel_err(value, ref):
    ref = mp.mpf(ref)
    return float(abs((mp.mpf(float(value)) - ref) / ref))


# ----------------------------------------------------------------------------------------
# f1, f2 equal the printed eqs. (30), (31)
# ----------------------------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(g=gammas_st, a=alphas_interior_st)
def test_f1_equals_printed_eq30_at_interior_points(g, a):
    x = g**a
    if x >= 1.0 or x < g:
        return  # x rounds to 1 only for gamma ~ 1 and tiny alpha; covered by the edge tests
    with mp.workdps(MP_DPS):
        ref = mp_f1_printed(mp.mpf(x), mp.mpf(g))
        assert rel_err(bounds.f1(x, g), ref) < RTOL_STABLE


@settings(max_examples=300, deadline=None)
@given(g=gammas_st, a=alphas_interior_st)
def test_f2_equals_printed_eq31_at_interior_points(g, a):
    x = g**a
    if x >= 1.0 or x < g:
        return
    with mp.workdps(MP_DPS):
        ref = mp_f2_printed(mp.mpf(x), mp.mpf(g))
        assert rel_err(bounds.f2(x, g), ref) < RTOL_STABLE


def test_printed_forms_in_float_agree_with_stable_forms_where_well_conditioned():
    # Away from x = 1 (1 - x >= 0.05) the printed forms lose at most ~ (1-g)/(1-x)^3 / f ~ 1e4 in
    # relative accuracy, i.e. ~1e-12; 1e-9 is a safe bound that still detects any wrong term.
    rng = np.random.default_rng(1)
    g = rng.uniform(0.0, 0.99, size=500)
    x = g + (1.0 - g) * rng.uniform(0.0, 0.95, size=500)
    x = np.minimum(x, 0.95)
    x = np.maximum(x, g)
    np.testing.assert_allclose(bounds.f1_printed(x, g), bounds.f1(x, g), rtol=1e-9)
    np.testing.assert_allclose(bounds.f2_printed(x, g), bounds.f2(x, g), rtol=1e-9)


# ----------------------------------------------------------------------------------------
# edges: alpha -> 0, alpha = 0, gamma -> 1, against mpmath at 50 digits
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("g", EDGE_GAMMAS)
@pytest.mark.parametrize("a", EDGE_ALPHAS)
def test_alpha_nu_matches_mpmath_printed_forms_at_edges(g, a):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow / divide / invalid warning anywhere
        v1 = bounds.nu("alpha_ugpomdp", g, alpha=a)
        v2 = bounds.nu("alpha_qpgt", g, alpha=a)
    assert np.isfinite(v1) and np.isfinite(v2)
    with mp.workdps(MP_DPS):
        ref1 = mp_f1_of(g, a)
        ref2 = mp_f2_of(g, a) / (1 - mp.mpf(g)) ** 2
        # 50-digit reference: the printed form at 160 digits agrees with itself at 200 digits
        with mp.workdps(200):
            ref1_hi = mp_f1_of(g, a)
        assert abs(ref1 - ref1_hi) / ref1_hi < mp.mpf(10) ** -50
        assert rel_err(v1, ref1) < RTOL_STABLE
        assert rel_err(v2, ref2) < RTOL_STABLE


@pytest.mark.parametrize("g", EDGE_GAMMAS)
@pytest.mark.parametrize("a", EDGE_ALPHAS)
def test_f1_f2_match_mpmath_at_edges_with_float_argument(g, a):
    x = g**a  # the float a caller would pass
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v1, v2 = bounds.f1(x, g), bounds.f2(x, g)
    with mp.workdps(MP_DPS):
        X, G = mp.mpf(x), mp.mpf(g)
        ref1 = mp_f1_at_one(G) if X == 1 else mp_f1_printed(X, G)
        ref2 = mp_f2_at_one(G) if X == 1 else mp_f2_printed(X, G)
        assert rel_err(v1, ref1) < RTOL_STABLE
        assert rel_err(v2, ref2) < RTOL_STABLE


@pytest.mark.parametrize("g", EDGE_GAMMAS)
@pytest.mark.parametrize("a", EDGE_ALPHAS)
def test_expected_horizon_matches_mpmath_at_edges(g, a):
    with mp.workdps(60):
        G, A = mp.mpf(g), mp.mpf(a)
        lemma = 1 / (1 - G ** (1 - A))  # Lemma 2
        sampled_q = 1 / (1 - G) + 1 / (1 - G ** (1 - A)) - 1  # E[H1 + H2 - 1], Algorithm 7
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert rel_err(bounds.expected_horizon("alpha_ugpomdp", g, alpha=a), lemma) < RTOL_STABLE
            assert rel_err(bounds.expected_horizon("alpha_qpgt", g, alpha=a), lemma) < RTOL_STABLE
            assert rel_err(bounds.expected_horizon("alpha_qpgt", g, alpha=a, convention="corollary3"),
                           2 * lemma) < RTOL_STABLE
            assert rel_err(bounds.expected_horizon("alpha_qpgt", g, alpha=a, convention="sampled"),
                           sampled_q) < RTOL_STABLE
            assert rel_err(bounds.expected_horizon("alpha_ugpomdp", g, alpha=a, convention="sampled"),
                           lemma) < RTOL_STABLE


@pytest.mark.parametrize("g", EDGE_GAMMAS)
def test_printed_nu_of_theorem6_matches_mpmath(g):
    with mp.workdps(60):
        G = mp.mpf(g)
        assert rel_err(bounds.nu("ugpomdp", g), 3 / (1 - G) ** 3) < RTOL_STABLE
        assert rel_err(bounds.nu("qpgt", g), 2 / (1 - G) ** 4) < RTOL_STABLE
        assert rel_err(bounds.nu("rpg", g), 2 / ((1 - G) ** 3 * (1 - G * mp.sqrt(G)))) < RTOL_STABLE
        assert rel_err(bounds.expected_horizon("rpg", g), 1 / (1 - mp.sqrt(G))) < RTOL_STABLE
        assert rel_err(bounds.expected_horizon("rpg", g, convention="sampled"),
                       1 / (1 - G) + 1 / (1 - mp.sqrt(G)) - 1) < RTOL_STABLE


def test_alpha_nu_is_continuous_at_alpha_zero():
    # f1, f2 are smooth in v = 1 - gamma^alpha ~ alpha |log gamma|; at alpha = 1e-15 the change is
    # ~1e-15 * |log gamma| / (1 - gamma) relative, so 1e-10 is generous but detects a jump.
    g = np.array([0.0, 0.3, 0.9, 0.999, 0.9999])
    for est in ("alpha_ugpomdp", "alpha_qpgt"):
        np.testing.assert_allclose(bounds.nu(est, g, alpha=1e-15), bounds.nu(est, g, alpha=0.0), rtol=1e-10)


# ----------------------------------------------------------------------------------------
# the other printed constants
# ----------------------------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(g=gammas_st, G2=positive_st, r=positive_st, a=alphas_interior_st)
def test_nu_equals_printed_eq29_with_G2_and_rmax(g, G2, r, a):
    with mp.workdps(MP_DPS):
        G, s = mp.mpf(g), mp.mpf(G2) * mp.mpf(r) ** 2
        cases = {
            ("ugpomdp", None): 3 * s / (1 - G) ** 3,
            ("qpgt", None): 2 * s / (1 - G) ** 4,
            ("rpg", None): 2 * s / ((1 - G) ** 3 * (1 - G * mp.sqrt(G))),
            ("alpha_ugpomdp", a): s * mp_f1_of(g, a),
            ("alpha_qpgt", a): s * mp_f2_of(g, a) / (1 - G) ** 2,
        }
        for (est, alpha), ref in cases.items():
            # G2 * r^2 adds 2 roundings to the stable core
            assert rel_err(bounds.nu(est, g, alpha=alpha, G2=G2, r_max=r), ref) < RTOL_STABLE


@settings(max_examples=100, deadline=None)
@given(g=gammas_st, G2=positive_st, F=positive_st, r=positive_st)
def test_smoothness_constant_equals_lemma3(g, G2, F, r):
    ref = r / (1 - g) ** 2 * (G2 + F)  # Lemma 3 as printed, plain floats (well conditioned)
    assert math.isclose(bounds.smoothness_constant(g, G2, F, r), ref, rel_tol=1e-14)  # a few roundings


def test_corollary2_rhs_equals_printed_eq20():
    rng = np.random.default_rng(2)
    for _ in range(200):
        J, K, m, L, n = rng.uniform(0.1, 10), rng.integers(1, 10**5), rng.integers(1, 50), \
            rng.uniform(0.1, 10), rng.uniform(0.1, 100)
        eta = rng.uniform(0.0, 1.0) * 2 / (L * (1 - 1 / m)) if m > 1 else rng.uniform(0.0, 10.0)
        d = 2 - L * eta * (1 - 1 / m)
        ref = 2 * J / (eta * K * d) + L * n * eta / (m * d)
        # plain float transcription; both sides round the same O(10) operations
        assert math.isclose(bounds.corollary2_rhs(J, eta, K, m, L, n), ref, rel_tol=1e-12)


def test_admissible_step_ranges_of_corollaries_2_and_3():
    lo, hi = bounds.admissible_step_range(4.0, 5)
    # 2/(L(1 - 1/m)) is three correctly rounded operations on both sides: rel 1e-15 (~4 ulp)
    assert lo == 0.0 and hi == pytest.approx(2 / (4.0 * (1 - 1 / 5)), rel=1e-15)
    _, hi3 = bounds.admissible_step_range(4.0, 5, which="corollary3")
    assert hi3 == pytest.approx(1 / (4.0 * (1 - 1 / 5)), rel=1e-15)
    assert bounds.admissible_step_range(4.0, 1)[1] == np.inf  # B = 0: any eta > 0
    with pytest.raises(ValueError, match="eta"):
        bounds.corollary2_rhs(1.0, 1.01 * hi, 10, 5, 4.0, 1.0)  # outside (0, 2/(L(1-1/m)))


def test_corollary3_schedule_achieves_eps_squared_in_eq20():
    rng = np.random.default_rng(3)
    for _ in range(200):
        g = rng.uniform(0.0, 0.999)
        eps = 10 ** rng.uniform(-3, 0)
        L = bounds.smoothness_constant(g, 1.0, 1.0, 1.0)
        n = bounds.nu("ugpomdp", g)
        J = rng.uniform(0.1, 10.0)
        mmax = 2 * n / eps**2
        m = rng.uniform(1.0, mmax)
        H = 1 / (1 - g)
        s = bounds.corollary3_schedule(eps, m, L, n, J, H)
        # printed choices (eqs. 46-50) transcribed; each side is a product/quotient of <= 8
        # correctly rounded factors (relative error <= 8 ulp ~ 2e-15), so 1e-14 (1e-13 for the
        # product of eta-, K- and H-based terms, 1e-15 for m_max = 2 nu / eps^2) is rounding-level
        assert math.isclose(s.eta, eps**2 * m / (2 * L * n), rel_tol=1e-14)
        assert math.isclose(s.K, 8 * J * L * n / (m * eps**4), rel_tol=1e-14)
        assert math.isclose(s.total_samples, 8 * L * n * J * H / eps**4, rel_tol=1e-13)
        assert s.batch_min == 1.0 and math.isclose(s.batch_max, mmax, rel_tol=1e-15)
        # the narrower interval of the proof holds, so (20) <= eps^2 (up to rounding, 1e-12)
        assert s.eta <= bounds.admissible_step_range(L, m, which="corollary3")[1] * (1 + 1e-12)
        assert bounds.corollary2_rhs(J, s.eta, s.K, m, L, n) <= eps**2 * (1 + 1e-12)
    with pytest.raises(ValueError, match="m must satisfy"):
        bounds.corollary3_schedule(0.1, 2 * 10.0 / 0.01 * 1.001, 1.0, 10.0, 1.0, 1.0)


def test_corollary3_schedule_bound_is_not_vacuous():
    # Power check for the previous test: the stepsize 4x the prescribed one breaks eps^2.
    g, eps, J = 0.9, 0.1, 1.0
    L, n = bounds.smoothness_constant(g, 1.0, 1.0, 1.0), bounds.nu("ugpomdp", g)
    s = bounds.corollary3_schedule(eps, 1.0, L, n, J, 10.0)
    assert bounds.corollary2_rhs(J, 4 * s.eta, s.K, 1.0, L, n) > eps**2


# ----------------------------------------------------------------------------------------
# Corollary 3 closed forms (51)-(53)
# ----------------------------------------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(g=gammas_st, G2=positive_st, F=positive_st, r=positive_st, eps=positive_st, J=positive_st)
def test_eqs51_to_53_equal_eq50_with_lemma_horizons(g, G2, F, r, eps, J):
    c = J * G2 * r**3 * (G2 + F) / eps**4
    sg = math.sqrt(g)
    printed = {  # transcribed from (51), (52), (53)
        "ugpomdp": 24 * c / (1 - g) ** 6,
        "qpgt": 16 * c / (1 - g) ** 7,
        "rpg": 16 * c / ((1 - g) ** 5 * (1 - sg) * (1 - g * sg)),
    }
    funcs = {"ugpomdp": bounds.eq51_ugpomdp_samples, "qpgt": bounds.eq52_qpgt_samples,
             "rpg": bounds.eq53_rpg_samples}
    for est, ref in printed.items():
        # plain float transcription; 1 - sqrt(g) in the RPG line loses up to ~(1-g)^-1 ulp-ish
        # relative accuracy for g near 1, so compare at 1e-10 there.
        assert math.isclose(funcs[est](J, G2, F, r, g, eps), ref, rel_tol=1e-10)
        recomputed = bounds.sample_complexity(est, J, G2, F, r, g, eps, eh_convention="lemma")
        assert math.isclose(recomputed, funcs[est](J, G2, F, r, g, eps), rel_tol=1e-13)


def test_eqs52_53_do_not_use_the_horizon_stated_in_the_proof_of_corollary3():
    # The text before (51) says E[H] = 2/(1-g) for Q-PGT and 2/(1-sqrt g) for RPG; with those
    # values (50) is exactly twice (52) and (53).  (Finding: (52), (53) use Lemma 1/2 horizons.)
    g, args = 0.97, (1.0, 1.0, 0.5, 1.0)
    for est, printed in (("qpgt", bounds.eq52_qpgt_samples), ("rpg", bounds.eq53_rpg_samples)):
        cor3 = bounds.sample_complexity(est, *args, g, 0.1, eh_convention="corollary3")
        # a ratio of two products of ~10 rounded factors (no cancellation at g = 0.97): 1e-13
        assert math.isclose(cor3 / printed(*args, g, 0.1), 2.0, rel_tol=1e-13)
    cor3_u = bounds.sample_complexity("ugpomdp", *args, g, 0.1, eh_convention="corollary3")
    assert math.isclose(cor3_u, bounds.eq51_ugpomdp_samples(*args, g, 0.1), rel_tol=1e-13)


# ----------------------------------------------------------------------------------------
# identities stated in the paper
# ----------------------------------------------------------------------------------------
def test_f2_at_sqrt_gamma_equals_part_v_closed_form():
    g = np.linspace(0.0, 0.9999, 101)
    ref = (1 + g) / ((1 - g) * (1 - g * np.sqrt(g)))  # Part V, last line; well conditioned for g <= 0.9999
    np.testing.assert_allclose(bounds.f2(np.sqrt(g), g), ref, rtol=1e-11)  # 1 - g sqrt(g) loses ~1e-12


def test_rpg_unrelaxed_nu_equals_alpha_qpgt_at_one_half():
    g = np.linspace(0.0, 0.9999, 101)
    np.testing.assert_allclose(bounds.nu("rpg", g, form="unrelaxed"), bounds.nu("alpha_qpgt", g, alpha=0.5),
                               rtol=RTOL_STABLE)


def test_printed_rpg_nu_exceeds_alpha_qpgt_half_by_two_over_one_plus_gamma():
    # Eq. (29) lists RPG as alpha-QPGT with alpha = 1/2 but prints 2/((1-g)^3 (1-g sqrt g)),
    # whereas f2(sqrt g)/(1-g)^2 = (1+g)/(...): the printed value uses 1 + g <= 2 (finding).
    g = np.linspace(0.0, 0.9999, 101)
    ratio = bounds.nu("rpg", g) / bounds.nu("alpha_qpgt", g, alpha=0.5)
    np.testing.assert_allclose(ratio, 2 / (1 + g), rtol=RTOL_STABLE)
    assert np.all(ratio[g < 0.99] > 1.005)  # they really differ: not an identity


def test_alpha_zero_extension_is_the_unrelaxed_ugpomdp_and_qpgt_value():
    g = np.linspace(0.0, 0.9999, 101)
    np.testing.assert_allclose(bounds.nu("alpha_ugpomdp", g, alpha=0.0), 3 / (1 - g) ** 3 - 2 / (1 - g) ** 2,
                               rtol=1e-11)  # reference subtracts: loses ~ 2/3 (1-g)^-1 ulp ~ 1e-12
    np.testing.assert_allclose(bounds.nu("alpha_ugpomdp", g, alpha=0.0), bounds.nu("ugpomdp", g, form="unrelaxed"),
                               rtol=RTOL_STABLE)
    np.testing.assert_allclose(bounds.nu("alpha_qpgt", g, alpha=0.0), bounds.nu("qpgt", g, form="unrelaxed"),
                               rtol=RTOL_STABLE)
    # and they are strictly below the printed values (the printed nu is not continuous at alpha=0)
    assert np.all(bounds.nu("alpha_ugpomdp", g, alpha=0.0) < bounds.nu("ugpomdp", g))
    assert np.all(bounds.nu("alpha_qpgt", g, alpha=0.0) < bounds.nu("qpgt", g))


def test_f1_f2_at_x_equal_gamma_reduce_to_inverse_powers_of_one_minus_gamma():
    """x = gamma kills every (x - gamma) term of eqs. (30), (31): f1 = (1-g)^-3, f2 = (1-g)^-2."""
    g = np.linspace(0.0, 0.999, 50)
    np.testing.assert_allclose(bounds.f1(g, g), 1 / (1 - g) ** 3, rtol=RTOL_STABLE)
    np.testing.assert_allclose(bounds.f2(g, g), 1 / (1 - g) ** 2, rtol=RTOL_STABLE)


def test_alpha_nu_decreases_in_alpha_fig1_fig6_observation():
    a = np.linspace(0.0, 0.999, 400)[None, :]
    g = np.linspace(0.0, 0.999, 60)[1:, None]
    for est in ("alpha_ugpomdp", "alpha_qpgt"):
        assert np.all(np.diff(bounds.nu(est, g, alpha=a), axis=1) < 0)


def test_remark9_factor_forms_agree_and_tend_to_three():
    g = np.linspace(0.0, 0.9999, 201)
    s = np.sqrt(g)
    chain = [  # the lines of Remark 9, transcribed
        (1 - g) * (1 - g * s) / (2 * (1 - s) ** 2),
        (1 + s) * (1 + g + s) / 2,
        (1 + 2 * g + 2 * s + g * s) / 2,
    ]
    for form in ("printed", "ratio"):
        for ref in chain:
            # the first transcription subtracts (1 - sqrt g) directly: ~1e-12 near g = 0.9999
            np.testing.assert_allclose(bounds.remark9_factor(g, form=form), ref, rtol=1e-10)
    assert abs(bounds.remark9_factor(1 - 1e-12) - bounds.REMARK9_LIMIT) < 1e-11  # slope ~ 3
    assert bounds.REMARK9_LIMIT == 3.0


def test_remark10_factor_forms_agree_and_tend_to_four_thirds():
    g = np.linspace(0.0, 0.9999, 201)
    s = np.sqrt(g)
    chain = [
        (1 - g) ** 2 / ((1 - s) * (1 - g * s)),
        (1 + s) ** 2 / (1 + s + g),
        1 + s / (1 + s + g),
    ]
    for form in ("printed", "ratio"):
        for ref in chain:
            np.testing.assert_allclose(bounds.remark10_factor(g, form=form), ref, rtol=1e-10)
    with mp.workdps(30):
        G = 1 - mp.mpf(10) ** -12
        ref = 1 + mp.sqrt(G) / (1 + mp.sqrt(G) + G)
        # d/dG [1 + s/(1 + s + G)] vanishes at G = 1 (s = sqrt G), so the limit is approached
        # quadratically: |ref - 4/3| ~ 1e-24 at 1 - G = 1e-12; 1e-12 is a loose but safe bound
        assert abs(ref - mp.mpf(4) / 3) < 1e-12
    # the float evaluation at g = 1 - 1e-12 carries ~1e-12 relative error from 1 - g (1 - sqrt g)
    # in the printed form, times an O(1) factor: 1e-11
    assert abs(bounds.remark10_factor(1 - 1e-12) - bounds.REMARK10_LIMIT) < 1e-11
    # the limit is the float nearest 4/3: within half an ulp (1.1e-16 relative)
    assert bounds.REMARK10_LIMIT == pytest.approx(4 / 3, rel=1e-16)


# ----------------------------------------------------------------------------------------
# series of the proofs summed directly (independent evidence)
# ----------------------------------------------------------------------------------------
def _kmax(p, tol=1e-18):
    return int(np.ceil(np.log(tol) / np.log(p))) + 200 if p > 0 else 50


@pytest.mark.parametrize("g", [0.0, 0.3, 0.9, 0.99])
def test_lemma7_sums_equal_direct_summation(g):
    k = np.arange(_kmax(g) + 1, dtype=float)
    w = g**k
    # truncation error ~ g^kmax * poly(kmax) < 1e-15 relative; summation error ~ kmax ulp
    assert math.isclose(bounds.lemma7_eq58(g), np.sum((k + 1) * w), rel_tol=1e-12)
    assert math.isclose(bounds.lemma7_eq59(g), np.sum((k + 1) ** 2 * w), rel_tol=1e-12)
    assert math.isclose(bounds.lemma7_eq60(g), np.sum((k + 1) ** 2 * (k + 2) * w), rel_tol=1e-12)
    for K in (0, 1, 7, 100):
        direct = float(np.sum((k[: K + 1] + 1) * w[: K + 1]))
        assert math.isclose(bounds.lemma7_eq57(g, K), direct, rel_tol=1e-12, abs_tol=1e-300)


@pytest.mark.parametrize("g", [0.0, 0.5, 0.9, 0.99])
@pytest.mark.parametrize("a", [0.0, 0.01, 0.25, 0.5, 0.9])
def test_alpha_nu_equals_proof_series_summed_directly(g, a):
    # Part III, 3rd-to-last line of (39): (1-p) sum_k p^k (sum_{t<=k} y^t)(sum_{t<=k} (t+1) y^t);
    # Part IV, line 5 of (43): (1-p) sum_k p^k (sum_{t<=k} y^t)^2, with p = g^(1-a), y = g^a.
    p, y = g ** (1 - a), g**a
    k = np.arange(_kmax(p) + 1, dtype=float)
    yt = y**k if y > 0 else (k == 0).astype(float)
    s0 = np.cumsum(yt)
    s1 = np.cumsum((k + 1) * yt)
    pk = p**k if p > 0 else (k == 0).astype(float)
    series1 = (1 - p) * np.sum(pk * s0 * s1)
    series2 = (1 - p) * np.sum(pk * s0**2)
    # truncation < 1e-16 relative; summation of ~1e4 positive terms ~1e-12
    assert math.isclose(bounds.nu("alpha_ugpomdp", g, alpha=a), series1, rel_tol=1e-11)
    assert math.isclose(bounds.nu("alpha_qpgt", g, alpha=a), series2 / (1 - g) ** 2, rel_tol=1e-11)


@pytest.mark.parametrize("g", [0.0, 0.5, 0.9, 0.99])
def test_unrelaxed_nu_equals_proof_series_summed_directly(g):
    k = np.arange(_kmax(g) + 1, dtype=float)
    w = g**k if g > 0 else (k == 0).astype(float)
    # (33), 3rd-to-last line: (1-g) sum g^k (k+1) sum_{t<=k} (t+1); (37): (1-g) sum g^k (k+1)^2
    s33 = (1 - g) * np.sum(w * (k + 1) * (k + 1) * (k + 2) / 2)
    s37 = (1 - g) * np.sum(w * (k + 1) ** 2)
    assert math.isclose(bounds.nu("ugpomdp", g, form="unrelaxed"), s33, rel_tol=1e-11)
    assert math.isclose(bounds.nu("qpgt", g, form="unrelaxed"), s37 / (1 - g) ** 2, rel_tol=1e-11)
    assert bounds.nu("ugpomdp", g) >= s33 and bounds.nu("qpgt", g) >= s37 / (1 - g) ** 2


@pytest.mark.parametrize("g", [0.0, 0.5, 0.9, 0.99])
@pytest.mark.parametrize("a", [0.0, 0.3, 0.5])
def test_expected_horizon_equals_geometric_mean_summed_directly(g, a):
    p = g ** (1 - a)
    k = np.arange(_kmax(p) + 1, dtype=float)
    pmf = (1 - p) * (p**k if p > 0 else (k == 0).astype(float))  # Pr(H - 1 = k)
    EH = np.sum((k + 1) * pmf)
    k1 = np.arange(_kmax(g) + 1, dtype=float)
    pmf1 = (1 - g) * (g**k1 if g > 0 else (k1 == 0).astype(float))
    EH1 = np.sum((k1 + 1) * pmf1)
    tol = 1e-11  # summation of ~1e4 positive terms
    assert math.isclose(bounds.expected_horizon("alpha_ugpomdp", g, alpha=a), EH, rel_tol=tol)
    assert math.isclose(bounds.expected_horizon("alpha_qpgt", g, alpha=a, convention="sampled"),
                        EH1 + EH - 1, rel_tol=tol)


def test_sampled_horizon_differs_from_corollary3_text_for_rpg():
    # Algorithm 7 draws H1 - 1 ~ Geom(1 - g), so E[H1] = 1/(1-g), not 1/(1-sqrt g) (finding).
    g = 0.99
    sampled = bounds.expected_horizon("rpg", g, convention="sampled")
    cor3 = bounds.expected_horizon("rpg", g, convention="corollary3")
    # plain floats: 1 - sqrt(0.99) loses ~2 digits (1/(1 - sqrt g) ~ 200), hence 1e-12 and 1e-13
    assert math.isclose(sampled, 1 / (1 - g) + 1 / (1 - math.sqrt(g)) - 1, rel_tol=1e-12)
    assert cor3 > 1.3 * sampled  # 399.0 vs 298.5: far apart at g = 0.99
    assert math.isclose(bounds.expected_horizon("qpgt", g, convention="sampled"), (1 + g) / (1 - g), rel_tol=1e-13)


def test_fixed_horizon_estimators_have_expected_horizon_equal_to_their_horizon():
    for est in bounds.FIXED_HORIZON_ESTIMATORS:
        assert bounds.expected_horizon(est, 0.9, horizon=17, convention="sampled") == 17.0
    out = bounds.expected_horizon("gpomdp", np.array([0.5, 0.9]), horizon=10)
    np.testing.assert_array_equal(out, [10.0, 10.0])


# ----------------------------------------------------------------------------------------
# broadcasting
# ----------------------------------------------------------------------------------------
def test_broadcasting_gives_outer_shape_and_matches_scalar_calls():
    g = np.array([0.0, 0.5, 0.99, 0.9999])[:, None]
    a = np.array([0.0, 1e-8, 0.3, 0.75, 0.99])[None, :]
    x = g**a
    checks = {
        "f1": (bounds.f1(x, g), lambda i, j: bounds.f1(float(x[i, j]), float(g[i, 0]))),
        "f2": (bounds.f2(x, g), lambda i, j: bounds.f2(float(x[i, j]), float(g[i, 0]))),
        "nu": (bounds.nu("alpha_ugpomdp", g, alpha=a),
               lambda i, j: bounds.nu("alpha_ugpomdp", float(g[i, 0]), alpha=float(a[0, j]))),
        "eh": (bounds.expected_horizon("alpha_qpgt", g, alpha=a, convention="sampled"),
               lambda i, j: bounds.expected_horizon("alpha_qpgt", float(g[i, 0]), alpha=float(a[0, j]),
                                                    convention="sampled")),
    }
    for name, (arr, scalar) in checks.items():
        assert arr.shape == (4, 5), name
        assert arr.dtype == np.float64, name
        for i in range(4):
            for j in range(5):
                assert arr[i, j] == scalar(i, j), name  # same operations: bit-identical
    nu_g2 = bounds.nu("alpha_qpgt", 0.9, alpha=0.5, G2=np.array([1.0, 2.0])[:, None], r_max=np.array([1.0, 3.0]))
    assert nu_g2.shape == (2, 2)
    # nu is linear in G2 r_max^2: the ratios are exact up to two roundings (product, quotient)
    np.testing.assert_allclose(nu_g2 / nu_g2[0, 0], [[1, 9], [2, 18]], rtol=1e-15)


def test_scalar_input_returns_numpy_scalar():
    assert isinstance(bounds.nu("ugpomdp", 0.9), np.float64)
    assert np.ndim(bounds.f1(0.95, 0.9)) == 0


# ----------------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad_gamma", [1.0, -0.1, 1.5, float("nan"), float("inf")])
def test_gamma_outside_unit_interval_raises(bad_gamma):
    with pytest.raises(ValueError, match="gamma"):
        bounds.nu("ugpomdp", bad_gamma)
    with pytest.raises(ValueError, match="gamma"):
        bounds.expected_horizon("ugpomdp", bad_gamma)
    with pytest.raises(ValueError, match="gamma"):
        bounds.smoothness_constant(bad_gamma, 1.0, 1.0, 1.0)


@pytest.mark.parametrize("bad_alpha", [1.0, -1e-9, 2.0, float("nan")])
def test_alpha_outside_unit_interval_raises(bad_alpha):
    with pytest.raises(ValueError, match="alpha"):
        bounds.nu("alpha_ugpomdp", 0.9, alpha=bad_alpha)
    with pytest.raises(ValueError, match="alpha"):
        bounds.expected_horizon("alpha_qpgt", 0.9, alpha=np.array([0.1, bad_alpha]))


@pytest.mark.parametrize("name", ["G2", "r_max"])
def test_negative_constants_in_nu_raise(name):
    with pytest.raises(ValueError, match=name):
        bounds.nu("qpgt", 0.9, **{name: -1.0})


@pytest.mark.parametrize("name", ["G2", "F", "r_max"])
def test_negative_constants_in_smoothness_raise(name):
    kw = {"G2": 1.0, "F": 1.0, "r_max": 1.0, name: -0.5}
    with pytest.raises(ValueError, match=name):
        bounds.smoothness_constant(0.9, **kw)


def test_unknown_estimator_lists_valid_names():
    with pytest.raises(ValueError, match="ugpomdp, qpgt, alpha_ugpomdp, alpha_qpgt, rpg"):
        bounds.nu("gpomdpp", 0.9)
    with pytest.raises(ValueError, match="estimator"):
        bounds.expected_horizon("nope", 0.9)


def test_inconsistent_alpha_raises():
    with pytest.raises(ValueError, match="alpha"):
        bounds.nu("rpg", 0.9, alpha=0.3)
    assert bounds.nu("rpg", 0.9, alpha=0.5) == bounds.nu("rpg", 0.9)
    with pytest.raises(ValueError, match="alpha"):
        bounds.nu("ugpomdp", 0.9, alpha=0.2)
    assert bounds.nu("qpgt", 0.9, alpha=0.0) == bounds.nu("qpgt", 0.9)
    with pytest.raises(ValueError, match="alpha is required"):
        bounds.nu("alpha_qpgt", 0.9)


def test_other_bad_arguments_raise():
    with pytest.raises(ValueError, match="x"):
        bounds.f1(0.5, 0.9)  # x < gamma
    with pytest.raises(ValueError, match="x"):
        bounds.f2(1.01, 0.9)
    with pytest.raises(ValueError, match="x must be < 1"):
        bounds.f1_printed(1.0, 0.9)
    with pytest.raises(ValueError, match="convention"):
        bounds.expected_horizon("ugpomdp", 0.9, convention="paper")
    with pytest.raises(ValueError, match="horizon is required"):
        bounds.expected_horizon("gpomdp", 0.9)
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        bounds.expected_horizon("reinforce", 0.9, horizon=2.5)
    with pytest.raises(ValueError, match="form"):
        bounds.nu("ugpomdp", 0.9, form="tight")
    with pytest.raises(ValueError, match="m \\(batch size\\)"):
        bounds.admissible_step_range(1.0, 0.5)
    with pytest.raises(ValueError, match="eps"):
        bounds.eq51_ugpomdp_samples(1.0, 1.0, 1.0, 1.0, 0.9, 0.0)
