r"""Corollary 3 (Section 4.2) and its proof, eqs. (45)-(53) (Appendix G.3).

Each printed sample complexity is recomputed as eq. (50),

.. math:: K m\,\mathbb{E}[H] = \frac{8 L \nu (J^\star - J^{(0)})\,\mathbb{E}[H]}{\epsilon^4},
   \qquad L = \frac{r_{\max}(G^2+F)}{(1-\gamma)^2} \ \text{(Lemma 3)},

with :math:`\nu` of eq. (29) and three readings of :math:`\mathbb{E}[H]`: Lemmas 1-2 (one horizon,
:math:`1/(1-\gamma^{1-\alpha})`), the text of the proof (UGPOMDP :math:`1/(1-\gamma)`, Q-PGT
:math:`2/(1-\gamma)`, RPG :math:`2/(1-\sqrt\gamma)`), and the number of state-action pairs
Algorithms 4 and 7 actually visit, :math:`\mathbb{E}[H_1+H_2-1]` with
:math:`H_1-1\sim\mathrm{Geom}(1-\gamma)`, :math:`H_2-1\sim\mathrm{Geom}(1-\gamma^{1-\alpha})`.
"""

from __future__ import annotations

import sympy as sp

from .notation import (GAMMA, Y, F, G2, J_gap, Kit, L, eps, eq_str, eta, gamma, k, le_str, lt_str, m, nu,
                       r_max, y)
from .primitives import (Domain, Verdict, all_hold, power_series_sum, prove_equal, prove_implication,
                         prove_inequality, prove_limit, prove_order)
from .registry import Registry, outcome, outcome_with_correction

__all__ = ["registry", "smoothness_L", "NU_PRINTED", "EQ51", "EQ52", "EQ53", "expected_horizons"]

registry = Registry()
g = gamma
_PARAMS = (G2, F, r_max, eps, J_gap)
_GAMMA_P = Domain(GAMMA.description, box=GAMMA.box, to_positive=GAMMA.to_positive, positive_parameters=_PARAMS)
_Y_P = Domain(Y.description, box=Y.box, to_positive=Y.to_positive, dependent=Y.dependent,
              positive_parameters=_PARAMS)
_SRC = "proof of Corollary 3, Appendix G.3"
_sqrt_g = sp.sqrt(g)


def smoothness_L(gg=g):
    """Lemma 3: L = r_max (G^2 + F)/(1 - gamma)^2."""
    return r_max * (G2 + F) / (1 - gg) ** 2


#: nu of eq. (29) as printed (gamma = y**2 for RPG).
NU_PRINTED = {
    "ugpomdp": 3 * G2 * r_max**2 / (1 - g) ** 3,
    "qpgt": 2 * G2 * r_max**2 / (1 - g) ** 4,
    "rpg": 2 * G2 * r_max**2 / ((1 - y**2) ** 3 * (1 - y**3)),
}
_C = J_gap * G2 * r_max**3 * (G2 + F) / eps**4
EQ51 = 24 * _C / (1 - g) ** 6
EQ52 = 16 * _C / (1 - g) ** 7
EQ53 = 16 * _C / ((1 - y**2) ** 5 * (1 - y) * (1 - y**3))


def _mean_horizon(q):
    """E[H] for H - 1 ~ Geom(1 - q), by the generating-function sum of (1-q) q^k (k+1)."""
    return power_series_sum((1 - q) * q**k * (k + 1), k)[0]


def expected_horizons():
    """E[H] under the three readings, for UGPOMDP (gamma), Q-PGT (gamma) and RPG (y = sqrt(gamma))."""
    eh1_q, eh2_q = _mean_horizon(g), _mean_horizon(g)
    eh1_r, eh2_r = _mean_horizon(y**2), _mean_horizon(y)
    return {
        "ugpomdp": {"lemma": _mean_horizon(g), "text": 1 / (1 - g), "sampled": _mean_horizon(g)},
        "qpgt": {"lemma": eh2_q, "text": 2 / (1 - g), "sampled": eh1_q + eh2_q - 1},
        "rpg": {"lemma": eh2_r, "text": 2 / (1 - y), "sampled": eh1_r + eh2_r - 1},
    }


