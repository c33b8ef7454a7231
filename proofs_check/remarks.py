r"""Remarks 9 and 10 (Appendix G.1, G.3): the improvement factors, line by line, and their limits.

Decided in :math:`y = \sqrt\gamma` (:math:`\gamma = y^2`), where every line is rational:

.. math::
    \text{Remark 9: } \frac{(1-\gamma)(1-\gamma\sqrt\gamma)}{2(1-\sqrt\gamma)^2}
        = \frac{1+2\gamma+2\sqrt\gamma+\gamma\sqrt\gamma}{2} \to 3, \qquad
    \text{Remark 10: } \frac{(1-\gamma)^2}{(1-\sqrt\gamma)(1-\gamma\sqrt\gamma)}
        = 1+\frac{\sqrt\gamma}{1+\sqrt\gamma+\gamma} \to \frac43 .
"""

from __future__ import annotations

import sympy as sp

from .notation import G2, eq_str, f2_closed, gamma, r_max, y
from .primitives import Verdict, all_hold, prove_equal, prove_limit
from .registry import Registry, outcome, outcome_readings, reading
from .sample_complexity import NU_PRINTED, NU_ZHANG, REMARK9_LINES, REMARK10_LINES, YP, expected_horizons
from .sites import declare

__all__ = ["registry", "REMARK9_LINES", "REMARK10_LINES", "NU_ZHANG", "YP"]

registry = Registry()
g = gamma
_YP = YP
_R9 = "Remark 9, Appendix G.1"
_R10 = "Remark 10, Appendix G.3"


def _register_chain(prefix, lines, source):
    for i in range(1, len(lines)):
        def check(i=i):
            return outcome(eq_str(lines[i - 1], lines[i]), prove_equal(lines[i - 1], lines[i], _YP))
        registry.add(f"{prefix}.line{i}", f"{source}, equality {i} of the chain", check)


_register_chain("remark9", REMARK9_LINES, _R9)


@registry.check("remark9.limit", f"{_R9}: the factor tends to 3 as gamma -> 1 (also Section 4.2, 'three times tighter')")
def remark9_limit():
    target = declare(3, "limit 3")
    nu_exact = G2 * r_max**2 * f2_closed(y, y**2) / (1 - y**2) ** 2
    closed = (1 + y) * (1 + y + y**2) / (1 + y**2)
    readings = (
        reading("with the nu of Part V as printed (1 + gamma relaxed to 2)",
                prove_limit(REMARK9_LINES[-1], y, 1, target, _YP, rational=True), explicit=True),
        reading("with nu = G^2 r_max^2 f2(sqrt(gamma))/(1-gamma)^2 before the relaxation",
                all_hold(prove_equal(NU_ZHANG / nu_exact, closed, _YP),
                         prove_limit(closed, y, 1, target, _YP, rational=True)),
                if_holds="The factor is then (1+sqrt(gamma))(1+sqrt(gamma)+gamma)/(1+gamma), larger than printed "
                         "for gamma < 1, with the same limit 3."),
    )
    return outcome_readings(eq_str(sp.Limit(REMARK9_LINES[-1], g, 1), 3), "sympy limits (rational in y = sqrt(gamma))",
                            readings)


@registry.check("remark9.order_improvement_over_61",
                "Section 4.2 (end): 'our RPG sample complexity result is better in terms of the order of "
                "1/(1-gamma) thanks to the tighter bound of nu' (compared to [61])")
def remark9_order():
    # "better in terms of the order of 1/(1-gamma)": nu_61/nu_RPG grows like (1-gamma)^-order with
    # order >= gain; 1 - gamma ~ 2(1 - sqrt(gamma)) as gamma -> 1, so the order is taken in 1 - sqrt(gamma)
    gain = declare(1, "gain in the order of 1/(1-gamma)")
    order = order_gain(NU_ZHANG / NU_PRINTED["rpg"], y)
    v = Verdict(bool(order >= gain), "order of nu_61/nu_RPG in 1/(1-sqrt(gamma)) as gamma -> 1-, "
                f"lim log(ratio)/log(1/(1-sqrt(gamma))) (claimed gain >= {gain})",
                f"order gain {order}: nu_61/nu_RPG grows like (1-sqrt(gamma))^-k with k = {order}")
    return outcome(eq_str(sp.Limit(sp.Symbol("nu_61") / sp.Symbol("nu_RPG"), g, 1), sp.oo, paper=False), v,
                   if_refuted="The ratio of the two nu tends to 3 (Remark 9): both are Theta((1-gamma)^-4) "
                              "(nu_[61] ~ 4 G^2 r_max^2/(1-gamma)^4, nu ~ (4/3) G^2 r_max^2/(1-gamma)^4), so the tighter "
                              "nu improves the sample complexity by a constant factor, not by an order of 1/(1-gamma). "
                              "(The sample complexity of [61] itself is not restated in the paper, so a gain from "
                              "elsewhere cannot be checked here.)")


def order_gain(ratio, var):
    r"""The order :math:`\lim_{v\to1^-}\log(\text{ratio})/\log(1/(1-v))` of ``ratio`` at ``var`` -> 1-.

    For a rational function it is the multiplicity of the root 1 of the denominator minus that of
    the numerator; otherwise the limit is taken by sympy (``oo`` allowed, e.g. for exponential growth).
    """
    num, den = sp.fraction(sp.cancel(sp.together(ratio)))
    if num.is_polynomial(var) and den.is_polynomial(var):
        def multiplicity(poly_expr):
            poly, count = sp.Poly(poly_expr, var), 0
            while not poly.is_zero and poly.eval(1) == 0:
                poly, count = sp.div(poly, sp.Poly(var - 1, var))[0], count + 1
            return count
        return sp.Integer(multiplicity(den) - multiplicity(num))
    return sp.limit(sp.log(ratio) / sp.log(1 / (1 - var)), var, 1, "-")


_register_chain("remark10", REMARK10_LINES, _R10)


@registry.check("remark10.limit", f"{_R10}: the factor tends to 4/3 as gamma -> 1")
def remark10_limit():
    target = declare(sp.Rational(4, 3), "limit 4/3")
    eh = expected_horizons()
    ratio = (NU_PRINTED["rpg"] * eh["rpg"]["sampled"]) / (NU_PRINTED["qpgt"].subs(g, y**2) * eh["qpgt"]["sampled"].subs(g, y**2))
    closed = (1 + y) / (1 + y**2)
    v_closed = prove_equal(ratio, closed, _YP)
    readings = (
        reading("the ratio (53)/(52) as printed (E[H] of the H2 horizon)",
                prove_limit(REMARK10_LINES[-1], y, 1, target, _YP, rational=True), explicit=True),
        reading("with E[H] = E[H1 + H2 - 1], the state-action pairs Algorithms 4 and 7 visit",
                # the limit of the closed form decides only if the closed form is the ratio
                prove_limit(closed, y, 1, target, _YP, rational=True) if v_closed.holds is True else
                Verdict(None, f"the closed form of the ratio is not confirmed ({v_closed.method})", v_closed.detail),
                if_fails=f"With the true expected lengths the RPG/Q-PGT ratio is (1+sqrt(gamma))/(1+gamma) "
                         f"({v_closed.method}), > 1 for every gamma in (0, 1) but tending to 1, not 4/3: Q-PGT keeps "
                         "its advantage, and the advantage vanishes as gamma -> 1."),
    )
    return outcome_readings(eq_str(sp.Limit(REMARK10_LINES[-1], g, 1), sp.Rational(4, 3)),
                            "sympy limits (rational in y = sqrt(gamma))", readings)
