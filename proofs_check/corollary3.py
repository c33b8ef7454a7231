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

from .notation import (GAMMA, Y, F, G2, J_gap, Kit, L, alpha, eps, eq_str, eta, gamma, le_str, lt_str, m, nu,
                       r_max, y)
from .primitives import (Domain, Verdict, all_hold, prove_equal, prove_implication,
                         prove_inequality, prove_limit, prove_order)
from .findings import Reading
from .registry import Registry, loose_factor, outcome, outcome_readings, outcome_with_correction, reading
from .sample_complexity import (EQ51, EQ52, EQ53, HORIZON_LABELS as _HORIZON_LABELS, NU_PRINTED,
                                expected_horizons, mean_horizon as _mean_horizon, psi_limit_profile,
                                smoothness_L)
from .sites import declare
from .verdicts import HOLDS, HOLDS_LOOSELY, INCONSISTENT, REFUTED

__all__ = ["registry", "smoothness_L", "NU_PRINTED", "EQ51", "EQ52", "EQ53", "expected_horizons"]

registry = Registry()
g = gamma
_PARAMS = (G2, F, r_max, eps, J_gap)
_GAMMA_P = Domain(GAMMA.description, box=GAMMA.box, to_positive=GAMMA.to_positive, positive_parameters=_PARAMS)
_Y_P = Domain(Y.description, box=Y.box, to_positive=Y.to_positive, dependent=Y.dependent,
              positive_parameters=_PARAMS)
_SRC = "proof of Corollary 3, Appendix G.3"
_sqrt_g = sp.sqrt(g)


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


#: The conclusion the proof of Corollary 3 prints for the batch size: m <= BATCH_BOUND.
BATCH_BOUND = 2 * nu / eps**2


def _conclusion_sufficient(premise, conclusion):
    """Whether the printed ``conclusion`` m <= C(nu, eps) implies ``premise`` for every m > 1.

    Encoded by positivity: m = 1 + d and, solving C(nu, eps) = m + c for nu, every point with
    1 < m <= C is reached by some d > 0, c >= 0, and the numeric fallback samples (d, c) (``None``
    when C cannot be solved for nu).
    """
    c, d = sp.symbols("c d", positive=True)
    solved = [s for s in sp.solve(sp.Eq(conclusion.rhs, m + c), nu) if s.is_positive is not False]
    if len(solved) != 1:
        return Verdict(None, "sympy solve", f"the conclusion {conclusion} cannot be solved for nu")
    # the grid samples the region itself (m = 1 + d, nu from m + c = C), endpoints c = 0 (m = C) included
    suff_dom = Domain(f"m > 1, {conclusion}", box={d: (0, 6), c: (0, 3)}, closed=(c,),
                      dependent={m: 1 + d, nu: solved[0].subs(m, 1 + d)}, to_positive={d: d, c: c},
                      positive_parameters=(eps, L))
    return prove_inequality(premise.lhs, premise.rhs, suff_dom)


@registry.check("corollary3.batch_condition",
                f"{_SRC}: eps^2 m/(2 L nu) <= 1/(L(1-1/m)) implies m <= 2 nu/eps^2")
def batch_condition():
    premise = sp.Le(eps**2 * m / (2 * L * nu), 1 / (L * (1 - 1 / m)))
    conclusion = sp.Le(m, BATCH_BOUND)
    dom = Domain("m > 1, L, nu, eps > 0", box={m: (1, 6), nu: (sp.Rational(1, 4), 3), eps: (sp.Rational(1, 4), 2),
                                               L: (sp.Rational(1, 4), 3)})
    printed = prove_implication(premise, conclusion, dom, n=6)
    exact = prove_equal(1 / (L * (1 - 1 / m)) - eps**2 * m / (2 * L * nu),
                        m * (2 * nu - eps**2 * (m - 1)) / (2 * L * nu * (m - 1)), dom)
    # the stated correction: the printed conclusion is sufficient for the premise (checked, not assumed)
    corrected = all_hold(exact, _conclusion_sufficient(premise, conclusion))
    bound = sp.sstr(conclusion)
    return outcome_with_correction(
        f"Implies({premise}, {conclusion})", printed, corrected,
        correction="for m > 1 the step-size condition is equivalent to m <= 1 + 2 nu/eps^2 "
                   "(1/(L(1-1/m)) - eps^2 m/(2 L nu) = m (2 nu - eps^2 (m-1))/(2 L nu (m-1))); "
                   f"{bound} is sufficient for it, not implied by it: the arrow must point the "
                   "other way",
        consequence=f"The corollary only needs sufficiency (the chosen {bound} makes eta admissible), "
                    "so the result stands; the admissible batch range is in fact up to 1 + 2 nu/eps^2.")