_HORIZON_LABELS = {
    "ugpomdp": {"lemma": "1/(1 - gamma)", "text": "1/(1 - gamma)", "sampled": "1/(1 - gamma)"},
    "qpgt": {"lemma": "1/(1 - gamma)", "text": "2/(1 - gamma)", "sampled": "(1 + gamma)/(1 - gamma)"},
    "rpg": {"lemma": "1/(1 - sqrt(gamma))", "text": "2/(1 - sqrt(gamma))",
            "sampled": "1/(1 - gamma) + sqrt(gamma)/(1 - sqrt(gamma))"},
}


def _eq50(estimator, horizon):
    gg = y**2 if estimator == "rpg" else g
    return 8 * smoothness_L(gg) * NU_PRINTED[estimator] * J_gap * horizon / eps**4


# ----------------------------------------------------------------------------------------
# the chain (45)-(50)
# ----------------------------------------------------------------------------------------
@registry.check("corollary3.eq20_relaxation",
                f"{_SRC}: 1/(2 - L eta (1 - 1/m)) <= 1 for eta in (0, 1/(L(1-1/m)))")
def eq20_relaxation():
    u = sp.Symbol("u", positive=True)  # u = L eta (1 - 1/m) in (0, 1)
    dom = Domain("0 < u = L eta (1 - 1/m) < 1", box={u: (0, 1)}, to_positive={u: 1 / (1 + sp.Symbol("a", positive=True))})
    return outcome(le_str(1 / (2 - u), 1, paper=False), prove_inequality(1 / (2 - u), 1, dom))


def _equivalence(lhs_gap, factor, rhs_gap, statement):
    """lhs_gap = factor * rhs_gap with factor > 0: the two inequalities are equivalent."""
    dom = Domain("all constants > 0", box={}, positive_parameters=(L, nu, eta, m, eps, J_gap, Kit))
    v = prove_equal(lhs_gap, factor * rhs_gap, dom)
    return outcome(statement, Verdict(v.holds, f"difference of one side = ({sp.sstr(factor)}) * difference of "
                                               f"the other, a positive factor; {v.method}", v.detail))


@registry.check("corollary3.eq46", f"eq. (46), {_SRC}")
def eq46():
    st = f"Equivalent({le_str(L * nu * eta / m, eps**2 / 2, paper=False)}, {le_str(eta, eps**2 * m / (2 * L * nu), paper=False)})"
    return _equivalence(eps**2 / 2 - L * nu * eta / m, L * nu / m, eps**2 * m / (2 * L * nu) - eta, st)


@registry.check("corollary3.eq47", f"eq. (47), {_SRC}")
def eq47():
    lhs_gap = eps**2 / 2 - 2 * J_gap / (eta * Kit)
    rhs_gap = eta - 4 * J_gap / (eps**2 * Kit)
    st = (f"Equivalent({le_str(2 * J_gap / (eta * Kit), eps**2 / 2, paper=False)}, "
          f"{le_str(4 * J_gap / (eps**2 * Kit), eta, paper=False)})")
    return _equivalence(lhs_gap, eps**2 / (2 * eta), rhs_gap, st)


@registry.check("corollary3.eq49", f"eqs. (48)-(49), {_SRC}")
def eq49():
    lhs_gap = eps**2 * m / (2 * L * nu) - 4 * J_gap / (eps**2 * Kit)
    rhs_gap = Kit * m - 8 * L * nu * J_gap / eps**4
    st = (f"Equivalent({le_str(4 * J_gap / (eps**2 * Kit), eps**2 * m / (2 * L * nu), paper=False)}, "
          f"{le_str(8 * L * nu * J_gap / eps**4, Kit * m, paper=False)})")
    return _equivalence(lhs_gap, eps**2 / (2 * L * nu * Kit), rhs_gap, st)


@registry.check("corollary3.batch_condition",
                f"{_SRC}: eps^2 m/(2 L nu) <= 1/(L(1-1/m)) implies m <= 2 nu/eps^2")
