"""The optimal-alpha search of the figure claims: the double-precision screen of its grid picks
the grid point that a full 50-digit evaluation picks."""

from __future__ import annotations

import math

import mpmath as mp
import pytest

from proofs_check import figures_claims as F
from proofs_check.primitives import MP_DIGITS

FNS = (F.sample_complexity_1, F.sample_complexity_2, F.sample_complexity_2_sampled, F.nu1, F.nu2)


def _gammas():
    """The table's gammas and the 1 - gamma = 0.1 ... 1e-6 of fig2.alpha_half_good_choice."""
    return ([mp.mpf(g) for g in F.GAMMA_TABLE]
            + [1 - mp.mpf("0.1") * mp.mpf(10) ** (-mp.mpf(e) / 3) for e in range(16)])


def _full_argmin(fn, gg, grid):
    return min(range(len(grid)), key=lambda j: fn(grid[j], gg))


@pytest.mark.parametrize("n", [50, 200])
@pytest.mark.parametrize("fn", FNS, ids=lambda f: f.__name__)
def test_screened_grid_minimum_is_the_50_digit_grid_minimum(fn, n):
    with mp.workdps(MP_DIGITS):
        grid = [mp.mpf(i) / n for i in range(n)]
        for gg in _gammas():
            assert F.grid_argmin(fn, gg, grid) == _full_argmin(fn, gg, grid), (fn.__name__, gg)


def test_differences_below_double_precision_are_decided_at_50_digits():
    # in double precision every value is 1.0 (a tie at index 0); at 50 digits the minimum is at 0.3
    def fn(a, gg):
        return 1 + (a - mp.mpf("0.3")) ** 2 * mp.mpf("1e-30") if not isinstance(a, float) else 1.0

    with mp.workdps(MP_DIGITS):
        grid = [mp.mpf(i) / 10 for i in range(10)]
        assert F.grid_argmin(fn, mp.mpf("0.9"), grid) == 3
        # the power check: taking the double-precision minimum alone would answer 0
        assert min(range(10), key=lambda j: fn(float(grid[j]), 0.9)) == 0


def test_a_value_that_is_not_finite_in_double_precision_falls_back_to_50_digits():
    def fn(a, gg):
        return math.inf if isinstance(a, float) else (a - mp.mpf("0.55")) ** 2 + 1

    with mp.workdps(MP_DIGITS):
        grid = [mp.mpf(i) / 20 for i in range(20)]
        assert F.grid_argmin(fn, mp.mpf("0.9"), grid) == 11
