"""The MC-vs-exact test on zero-spread samples: deterministic quantities vs rare events."""

from __future__ import annotations

import math

import numpy as np

from upg_theory.estimators import MonteCarlo
from upg_theory.exact_moments import Moments
from upg_theory.statistics import compare_to_exact


def _mc(mean, mean_se, m2, m2_se, length, length_se, n=1000):
    return MonteCarlo(mean=np.asarray(mean, float), mean_se=np.asarray(mean_se, float),
                      second_moment=m2, second_moment_se=m2_se, mean_length=length,
                      mean_length_se=length_se, n=n)


def test_a_never_sampled_rare_event_is_untestable_not_a_rejection():
    # coordinate 1 is non-zero only on a rare event: every draw gave 0, the exact mean is 1e-6
    mc = _mc([0.5, 0.0], [0.01, 0.0], 2.0, 0.1, 10.0, 0.3)
    exact = Moments(mean=np.array([0.5, 1e-6]), second_moment=2.0, expected_length=10.0)
    res = compare_to_exact(mc, exact)
    assert res.untestable == ("mean[1]",)
    assert not res.reject
    assert math.isnan(res.test("mean[1]").p_value)


def test_a_deterministic_length_that_misses_is_still_rejected():
    """Power check: zero spread away from the exact value refutes H0 when H0 makes it constant."""
    mc = _mc([0.5], [0.01], 2.0, 0.1, 10.0, 0.0)
    exact = Moments(mean=np.array([0.5]), second_moment=2.0, expected_length=11.0)
    res = compare_to_exact(mc, exact)
    assert res.rejected == ("length",) and res.untestable == ()


def test_zero_spread_at_the_exact_value_is_consistent():
    mc = _mc([0.0], [0.0], 0.0, 0.0, 1.0, 0.0)
    exact = Moments(mean=np.array([0.0]), second_moment=0.0, expected_length=1.0)
    res = compare_to_exact(mc, exact)
    assert res.verdict == "consistent" and res.untestable == ()