def batch_condition():
    premise = sp.Le(eps**2 * m / (2 * L * nu), 1 / (L * (1 - 1 / m)))
    conclusion = sp.Le(m, 2 * nu / eps**2)
    dom = Domain("m > 1, L, nu, eps > 0", box={m: (1, 6), nu: (sp.Rational(1, 4), 3), eps: (sp.Rational(1, 4), 2),
                                               L: (sp.Rational(1, 4), 3)})
    printed = prove_implication(premise, conclusion, dom, n=6)
    exact = prove_equal(1 / (L * (1 - 1 / m)) - eps**2 * m / (2 * L * nu),
                        m * (2 * nu - eps**2 * (m - 1)) / (2 * L * nu * (m - 1)), dom)
    # sufficiency: m = 1 + d (d > 0) and nu = eps^2 (m + c)/2 (c >= 0) encode m <= 2 nu/eps^2
    c, d = sp.symbols("c d", positive=True)
    suff_dom = Domain("m > 1, m <= 2 nu/eps^2", box={m: (1, 6), nu: (1, 3)},
                      to_positive={m: 1 + d, nu: eps**2 * (1 + d + c) / 2}, positive_parameters=(eps, L))
    sufficient = prove_inequality(premise.lhs, premise.rhs, suff_dom)
    corrected = all_hold(exact, sufficient)
    return outcome_with_correction(
        f"Implies({premise}, {conclusion})", printed, corrected,
        correction="for m > 1 the step-size condition is equivalent to m <= 1 + 2 nu/eps^2 "
                   "(1/(L(1-1/m)) - eps^2 m/(2 L nu) = m (2 nu - eps^2 (m-1))/(2 L nu (m-1))); "
                   "m <= 2 nu/eps^2 is sufficient for it, not implied by it: the arrow must point the "
                   "other way",
        consequence="The corollary only needs sufficiency (the chosen m <= 2 nu/eps^2 makes eta admissible), "
                    "so the result stands; the admissible batch range is in fact up to 1 + 2 nu/eps^2.")


@registry.check("corollary3.stepsize_choice", f"{_SRC}: eta = 4 (J* - J0)/(eps^2 K) = eps^2 m/(2 L nu) with K of (49)")
def stepsize_choice():
    K_choice = 8 * J_gap * L * nu / (m * eps**4)
    lhs = 4 * J_gap / (eps**2 * K_choice)
    dom = Domain("all constants > 0", positive_parameters=(L, nu, m, eps, J_gap))
    return outcome(eq_str(lhs, eps**2 * m / (2 * L * nu), paper=False), prove_equal(lhs, eps**2 * m / (2 * L * nu), dom))


@registry.check("corollary3.eq50", f"eq. (50), {_SRC}")
def eq50():
    H = sp.Symbol("E_H", positive=True)
    K_choice = 8 * J_gap * L * nu / (m * eps**4)
    dom = Domain("all constants > 0", positive_parameters=(L, nu, m, eps, J_gap, H))
    rhs = 8 * L * nu * J_gap * H / eps**4
    return outcome(eq_str(K_choice * m * H, rhs, paper=False), prove_equal(K_choice * m * H, rhs, dom))


# ----------------------------------------------------------------------------------------
# the constants (51), (52), (53) under the three readings of E[H]
# ----------------------------------------------------------------------------------------
_READINGS = {
    "lemma": "E[H] of Lemmas 1-2 (one horizon, 1/(1 - gamma^(1-alpha)))",
    "text": "E[H] as stated in the proof of Corollary 3",
    "sampled": "E[H1 + H2 - 1], the state-action pairs Algorithms 4 / 7 visit",
}


def _constant_check(estimator, reading, printed, domain, label, on_refuted):
    horizon = expected_horizons()[estimator][reading]
    recomputed = _eq50(estimator, horizon)
    ratio = sp.factor(sp.cancel(recomputed / printed))
    v = prove_equal(ratio, 1, domain)
    v = Verdict(v.holds, f"recomputed/printed reduced by cancel; {v.method}",
                "" if v.holds else f"Recomputed/printed = {sp.sstr(ratio)} exactly.")
    st = eq_str(sp.Symbol("8*L*nu*J_gap*E_H/epsilon**4"), printed, paper=False)
    shown = _HORIZON_LABELS[estimator][reading]
    return outcome(st, v, note=f"E[H] = {shown} ({_READINGS[reading]}); L of Lemma 3, nu of (29).",
                   if_refuted=on_refuted)