@registry.check("corollary3.stepsize_choice", f"{_SRC}: eta = 4 (J* - J0)/(eps^2 K) = eps^2 m/(2 L nu) with K of (49)")
def stepsize_choice():
    K_choice = 8 * J_gap * L * nu / (m * eps**4)
    lhs = 4 * J_gap / (eps**2 * K_choice)
    dom = Domain("all constants > 0", positive_parameters=(L, nu, m, eps, J_gap))
    return outcome(eq_str(lhs, eps**2 * m / (2 * L * nu), paper=False), prove_equal(lhs, eps**2 * m / (2 * L * nu), dom))


@registry.check("corollary3.eq50", f"eq. (50), {_SRC}")
def eq50():
    # K is not taken from (49) but derived: the smallest K for which the step size eta of (47),
    # eta >= 4 (J* - J0)/(eps^2 K), is admissible in (46), eta <= eps^2 m/(2 L nu)
    H = sp.Symbol("E_H", positive=True)
    K_min = sp.solve(sp.Eq(4 * J_gap / (eps**2 * Kit), eps**2 * m / (2 * L * nu)), Kit)
    dom = Domain("all constants > 0", positive_parameters=(L, nu, m, eps, J_gap, H))
    printed = declare(8 * L * nu * J_gap * H / eps**4, "right side of (50)")
    if len(K_min) != 1:
        return outcome(eq_str(Kit * m * H, printed, paper=False),
                       Verdict(None, "sympy solve", f"expected one solution for K, got {K_min}"))
    v = prove_equal(K_min[0] * m * H, printed, dom)
    return outcome(eq_str(Kit * m * H, printed, paper=False),
                   Verdict(v.holds, f"K solved by sympy from eta of (47) = eta of (46) (K = {sp.sstr(K_min[0])}); "
                                    f"{v.method}", v.detail))


# ----------------------------------------------------------------------------------------
# the constants (51), (52), (53) under the three readings of E[H]
# ----------------------------------------------------------------------------------------
_READINGS = {
    "lemma": {"qpgt": "one horizon, 'E[H] = O(1/(1-gamma)) is obtained from Lemma 1 for UGPOMDP and Q-PGT', as the "
                      "proof prints",
              "rpg": "one horizon, 'E[H] = O(1/(1-sqrt(gamma))) is obtained from Lemma 2 for alpha-QPGT with "
                     "alpha = 1/2', as the proof prints"},
    "text": {"qpgt": "'for Q-PGT in Algorithm 4, E[H] = 2/(1-gamma), as H = H1 + H2', as the proof prints",
             "rpg": "'for alpha-QPGT with alpha = 1/2 in Algorithm 7, E[H] = 2/(1-sqrt(gamma))', as the proof prints"},
    "sampled": {"qpgt": "E[H1 + H2 - 1], the pairs Algorithm 4 visits (the audit's count)",
                "rpg": "E[H1 + H2 - 1], the pairs Algorithm 7 visits (the audit's count)"},
}
#: The readings that are the paper's own printed statements (a failing one heads the finding).
_EXPLICIT = {"lemma": True, "text": True, "sampled": False}


