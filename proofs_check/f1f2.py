r"""The functions :math:`f_1`, :math:`f_2` of eqs. (30), (31) and the table (29) of Theorem 8.

Cancelling the factors :math:`(1-x)^3` and :math:`(1-x)^2` gives

.. math::
    f_1(x) = \frac{1+\gamma-\gamma^2-\gamma^2x}{(1-\gamma)^2(1-\gamma x)^2},\qquad
    f_2(x) = \frac{1+\gamma}{(1-\gamma)(1-\gamma x)},

defined on the closed interval :math:`[\gamma, 1]`, with :math:`f_1(1) = (1+2\gamma)/(1-\gamma)^3`
and :math:`f_2(1) = (1+\gamma)/(1-\gamma)^2`.  The table (29) prints for
:math:`\alpha = 0` and :math:`\alpha = 1/2` the looser values :math:`3/(1-\gamma)^3`,
:math:`2/(1-\gamma)^4` and :math:`2/((1-\gamma)^3(1-\gamma\sqrt\gamma))`.
"""

from __future__ import annotations

import sympy as sp

from .notation import (GAMMA, GAMMA_X, Y, eq_str, f1_closed, f1_printed, f2_closed, f2_printed, gamma, k,
                       le_str, lt_str, x, y)
from .primitives import power_series_sum, prove_equal, prove_inequality, prove_limit
from .registry import Registry, outcome

__all__ = ["registry", "F1_AT_1", "F2_AT_1", "F1_AT_GAMMA", "F2_AT_GAMMA"]

registry = Registry()
g = gamma

F1_AT_1 = (1 + 2 * g) / (1 - g) ** 3
F2_AT_1 = (1 + g) / (1 - g) ** 2
F1_AT_GAMMA = 1 / (1 - g) ** 3
F2_AT_GAMMA = 1 / (1 - g) ** 2
_SRC30 = "eq. (30), Theorem 8, Appendix G.1"
_SRC31 = "eq. (31), Theorem 8, Appendix G.1"


@registry.check("f1f2.f1.closed_form", _SRC30)
def f1_closed_form():
    return outcome(eq_str(f1_printed(), f1_closed(), paper=False), prove_equal(f1_printed(), f1_closed(), GAMMA_X),
                   note="The printed form has two terms of order (1-x)^-3 whose sum is bounded; the closed "
                        "form has no cancellation on [gamma, 1].")


@registry.check("f1f2.f2.closed_form", _SRC31)
def f2_closed_form():
    return outcome(eq_str(f2_printed(), f2_closed(), paper=False), prove_equal(f2_printed(), f2_closed(), GAMMA_X))


@registry.check("f1f2.f1.limit_x_to_1", f"{_SRC30}: alpha -> 0")
def f1_limit_at_1():
    return outcome(eq_str(sp.Limit(f1_printed(), x, 1, "-"), F1_AT_1, paper=False),
                   prove_limit(f1_printed(), x, 1, F1_AT_1, GAMMA, rational=True))


@registry.check("f1f2.f1.limit_x_to_gamma", f"{_SRC30}: alpha -> 1")
def f1_limit_at_gamma():
    return outcome(eq_str(sp.Limit(f1_printed(), x, g, "+"), F1_AT_GAMMA, paper=False),
                   prove_limit(f1_printed(), x, g, F1_AT_GAMMA, GAMMA, direction="+"))


@registry.check("f1f2.f2.limit_x_to_1", f"{_SRC31}: alpha -> 0")
def f2_limit_at_1():
    return outcome(eq_str(sp.Limit(f2_printed(), x, 1, "-"), F2_AT_1, paper=False),
                   prove_limit(f2_printed(), x, 1, F2_AT_1, GAMMA, rational=True))


@registry.check("f1f2.f2.limit_x_to_gamma", f"{_SRC31}: alpha -> 1")
def f2_limit_at_gamma():
    return outcome(eq_str(sp.Limit(f2_printed(), x, g, "+"), F2_AT_GAMMA, paper=False),
                   prove_limit(f2_printed(), x, g, F2_AT_GAMMA, GAMMA, direction="+"))


@registry.check("f1f2.f1.positive", f"{_SRC30}: f1 > 0 on [gamma, 1] (nu is a positive bound)")
def f1_positive():
    return outcome(lt_str(0, f1_closed(), paper=False), prove_inequality(0, f1_closed(), GAMMA_X, strict=True))


@registry.check("f1f2.f2.positive", f"{_SRC31}: f2 > 0 on [gamma, 1]")
def f2_positive():
    return outcome(lt_str(0, f2_closed(), paper=False), prove_inequality(0, f2_closed(), GAMMA_X, strict=True))


@registry.check("f1f2.f1.at_1_is_eq33_before_relaxation",
                "eqs. (33), (60): (1/2)(1-gamma) sum gamma^k (k+1)^2 (k+2) = f1(1)")
def f1_matches_part1():
    series, _ = power_series_sum((1 - g) * g**k * (k + 1) ** 2 * (k + 2) / 2, k)
    st = eq_str((1 - g) * sp.Sum(g**k * (k + 1) ** 2 * (k + 2), (k, 0, sp.oo)) / 2, F1_AT_1, paper=False)
    return outcome(st, prove_equal(series, F1_AT_1, GAMMA),
                   note="Part I's last series equals the alpha -> 0 limit of Part III's bound; (33) then drops "
                        "-2/(1-gamma)^2 by the inequality in (60).")