def _register_constants():
    cases = [
        ("ugpomdp", "eq51", EQ51, _GAMMA_P, ["lemma", "text"], ""),
        ("qpgt", "eq52", EQ52, _GAMMA_P, ["lemma", "text", "sampled"],
         "The printed 16 corresponds to E[H] = 1/(1-gamma) (one horizon); with the stated E[H] = 2/(1-gamma) "
         "the constant is 32, with E[H1+H2-1] = (1+gamma)/(1-gamma) it is 16(1+gamma). The order "
         "(1-gamma)^-7 eps^-4 stands."),
        ("rpg", "eq53", EQ53, _Y_P, ["lemma", "text", "sampled"],
         "The printed 16 corresponds to E[H] = 1/(1-sqrt(gamma)) (the H2 horizon only); with the stated "
         "E[H] = 2/(1-sqrt(gamma)) the constant is 32; with E[H1+H2-1] = 1/(1-gamma) + sqrt(gamma)/(1-sqrt(gamma)) "
         "it is 16 (sqrt(gamma) + 1/(1+sqrt(gamma))), -> 24 as gamma -> 1. The order stands."),
    ]
    for est, eq, printed, dom, readings, on_ref in cases:
        for reading in readings:
            def check(est=est, reading=reading, printed=printed, dom=dom, on_ref=on_ref):
                return _constant_check(est, reading, printed, dom, eq, on_ref)
            registry.add(f"corollary3.{eq}.{reading}_horizon", f"eq. ({eq[2:]}), {_SRC}", check)


_register_constants()


@registry.check("corollary3.horizon_text.qpgt",
                f"{_SRC}: 'for Q-PGT in Algorithm 4, E[H] = 2/(1-gamma), as H = H1 + H2'")
def horizon_text_qpgt():
    true = expected_horizons()["qpgt"]["sampled"]
    return outcome(eq_str(sp.Symbol("E[H_Algorithm4]"), 2 / (1 - g), paper=False), prove_equal(true, 2 / (1 - g), GAMMA),
                   if_refuted="Algorithm 4 visits s_0, ..., s_(H1+H2-2): H1 + H2 - 1 state-action pairs (s_(H1-1) "
                              "starts the Q-estimation loop, it is not sampled twice), so E = 2/(1-gamma) - 1 = "
                              "(1+gamma)/(1-gamma). 2/(1-gamma) is an upper bound; O(1/(1-gamma)) is unaffected.")


@registry.check("corollary3.horizon_text.rpg",
                f"{_SRC}: 'for alpha-QPGT with alpha = 1/2 in Algorithm 7, E[H1] = E[H2] = 1/(1-sqrt(gamma))'")
def horizon_text_rpg():
    eh1 = _mean_horizon(y**2)  # H1 - 1 ~ Geom(1 - gamma) (Algorithm 7, Remark 7)
    return outcome(eq_str(sp.Symbol("E[H1]"), 1 / (1 - sp.sqrt(g)), paper=False), prove_equal(eh1, 1 / (1 - y), Y),
                   if_refuted="In Algorithm 7 (and Remark 7) H1 - 1 ~ Geom(1 - gamma), so E[H1] = 1/(1-gamma) = "
                              "1/((1-sqrt(gamma))(1+sqrt(gamma))) < 1/(1-sqrt(gamma)); only E[H2] = 1/(1-sqrt(gamma)). "
                              "E[H1 + H2 - 1] = 1/(1-gamma) + sqrt(gamma)/(1-sqrt(gamma)) <= 2/(1-sqrt(gamma)), so "
                              "O(1/(1-sqrt(gamma))) stands.")


@registry.check("corollary3.horizon_order.rpg", f"eq. (50): E[H] = O(1/(1-sqrt(gamma))) for RPG, {_SRC}")
def horizon_order_rpg():
    true = expected_horizons()["rpg"]["sampled"]
    v = prove_limit(true * (1 - y), y, 1, sp.Rational(3, 2), Y, rational=True)
    return outcome(eq_str(sp.Limit(sp.Symbol("E[H1+H2-1]") * (1 - sp.sqrt(g)), g, 1), sp.Rational(3, 2), paper=False), v,
                   if_verified="The true expected length is Theta(1/(1-sqrt(gamma))) (ratio -> 3/2).")


def _order_check(expr, scale, statement):
    return outcome(statement, prove_order(expr, scale, (g, eps)))