def _constant_reading(estimator, reading_name, printed, domain, fail_status, if_fails):
    horizon = expected_horizons()[estimator][reading_name]
    recomputed = _eq50(estimator, horizon)
    ratio = sp.factor(sp.cancel(recomputed / printed))
    v = prove_equal(ratio, 1, domain)
    shown = _HORIZON_LABELS[estimator][reading_name]
    return reading(f"E[H] = {shown}: {_READINGS[reading_name][estimator]}", v, fail_status=fail_status,
                   explicit=_EXPLICIT[reading_name],
                   if_holds="Recomputed (50) equals the printed constant.",
                   if_fails=f"Recomputed/printed = {sp.sstr(ratio)} exactly. {if_fails}")


@registry.check("corollary3.eq51", f"eq. (51), {_SRC}")
def eq51_constant():
    printed = declare(EQ51, "eq. (51)")
    horizon = expected_horizons()["ugpomdp"]["lemma"]
    v = prove_equal(_eq50("ugpomdp", horizon), printed, _GAMMA_P)
    return outcome(eq_str(sp.Symbol("8*L*nu*J_gap*E_H/epsilon**4"), EQ51, paper=False), v,
                   note="E[H] = 1/(1 - gamma): Lemma 1, the text of the proof and the pairs Algorithm 2 visits "
                        "agree for UGPOMDP (one horizon); L of Lemma 3, nu of (29).")


def _constant_with_readings(estimator, eq, printed, domain, text_note, sampled_note):
    printed = declare(printed, f"eq. ({eq[2:]})")
    readings = (
        _constant_reading(estimator, "lemma", printed, domain, REFUTED, ""),
        _constant_reading(estimator, "text", printed, domain, INCONSISTENT, text_note),
        _constant_reading(estimator, "sampled", printed, domain, REFUTED, sampled_note),
    )
    return outcome_readings(eq_str(sp.Symbol("8*L*nu*J_gap*E_H/epsilon**4"), printed, paper=False),
                            "(50) recomputed with L of Lemma 3, nu of (29) and each reading of E[H]; "
                            "recomputed - printed reduced by cancel", readings,
                            note="The order in gamma and eps stands in every reading.")


@registry.check("corollary3.eq52", f"eq. (52), {_SRC}")
def eq52_constant():
    return _constant_with_readings(
        "qpgt", "eq52", EQ52, _GAMMA_P,
        "The proof states E[H] = 2/(1-gamma) for Q-PGT, which gives 32, not the printed 16; the text after "
        "Corollary 3 uses E[H] = 1/(1-gamma) (Lemma 1), which gives 16: the two statements disagree.",
        "Counting the H1 + H2 - 1 state-action pairs Algorithm 4 visits, E = (1+gamma)/(1-gamma) and the "
        "constant is 16 (1 + gamma): the printed 16 understates it by the factor 1 + gamma < 2.")


@registry.check("corollary3.eq53", f"eq. (53), {_SRC}")
def eq53_constant():
    return _constant_with_readings(
        "rpg", "eq53", EQ53, _Y_P,
        "The proof states E[H] = 2/(1-sqrt(gamma)) for RPG, which gives 32; the printed 16 is the H2 horizon "
        "1/(1-sqrt(gamma)) alone (as the text after Corollary 3 uses).",
        "Counting the pairs Algorithm 7 visits, E[H1 + H2 - 1] = 1/(1-gamma) + sqrt(gamma)/(1-sqrt(gamma)) and "
        "the constant is 16 (sqrt(gamma) + 1/(1+sqrt(gamma))) -> 24 as gamma -> 1: the printed 16 understates it.")


@registry.check("corollary3.horizon_text.qpgt",
                f"{_SRC}: 'for Q-PGT in Algorithm 4, E[H] = 2/(1-gamma), as H = H1 + H2'")