@registry.check("f1f2.f2.at_1_is_eq37_before_relaxation",
                "eqs. (37), (59): (1-gamma) sum gamma^k (k+1)^2 = f2(1)")
def f2_matches_part2():
    series, _ = power_series_sum((1 - g) * g**k * (k + 1) ** 2, k)
    st = eq_str((1 - g) * sp.Sum(g**k * (k + 1) ** 2, (k, 0, sp.oo)), F2_AT_1, paper=False)
    return outcome(st, prove_equal(series, F2_AT_1, GAMMA),
                   note="(37) then drops -1/(1-gamma) by the inequality in (59).")


@registry.check("f1f2.eq29.ugpomdp_bounds_alpha0_limit",
                "eq. (29): alpha-UGPOMDP's nu at alpha -> 0 is below the printed UGPOMDP nu")
def ugpomdp_above_limit():
    return outcome(le_str(F1_AT_1, 3 / (1 - g) ** 3, paper=False), prove_inequality(F1_AT_1, 3 / (1 - g) ** 3, GAMMA),
                   if_verified="The printed UGPOMDP value 3/(1-gamma)^3 is a valid, looser bound: it exceeds "
                               "f1(1) = (1+2 gamma)/(1-gamma)^3 by 2/(1-gamma)^2 (ratio 3/(1+2 gamma) -> 1).")


@registry.check("f1f2.eq29.continuous_at_alpha0.ugpomdp",
                "eq. (29): rows UGPOMDP and alpha-UGPOMDP at alpha -> 0")
def ugpomdp_continuity():
    return outcome(eq_str(sp.Limit(sp.Function("f1")(g**sp.Symbol("alpha")), sp.Symbol("alpha"), 0), 3 / (1 - g) ** 3,
                          paper=False),
                   prove_equal(F1_AT_1, 3 / (1 - g) ** 3, GAMMA),
                   if_refuted="nu of (29) jumps at alpha = 0: lim_(alpha->0) G^2 r_max^2 f1(gamma^alpha) = "
                              "G^2 r_max^2 (1+2 gamma)/(1-gamma)^3, while the UGPOMDP row prints 3 G^2 r_max^2/(1-gamma)^3 "
                              "(jump 2 G^2 r_max^2/(1-gamma)^2). Both are valid bounds; the alpha-UGPOMDP formula "
                              "at alpha = 0 is the tighter one. The O((1-gamma)^-3) order is unaffected.")


@registry.check("f1f2.eq29.qpgt_bounds_alpha0_limit",
                "eq. (29): alpha-QPGT's nu at alpha -> 0 is below the printed Q-PGT nu")
def qpgt_above_limit():
    lhs = F2_AT_1 / (1 - g) ** 2
    return outcome(le_str(lhs, 2 / (1 - g) ** 4, paper=False), prove_inequality(lhs, 2 / (1 - g) ** 4, GAMMA),
                   if_verified="The printed Q-PGT value 2/(1-gamma)^4 exceeds f2(1)/(1-gamma)^2 = "
                               "(1+gamma)/(1-gamma)^4 by 1/(1-gamma)^3 (ratio 2/(1+gamma) -> 1).")


@registry.check("f1f2.eq29.continuous_at_alpha0.qpgt", "eq. (29): rows Q-PGT and alpha-QPGT at alpha -> 0")
def qpgt_continuity():
    lhs = F2_AT_1 / (1 - g) ** 2
    return outcome(eq_str(sp.Limit(sp.Function("f2")(g**sp.Symbol("alpha")) / (1 - g) ** 2, sp.Symbol("alpha"), 0),
                          2 / (1 - g) ** 4, paper=False),
                   prove_equal(lhs, 2 / (1 - g) ** 4, GAMMA),
                   if_refuted="nu of (29) jumps at alpha = 0: the alpha-QPGT row tends to "
                              "G^2 r_max^2 (1+gamma)/(1-gamma)^4, the Q-PGT row prints 2 G^2 r_max^2/(1-gamma)^4 "
                              "(the inequality of (59) applied in (37)). Order unaffected.")


@registry.check("f1f2.eq29.consistent_at_alpha_half.rpg",
                "eq. (29): rows alpha-QPGT (alpha = 1/2) and RPG")
def rpg_row_consistency():
    lhs = (f2_closed(y, y**2) / (1 - y**2) ** 2)
    rhs = 2 / ((1 - y**2) ** 3 * (1 - y**3))
    st = eq_str(sp.Function("f2")(sp.sqrt(g)) / (1 - g) ** 2, 2 / ((1 - g) ** 3 * (1 - g * sp.sqrt(g))), paper=False)
    return outcome(st, prove_equal(lhs, rhs, Y),
                   if_refuted="f2(sqrt(gamma))/(1-gamma)^2 = (1+gamma)/((1-gamma)^3 (1-gamma sqrt(gamma))); the RPG "
                              "row replaces 1+gamma by its bound 2 (ratio 2/(1+gamma) -> 1 as gamma -> 1). The RPG "
                              "value is a valid bound; the table is not single-valued at alpha = 1/2.")
