"""upg_theory.distributions equals scipy.stats bit for bit, without importing scipy.stats."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats

from upg_theory import distributions as D

finite = st.floats(min_value=-40.0, max_value=40.0, allow_nan=False)
# the z statistics and Bonferroni levels of the checks reach 1e-12 and below
probs = st.one_of(st.floats(min_value=1e-300, max_value=1.0, exclude_max=True),
                  st.sampled_from([1e-12, 5e-4, 0.005, 0.025, 0.5, 0.975, 0.995]))
dofs = st.one_of(st.integers(1, 10_000), st.floats(min_value=0.5, max_value=1e6))


def _same(a: float, b) -> bool:
    """Bitwise equality of two floats (inf and nan compare by kind)."""
    b = float(b)
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


@given(finite)
def test_normal_tail_and_density_are_scipy_stats_bitwise(x):
    assert _same(D.norm_sf(x), stats.norm.sf(x))
    assert _same(D.norm_pdf(x), stats.norm.pdf(x))


@given(probs)
def test_normal_inverse_tail_is_scipy_stats_bitwise(q):
    assert _same(D.norm_isf(q), stats.norm.isf(q))


@given(st.floats(min_value=0.0, max_value=1e5), dofs)
def test_chi_square_tail_is_scipy_stats_bitwise(x, df):
    assert _same(D.chi2_sf(x, df), stats.chi2.sf(x, df))


@given(probs, dofs)
def test_student_t_quantile_is_scipy_stats_bitwise(q, df):
    assert _same(D.t_ppf(q, df), stats.t.ppf(q, df))


@given(finite, dofs)
def test_student_t_tails_are_scipy_stats_bitwise(x, df):
    assert _same(D.t_sf(x, df), stats.t.sf(x, df))
    assert _same(D.t_cdf(x, df), stats.t.cdf(x, df))


def test_the_edges_are_scipy_stats():
    for x in (-math.inf, math.inf, 0.0, -0.0):
        assert _same(D.norm_sf(x), stats.norm.sf(x)) and _same(D.norm_pdf(x), stats.norm.pdf(x))
    for q in (0.0, 1.0):
        assert _same(D.norm_isf(q), stats.norm.isf(q))
        assert _same(D.t_ppf(q, 3), stats.t.ppf(q, 3))
    for x in (-1.0, 0.0, math.inf):
        assert _same(D.chi2_sf(x, 2), stats.chi2.sf(x, 2))


@pytest.mark.parametrize("call", [lambda: D.norm_isf(1.5), lambda: D.t_ppf(-0.1, 3), lambda: D.t_ppf(0.5, 0),
                                  lambda: D.chi2_sf(1.0, -1), lambda: D.t_sf(1.0, math.nan),
                                  lambda: D.norm_isf(math.nan)])
def test_arguments_outside_the_domain_are_refused(call):
    with pytest.raises(ValueError):
        call()


def test_a_nan_statistic_gives_nan_as_in_scipy_stats():
    for ours, theirs in ((D.norm_sf(math.nan), stats.norm.sf(math.nan)),
                         (D.norm_pdf(math.nan), stats.norm.pdf(math.nan)),
                         (D.chi2_sf(math.nan, 3), stats.chi2.sf(math.nan, 3)),
                         (D.t_sf(math.nan, 3), stats.t.sf(math.nan, 3)),
                         (D.t_cdf(math.nan, 3), stats.t.cdf(math.nan, 3))):
        assert math.isnan(ours) and _same(ours, theirs)


def test_a_wrong_formula_is_caught():
    # power check of the comparisons above: a quantile off by one ulp, or sf with the sign of x
    # flipped, differs from scipy.stats
    assert not _same(math.nextafter(D.t_ppf(0.975, 7), math.inf), stats.t.ppf(0.975, 7))
    assert not _same(float(D.norm_sf(-1.0)), stats.norm.sf(1.0))


def test_the_statistical_checks_do_not_import_scipy_stats():
    code = ("import sys, numpy as np\n"
            "from tabular_mdps import SoftmaxPolicy, random_mdp\n"
            "from upg_theory import estimators, statistics as S\n"
            "m = random_mdp(3, 2, gamma=0.5, rng=0); pol = SoftmaxPolicy(np.zeros((3, 2)))\n"
            "est = estimators.make('ugpomdp', backend='numpy')\n"
            "S.compare_to_exact(est.monte_carlo(m, pol, 2000, rng=0), est.moments(m, pol))\n"
            "from upg_theory.checks.convergence import t_interval\n"
            "S.geometric_gof(np.array([1, 1, 2, 1, 3, 1, 1, 2] * 50), 0.3)\n"
            "t_interval([1.0, 2.0, 4.0], 0.99)\n"
            "print('scipy.stats' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