def horizon_text_qpgt():
    printed = declare(2 / (1 - g), "E[H] = 2/(1 - gamma)")
    sum_h = _mean_horizon(g) + _mean_horizon(g)               # E[H1 + H2], H1, H2 - 1 ~ Geom(1 - gamma)
    pairs = expected_horizons()["qpgt"]["sampled"]           # E[H1 + H2 - 1]
    readings = (
        reading("'E[H] = 2/(1-gamma), as H = H1 + H2': H = H1 + H2, as the sentence defines it",
                prove_equal(sum_h, printed, GAMMA), explicit=True,
                if_holds="E[H1] = E[H2] = 1/(1-gamma) (generating-function sums), so E[H1 + H2] = 2/(1-gamma)."),
        reading("H = the number of state-action pairs Algorithm 4 visits, H1 + H2 - 1 (the audit's count)",
                prove_equal(pairs, printed, GAMMA),
                fail_status=HOLDS_LOOSELY, factor=loose_factor(printed, pairs),
                if_fails="s_(H1-1) starts the Q-estimation loop and is not sampled twice, so the count is "
                         "H1 + H2 - 1 with mean (1+gamma)/(1-gamma): 2/(1-gamma) is off by one and conservative "
                         "(larger by 2/(1+gamma) -> 1); O(1/(1-gamma)) is unaffected."),
    )
    if readings[1].status == HOLDS_LOOSELY and prove_inequality(pairs, printed, GAMMA).holds is not True:
        readings = (readings[0], Reading(readings[1].label, REFUTED, "2/(1-gamma) is not an upper bound of the count."))
    return outcome_readings(eq_str(sp.Symbol("E[H_Algorithm4]"), printed, paper=False),
                            "E[H1], E[H2] by the generating-function sum of the geometric law; each reading "
                            "compared with the printed 2/(1-gamma)", readings)


@registry.check("corollary3.horizon_text.rpg",
                f"{_SRC}: 'for alpha-QPGT with alpha = 1/2 in Algorithm 7, E[H1] = E[H2] = 1/(1-sqrt(gamma))'")
def horizon_text_rpg():
    printed = declare(1 / (1 - y), "E[H1] = 1/(1 - sqrt(gamma))")
    eh1 = _mean_horizon(y**2)  # H1 - 1 ~ Geom(1 - gamma) (Algorithm 7, Remark 7)
    readings = (
        reading("'E[H1] = E[H2] = 1/(1-sqrt(gamma))' for the H1 of Algorithm 7 (H1 - 1 ~ Geom(1 - gamma))",
                prove_equal(eh1, printed, Y), fail_status=INCONSISTENT, explicit=True,
                if_fails="Algorithm 7 and Remark 7 draw H1 - 1 ~ Geom(1 - gamma), so E[H1] = 1/(1-gamma); "
                         "the sentence disagrees with the algorithm. Only E[H2] = 1/(1-sqrt(gamma))."),
        reading("1/(1-sqrt(gamma)) as a bound of E[H1] (the audit's kinder reading: what the sample complexity needs)",
                prove_inequality(eh1, printed, Y), if_holds="1/(1-gamma) = 1/((1-sqrt(gamma))(1+sqrt(gamma))) "
                "<= 1/(1-sqrt(gamma)): larger by the factor 1 + sqrt(gamma) <= 2; O(1/(1-sqrt(gamma))) stands."),
    )
    if readings[1].status == HOLDS and readings[0].status != HOLDS:
        readings = (readings[0], Reading(readings[1].label, HOLDS_LOOSELY, readings[1].detail, "1+sqrt(gamma)"))
    return outcome_readings(eq_str(sp.Symbol("E[H1]"), printed, paper=False),
                            "E[H1] by the generating-function sum of Geom(1 - gamma); each reading compared with "
                            "the printed 1/(1-sqrt(gamma))", readings)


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


def _alpha_ugpomdp_profile():
    """lim_(gamma->1) (1-gamma)^6 K m E[H] / C of alpha-UGPOMDP (C = 8 r_max^3 G^2 (G^2+F) (J*-J0)/eps^4).

    (50) with nu = G^2 r_max^2 f1(gamma^alpha) (29), E[H] = 1/(1-gamma^(1-alpha)) (Lemma 2), L of Lemma 3;
    the limit is psi(alpha) = (3+alpha)/((1+alpha)^2 (1-alpha)), by sympy (gamma = exp(-s), s -> 0+).
    """
    return psi_limit_profile()


@registry.check("corollary3.ugpomdp_best_near_1",
                "Section 1 and Corollary 3 (Section 4.2): 'UGPOMDP achieves the best sample complexity "
                "O(1/((1-gamma)^6 eps^4)) among the others when gamma is close to 1'")
