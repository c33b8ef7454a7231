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

from .notation import GAMMA, GAMMA_X, eq_str, f1_closed, f1_printed, f2_closed, f2_printed, gamma, lt_str, x
from .primitives import Domain, prove_equal, prove_inequality, prove_limit
from .registry import Registry, outcome, outcome_loosely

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


#: The printed alpha -> 0 rows of eq. (29) (times G^2 r_max^2): UGPOMDP and Q-PGT.
UGPOMDP_ROW = 3 / (1 - g) ** 3
QPGT_ROW = 2 / (1 - g) ** 4


def _row_vs_limit(limit, printed, slack):
    dom = Domain(GAMMA.description + ", G^2 r_max^2 = 1", box=GAMMA.box, to_positive=GAMMA.to_positive)
    return outcome_loosely(eq_str(sp.Limit(sp.Symbol("nu_alpha_row"), sp.Symbol("alpha"), 0), printed, paper=False),
                           prove_equal(limit, printed, dom), prove_inequality(limit, printed, dom),
                           printed=printed, exact=limit, slack=slack)


@registry.check("f1f2.eq29.ugpomdp_row_vs_alpha0_limit",
                "eq. (29): the UGPOMDP row against the alpha-UGPOMDP row as alpha -> 0 (eqs. (33), (60))")
def ugpomdp_row_vs_limit():
    return _row_vs_limit(
        F1_AT_1, UGPOMDP_ROW,
        "lim_(alpha->0) f1(gamma^alpha) = f1(1) = (1+2 gamma)/(1-gamma)^3, the value of Part I's series before "
        "(60) drops -2/(1-gamma)^2; the UGPOMDP row prints 3/(1-gamma)^3 (slack 2/(1-gamma)^2, times G^2 r_max^2). "
        "Both rows are valid bounds, the alpha-row's limit is the tighter one; the factor tends to 1 as "
        "gamma -> 1 and the order (1-gamma)^-3 is unaffected")


@registry.check("f1f2.eq29.qpgt_row_vs_alpha0_limit",
                "eq. (29): the Q-PGT row against the alpha-QPGT row as alpha -> 0 (eqs. (37), (59))")
def qpgt_row_vs_limit():
    return _row_vs_limit(
        F2_AT_1 / (1 - g) ** 2, QPGT_ROW,
        "lim_(alpha->0) f2(gamma^alpha)/(1-gamma)^2 = (1+gamma)/(1-gamma)^4, the value of Part II's series before "
        "(59) drops -1/(1-gamma); the Q-PGT row prints 2/(1-gamma)^4 (slack 1/(1-gamma)^3, times G^2 r_max^2). "
        "Both rows are valid bounds, the alpha-row's limit is the tighter one; the order is unaffected")