@registry.check("corollary3.eq51.batch_range", f"after eq. (51): m from 1 to O((1-gamma)^-3 eps^-2), {_SRC}")
def eq51_batch():
    m_max = 2 * NU_PRINTED["ugpomdp"] / eps**2
    return _order_check(m_max, 1 / ((1 - g) ** 3 * eps**2), "Eq(2*nu/epsilon**2, O((1 - gamma)**(-3)*epsilon**(-2)))")


@registry.check("corollary3.eq51.stepsize_range", f"after eq. (51): eta from O((1-gamma)^5 eps^2) to O((1-gamma)^2), {_SRC}")
def eq51_stepsize():
    nu_ = NU_PRINTED["ugpomdp"]
    eta_min = eps**2 * 1 / (2 * smoothness_L() * nu_)
    eta_max = eps**2 * (2 * nu_ / eps**2) / (2 * smoothness_L() * nu_)
    v = all_hold(prove_order(eta_min, (1 - g) ** 5 * eps**2, (g, eps)), prove_order(eta_max, (1 - g) ** 2, (g, eps)))
    return outcome("Eq(epsilon**2*m/(2*L*nu), O((1 - gamma)**5*epsilon**2)) for m = 1 & "
                   "Eq(epsilon**2*m/(2*L*nu), O((1 - gamma)**2)) for m = 2*nu/epsilon**2", v)


@registry.check("corollary3.eq52.batch_range", f"after eq. (52): m from 1 to O((1-gamma)^-4 eps^-2), {_SRC}")
def eq52_batch():
    m_max = 2 * NU_PRINTED["qpgt"] / eps**2
    return _order_check(m_max, 1 / ((1 - g) ** 4 * eps**2), "Eq(2*nu/epsilon**2, O((1 - gamma)**(-4)*epsilon**(-2)))")


@registry.check("corollary3.eq52.stepsize_range", f"after eq. (52): eta from O((1-gamma)^6 eps^2) to O((1-gamma)^2), {_SRC}")
def eq52_stepsize():
    nu_ = NU_PRINTED["qpgt"]
    eta_min = eps**2 / (2 * smoothness_L() * nu_)
    eta_max = eps**2 * (2 * nu_ / eps**2) / (2 * smoothness_L() * nu_)
    v = all_hold(prove_order(eta_min, (1 - g) ** 6 * eps**2, (g, eps)), prove_order(eta_max, (1 - g) ** 2, (g, eps)))
    return outcome("Eq(epsilon**2*m/(2*L*nu), O((1 - gamma)**6*epsilon**2)) for m = 1 & "
                   "Eq(epsilon**2*m/(2*L*nu), O((1 - gamma)**2)) for m = 2*nu/epsilon**2", v)


@registry.check("corollary3.ugpomdp_best_near_1",
                "Corollary 3 (Section 4.2): 'When gamma is close to 1, UGPOMDP achieves the best sample complexity'")
def ugpomdp_best():
    e51 = EQ51.subs(g, y**2)
    e52 = EQ52.subs(g, y**2)
    v = all_hold(prove_limit(e51 / e52, y, 1, 0, _Y_P, rational=True),
                 prove_limit(e51 / EQ53, y, 1, 0, _Y_P, rational=True))
    return outcome("Eq(Limit((51)/(52), gamma, 1), 0) & Eq(Limit((51)/(53), gamma, 1), 0)", v,
                   note="(51)/(52) = 3(1-gamma)/2 and (51)/(53) -> 0 like (1-gamma); among UGPOMDP, Q-PGT and RPG.")


@registry.check("corollary3.qpgt_below_rpg",
                "text after Corollary 3: Q-PGT's sample complexity is smaller than RPG's, although its nu is larger")
def qpgt_below_rpg():
    v_sc = prove_inequality(EQ52.subs(g, y**2), EQ53, _Y_P, strict=True)
    v_nu = prove_inequality(NU_PRINTED["rpg"], NU_PRINTED["qpgt"].subs(g, y**2), _Y_P, strict=True)
    st = f"{lt_str(sp.Symbol('eq52'), sp.Symbol('eq53'), paper=False)} & {lt_str(sp.Symbol('nu_RPG'), sp.Symbol('nu_QPGT'), paper=False)}"
    return outcome(st, all_hold(v_sc, v_nu))