def ugpomdp_best():
    e51_printed = declare(EQ51, "eq. (51)")
    e51 = e51_printed.subs(g, y**2)
    e52 = EQ52.subs(g, y**2)
    # the sentence's order O(1/((1-gamma)^6 eps^4)) is (51)'s, and it is the smallest
    orders = all_hold(prove_order(e51_printed, 1 / ((1 - g) ** 6 * eps**4), (g, eps)),
                      prove_limit(e51 / e52, y, 1, 0, _Y_P, rational=True),
                      prove_limit(e51 / EQ53, y, 1, 0, _Y_P, rational=True))
    psi, v_psi = _alpha_ugpomdp_profile()
    a_star = sp.sqrt(5) - 2
    # (51)'s constant as printed, in units of 8 C: the profile psi of alpha-UGPOMDP is compared with it
    psi51 = sp.cancel(e51_printed * (1 - g) ** 6 * eps**4 / (8 * J_gap * G2 * r_max**3 * (G2 + F)))
    ratio_at_star = sp.nsimplify(psi.subs(alpha, a_star) / psi51) if psi51.is_number else sp.nan
    better = prove_inequality(psi.subs(alpha, a_star), psi51, Domain("constants", box={}), strict=True) \
        if psi51.is_number else Verdict(None, f"(51) is not a constant times C/(1-gamma)^6: {sp.sstr(psi51)}")
    same_order = Verdict(v_psi.holds, f"(1-gamma)^6 times alpha-UGPOMDP's (50) tends to 8 psi(alpha) C, finite and "
                                      f"non-zero on [0, 1): the same order as (51); {v_psi.method}", v_psi.detail)
    readings = (
        reading("'the best sample complexity O(1/((1-gamma)^6 eps^4))' as the best order: no estimator of the paper has a smaller order than (1-gamma)^-6",
                all_hold(orders, same_order), explicit=True,
                if_holds="(51)/(52) = 3(1-gamma)/2 -> 0 and (51)/(53) -> 0 like (1-gamma); alpha-UGPOMDP shares the "
                         "order (1-gamma)^-6, alpha-QPGT has (1-gamma)^-7."),
        reading("best bound, alpha-UGPOMDP (0 < alpha < 1) among the others", Verdict(
            None if better.holds is None else not better.holds, "the gamma -> 1 profile psi(alpha) of (50) for "
            "alpha-UGPOMDP against (51)'s constant over 8 C (24/8 = psi(0) = 3)", better.detail),
                if_fails=f"At alpha = sqrt(5) - 2 ~ 0.236 the bound is smaller than UGPOMDP's (51) by the factor "
                         f"psi(sqrt(5)-2)/psi(0) = {sp.N(ratio_at_star, 6)} as gamma -> 1 (every alpha with "
                         "psi(alpha) < 3, about 0 < alpha < 0.47, does better): UGPOMDP is not the best among the "
                         "others once alpha-UGPOMDP is one of them."),
    )
    return outcome_readings("Eq(Limit((51)/(52), gamma, 1), 0) & Eq(Limit((51)/(53), gamma, 1), 0) & "
                            "Le(S(UGPOMDP), S(alpha-UGPOMDP)) as gamma -> 1",
                            "sympy limits of the ratios of (51), (52), (53); the gamma -> 1 profile of (50) for "
                            "alpha-UGPOMDP", readings)


@registry.check("corollary3.qpgt_below_rpg",
                "text after Corollary 3: Q-PGT's sample complexity is smaller than RPG's, although its nu is larger")
def qpgt_below_rpg():
    v_sc = prove_inequality(EQ52.subs(g, y**2), EQ53, _Y_P, strict=True)
    v_nu = prove_inequality(NU_PRINTED["rpg"], NU_PRINTED["qpgt"].subs(g, y**2), _Y_P, strict=True)
    st = f"{lt_str(sp.Symbol('eq52'), sp.Symbol('eq53'), paper=False)} & {lt_str(sp.Symbol('nu_RPG'), sp.Symbol('nu_QPGT'), paper=False)}"
    return outcome(st, all_hold(v_sc, v_nu))
