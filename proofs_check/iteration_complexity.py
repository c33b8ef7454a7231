r"""Proposition 1 (eqs. 15-16) and its proof (eqs. 25-28, Appendix F.1), Corollary 1 (eq. 17,
Appendix F.2) and Corollary 2 (eq. 20, Appendix G.2).

Symbols: :math:`\delta_k = E[J^\star - J^{(k)}] \ge 0`, :math:`g_k = E\|G^{(k)}\|^2`, the constants
:math:`A, B, C \ge 0` of Assumption 4 (eq. 14), :math:`L > 0`, the step :math:`\eta`, the weights
:math:`w_k = w_{k-1}/(1+L\eta^2A)` of the proof.  A finite telescoping sum is decided for every
:math:`K = 1, \dots, K_{\max}` with symbolic :math:`\delta_0, \dots, \delta_K`.

Corollary 1 is decided on a grid over its premise (``_COR1_DOMAIN``: :math:`A = 0`, :math:`B = 0`,
:math:`C = 0` and :math:`K` at the bound (17) included, :math:`\epsilon` down to :math:`2\cdot10^{-4}`).
"""

from __future__ import annotations

import sympy as sp

from .notation import L, a_, eq_str, eps, eta, le_str, m, nu
from .primitives import Domain, Verdict, all_hold, prove_equal, prove_inequality
from .registry import Registry, outcome, outcome_with_correction
from .sites import declare

__all__ = ["registry", "K_MAX", "rhs15", "rhs16", "rhs20", "corollary1_gap", "Largest"]

registry = Registry()
#: Telescoping sums and weight products are decided for K = 1, ..., K_MAX.
K_MAX = 6

A4, B4, C4 = sp.symbols("A B C", positive=True)      # Assumption 4 (A, B, C > 0 here; A = 0 separately)
Kit = sp.Symbol("K", positive=True)
delta0, w_m1, s_, u_ = sp.symbols("delta_0 w_m1 s u", positive=True)
J_k, Jstar, gn, E_hat, inner = sp.symbols("J_k Jstar Gsq Ehat inner", real=True)
_DELTAS = sp.symbols(f"delta0:{K_MAX + 1}", positive=True)
d_k, d_k1, g_k = sp.symbols("delta_k delta_k1 g_k", positive=True)
_SRC = "Proposition 1, Section 4.1; proof in Appendix F.1"

#: Everything positive (the positivity argument needs no substitution).
_POS = Domain("L, eta, A, B, C, delta, w > 0", box={}, to_positive={L: L},
              positive_parameters=(L, eta, A4, B4, C4, delta0, w_m1, s_, d_k, d_k1, g_k, *_DELTAS))


def rhs15(A=A4, B=B4, C=C4, K=Kit):
    """The right-hand side of eq. (15) as printed."""
    return 2 * delta0 * (1 + L * eta**2 * A) ** K / (eta * K * (2 - L * B * eta)) + L * C * eta / (2 - L * B * eta)


def rhs16(B=B4, C=C4, K=Kit):
    """The right-hand side of eq. (16) as printed."""
    return 2 * delta0 / (eta * K * (2 - L * B * eta)) + L * C * eta / (2 - L * B * eta)


def rhs20(K=Kit):
    """The right-hand side of eq. (20) as printed."""
    B = 1 - 1 / m
    return 2 * delta0 / (eta * K * (2 - L * eta * B)) + L * nu * eta / (m * (2 - L * eta * B))


# ----------------------------------------------------------------------------------------
# proof of Proposition 1
# ----------------------------------------------------------------------------------------
@registry.check("prop1.proof.descent", f"proof of Proposition 1, Appendix F.1: the descent step and the bound via (14)")
def descent():
    c14 = declare(2 * A4 * (Jstar - J_k) + B4 * gn + C4, "the right-hand side of (14)")
    printed = declare(J_k + eta * (1 - L * B4 * eta / 2) * gn - L * eta**2 * A4 * (Jstar - J_k) - L * C4 * eta**2 / 2,
                      "the last line of the first display of the proof of Proposition 1")
    before = J_k + eta * gn - L * eta**2 / 2 * E_hat                 # E_k[J^(k+1)] >= this (E_k[G_hat] = G)
    with_14 = J_k + eta * gn - L * eta**2 / 2 * c14
    dom = Domain(_POS.description + ", E||G_hat||^2 = (14) - s, s >= 0", box={}, to_positive={L: L},
                 positive_parameters=_POS.positive_parameters, dependent={E_hat: c14 - s_})
    via14 = prove_inequality(with_14, before, dom)
    expanded = prove_equal(with_14, printed, Domain("all real", box={J_k: (-1, 1), Jstar: (-1, 1), gn: (0, 2)},
                                                   positive_parameters=(L, eta, A4, B4, C4)))
    v = all_hold(via14, expanded)
    st = eq_str(J_k + eta * gn - L * eta**2 / 2 * sp.Symbol("E_k||G_hat||^2"), printed, paper=False)
    return outcome(st, v, note="The first inequality is Assumption 3 (L-smoothness) at theta^(k+1) - theta^(k) = eta G_hat; "
                               "E_k[G_hat] = G because alpha-UPG is unbiased (Lemmas 1-2).")


def _eq25_forms():
    """(25) as printed and as obtained from the display before it, both as RHS - LHS."""
    printed = declare((1 + L * eta**2 * A4) * d_k - d_k1 + L * C4 * eta**2 / 2 - eta * (1 - L * B4 * eta / 2) * g_k,
                      "(25), right-hand side minus left-hand side")
    # E[J* - J^(k+1)] + eta(1 - LB eta/2) g_k <= (1 + L eta^2 A) E[J* - J^(k)] + LC eta^2/2, rearranged
    before = (1 + L * eta**2 * A4) * d_k + L * C4 * eta**2 / 2 - (d_k1 + eta * (1 - L * B4 * eta / 2) * g_k)
    return printed, before


@registry.check("prop1.eq25", f"eq. (25) and the two displays before it, {_SRC}")
def eq25():
    printed, before = _eq25_forms()
    # -(J* - E_k J^(k+1)) >= -(1 + L eta^2 A)(J* - J^(k)) + ...: the previous line minus J*
    line = J_k + eta * (1 - L * B4 * eta / 2) * gn - L * eta**2 * A4 * (Jstar - J_k) - L * C4 * eta**2 / 2 - Jstar
    subtracted = -(1 + L * eta**2 * A4) * (Jstar - J_k) + eta * (1 - L * B4 * eta / 2) * gn - L * C4 * eta**2 / 2
    dom = Domain("all real", box={J_k: (-1, 1), Jstar: (-1, 1), gn: (0, 2)}, positive_parameters=(L, eta, A4, B4, C4))
    v = all_hold(prove_equal(line, subtracted, dom), prove_equal(printed, before, _POS))
    return outcome(le_str(sp.Symbol("eta(1 - LB eta/2) g_k"),
                          sp.Symbol("(1 + L eta^2 A) delta_k - delta_(k+1) + LC eta^2/2"), paper=False), v)


def _weights(K, c):
    """w_(-1), w_0, ..., w_(K-1) with w_k = w_(k-1)/(1 + c)."""
    w = [w_m1]
    for _ in range(K):
        w.append(w[-1] / (1 + c))
    return w


@registry.check("prop1.eq26", f"eq. (26) (multiplying (25) by w_k/eta and the telescoping sum), {_SRC}")
def eq26():
    c = L * eta**2 * A4
    rescale = prove_equal(_weights(1, c)[1] * (1 + c) / eta, declare(w_m1 / eta, "w_(k-1)/eta of the display before (26)"),
                          _POS)
    sums = []
    for K in range(1, K_MAX + 1):
        w = _weights(K, c)                          # w[k + 1] = w_k
        lhs = sum(w[k] / eta * _DELTAS[k] - w[k + 1] / eta * _DELTAS[k + 1] for k in range(K))
        rhs = declare(w_m1 / eta * _DELTAS[0] - w[K] / eta * _DELTAS[K], f"telescoped sum of (26), K = {K}")
        sums.append(prove_equal(lhs, rhs, _POS))
    drop = prove_inequality(w_m1 / eta * _DELTAS[0] - _weights(K_MAX, c)[K_MAX] / eta * _DELTAS[K_MAX],
                            w_m1 / eta * _DELTAS[0], _POS)
    v = all_hold(rescale, *sums, drop)
    st = le_str(sp.Symbol("(1 - LB eta/2) sum_k w_k g_k"), sp.Symbol("w_(-1) delta_0/eta + LC eta/2 sum_k w_k"), paper=False)
    return outcome(st, Verdict(v.holds, f"w_k (1 + L eta^2 A)/eta = w_(k-1)/eta: {rescale.method}; telescoping for K = 1.."
                                        f"{K_MAX} with symbolic delta_k: {sums[0].method}; dropping -w_(K-1) delta_K/eta "
                                        f"(delta_K >= 0): {drop.method}", v.detail, instances=K_MAX),
                   note="The display before (26) prints w_(t-1) for w_(k-1) (t is the iteration index k).")


@registry.check("prop1.eq27_eq28", f"eqs. (27)-(28): W_K >= K w_(K-1) = K w_(-1)/(1 + L eta^2 A)^K, {_SRC}")
def eq27_28():
    c = L * eta**2 * A4
    parts = []
    for K in range(1, K_MAX + 1):
        w = _weights(K, c)
        closed = declare(Kit * w_m1 / (1 + c) ** Kit, "K w_(-1)/(1 + L eta^2 A)^K").subs(Kit, K)
        parts.append(prove_equal(K * w[K], closed, _POS))
        parts.append(prove_inequality(K * w[K], sum(w[1:]), _POS))   # W_K >= K min_i w_i = K w_(K-1)
    v = all_hold(*parts)
    # (28) from (27): w_(-1)/W_K <= (1 + L eta^2 A)^K / K
    lhs28 = declare(delta0 * (1 + c) ** Kit / (eta * Kit) + L * C4 * eta / 2, "the right-hand side of (28)")
    K = K_MAX
    via27 = w_m1 / sum(_weights(K, c)[1:]) * delta0 / eta + L * C4 * eta / 2
    v28 = prove_inequality(via27, lhs28.subs(Kit, K), _POS)
    v = all_hold(v, v28)
    st = le_str(sp.Symbol("(1 - LB eta/2) min_k g_k"), lhs28, paper=False)
    return outcome(st, Verdict(v.holds, f"K = 1..{K_MAX}, symbolic L, eta, A: {v.method.split(';')[0]}", v.detail,
                               instances=K_MAX))


@registry.check("prop1.eq15", f"eq. (15), {_SRC}")
def eq15():
    printed = declare(rhs15(), "the right-hand side of (15)")
    from28 = (delta0 * (1 + L * eta**2 * A4) ** Kit / (eta * Kit) + L * C4 * eta / 2) / (1 - L * B4 * eta / 2)
    dom = Domain("L, eta, A, B, C, delta_0 > 0, K = 1..8", box={}, integers={Kit: (1, 8)},
                 positive_parameters=(L, eta, A4, B4, C4, delta0))
    divide = prove_equal(from28, printed, dom)
    # the step-size condition eta in (0, 2/(LB)) makes 1 - LB eta/2 > 0: eta = u 2/(LB), 0 < u < 1
    positive = prove_inequality(0, (1 - L * B4 * eta / 2).subs(eta, u_ * 2 / (L * B4)),
                                Domain("0 < u < 1", box={u_: (0, 1)}, to_positive={u_: 1 / (1 + a_)},
                                       positive_parameters=(L, B4)), strict=True)
    v = all_hold(divide, positive)
    return outcome(le_str(sp.Symbol("min_k E||G^(k)||^2"), printed, paper=False), v,
                   note="Dividing (28) by 1 - LB eta/2 > 0 (eta < 2/(LB); B = 0 allows every eta > 0).")


@registry.check("prop1.eq16", f"eq. (16) (A = 0, theta_U uniform over the iterates), {_SRC}")
def eq16():
    printed = declare(rhs16(), "the right-hand side of (16)")
    K = K_MAX
    # A = 0: w_k = w_(-1), W_K = K w_(-1); (26) divided by W_K and by 1 - LB eta/2
    from26 = (w_m1 / eta * delta0 / (K * w_m1) + L * C4 * eta / 2) / (1 - L * B4 * eta / 2)
    dom = Domain("L, eta, B, C, delta_0 > 0", box={}, positive_parameters=(L, eta, B4, C4, delta0, w_m1))
    same = prove_equal(from26, printed.subs(Kit, K), dom)
    agrees = prove_equal(rhs15(A=0), printed, Domain("L, eta, B, C, delta_0 > 0, K = 1..8", box={},
                                                     integers={Kit: (1, 8)}, positive_parameters=(L, eta, B4, C4, delta0)))
    v = all_hold(same, agrees)
    return outcome(le_str(sp.Symbol("E||G(theta_U)||^2"), printed, paper=False),
                   Verdict(v.holds, f"(26) with A = 0 divided by W_K = K w_(-1) (K = {K}): {same.method}; (16) is (15) at "
                                    f"A = 0: {agrees.method}", v.detail),
                   note="E||G(theta_U)||^2 = (1/K) sum_k g_k for theta_U uniform over theta^(0..K-1).")


# ----------------------------------------------------------------------------------------
# Corollary 1
# ----------------------------------------------------------------------------------------
a4, b4, c4, kappa = sp.symbols("a b c kappa", nonnegative=True)
_ia, _ib, _ic, _ie, _ik = sp.symbols("i_a i_b i_c i_eps i_kappa", integer=True, nonnegative=True)
_COR1_DOMAIN = Domain("L = 1 and delta_0 = 1 without loss of generality (eta = zeta/L, a = A/L, delta' = L delta_0; "
                      "then (delta, eps^2, C) -> lambda (delta, eps^2, C) leaves the corrected claim unchanged); "
                      "A = (3^i_a - 1)/8 in {0, 1/4, 1}, B = i_b/2 in {0, 1/2, 1}, C = (4^i_c - 1)/12 in "
                      "{0, 1/4, 5/4}, eps = 2/100^i_eps in {2, 0.02, 0.0002}, K = kappa K_(17) with kappa = 4^i_kappa "
                      "in {1, 4} (162 points; A = B = C = 0 leaves eta undefined)",
                      integers={_ia: (0, 2), _ib: (0, 2), _ic: (0, 2), _ie: (0, 2), _ik: (0, 1)})
#: The grid values of the premise's variables, in the index variables of ``_COR1_DOMAIN``.
_COR1_VALUES = {a4: (3**_ia - 1) / 8, b4: _ib / 2, c4: (4**_ic - 1) / 12, eps: 2 / 100**_ie, kappa: 4**_ik,
                delta0: sp.Integer(1)}


class Largest(sp.Function):
    """``max`` of its arguments, never evaluated symbolically (numerically: Python's ``max`` on mpmath numbers).

    The step of Corollary 1 is a minimum of three entries; as an unevaluated function its grid
    expression is built, decided and mutated without sympy comparing symbolic arguments.
    """

    @classmethod
    def eval(cls, *args):
        return None

    def _mpmathcode(self, printer):
        return "max(" + ", ".join(printer._print(a) for a in self.args) + ")"

    _lambdacode = _numpycode = _mpmathcode


def corollary1_gap(third_entry, values=None):
    """RHS of (15) minus epsilon^2 at the step of Corollary 1 and K = kappa * (17), with L = 1 (a, b, c = A, B, C).

    Parameters
    ----------
    third_entry : sympy expression
        The third entry of the minimum defining eta (printed: epsilon/(2 L C) = epsilon/(2c)).
    values : dict, optional
        Substituted into every variable first.
    """
    v = dict(values or {})
    a_v, b_v, c_v, d_v, e_v, k_v = (v.get(s_, s_) for s_ in (a4, b4, c4, delta0, eps, kappa))
    third = sp.sympify(third_entry).subs(v)
    K17 = 12 * d_v / e_v**2 * Largest(b_v, 12 * a_v * d_v / e_v**2, 2 * c_v / e_v**2)
    K = k_v * K17
    step = 1 / Largest(sp.sqrt(a_v * K), b_v, 1 / third)
    rhs = 2 * d_v * (1 + step**2 * a_v) ** K / (step * K * (2 - b_v * step)) + c_v * step / (2 - b_v * step)
    return rhs - e_v**2


@registry.check("corollary1.eq17", "Corollary 1 (Corollary 1 in [20]), eq. (17), Section 4.1, and its proof in "
                                   "Appendix F.2: eta = min{1/sqrt(LAK), 1/(LB), eps/(2LC)} and (17) give (15) <= eps^2")
def corollary1():
    third = declare(eps / (2 * c4), "the third entry eps/(2LC) of the step of Corollary 1 (L = 1)")
    printed = prove_inequality(corollary1_gap(third, _COR1_VALUES), 0, _COR1_DOMAIN)
    corrected = prove_inequality(corollary1_gap(eps**2 / (2 * c4), _COR1_VALUES), 0, _COR1_DOMAIN)
    st = le_str(rhs15(), eps**2, paper=False)
    return outcome_with_correction(
        st, printed, corrected, correction="eta = min{1/sqrt(LAK), 1/(LB), eps^2/(2LC)}",
        consequence=("With the printed eps/(2LC) the second term of (15) is LC eta/(2 - LB eta) >= eps/4 whenever that "
                     "entry is the minimum (small eps, small B), which is O(eps), not O(eps^2); with eps^2/(2LC) "
                     "the bound (15) <= eps^2 holds under (17) on the whole grid, so K = O(eps^-4) and the corollary "
                     "stands"),
        note=f"Grid: {_COR1_DOMAIN.description}.")


# ----------------------------------------------------------------------------------------
# Corollary 2
# ----------------------------------------------------------------------------------------
_M_DOMAIN = Domain("m >= 1 (m = 1 + a), L, eta, nu, delta_0 > 0, K = 1..8", box={}, integers={Kit: (1, 8)},
                   dependent={m: 1 + a_}, positive_parameters=(L, eta, nu, delta0, a_))


@registry.check("corollary2.eq20", "Corollary 2, eq. (20), Section 4.2, and its proof in Appendix G.2: (16) with "
                                   "A = 0, B = 1 - 1/m, C = nu/m")
def corollary2():
    printed = declare(rhs20(), "the right-hand side of (20)")
    consts = {B4: 1 - 1 / m, C4: nu / m}
    plug = prove_equal(rhs16().subs(consts), printed, _M_DOMAIN)
    # Theorem 6's (19) is (14) with A = 0, B = 1 - 1/m, C = nu/m
    r14 = 2 * 0 * delta0 + B4 * gn + C4
    nineteen = (1 - 1 / m) * gn + nu / m
    as14 = prove_equal(r14.subs(consts), nineteen, Domain("m >= 1", box={gn: (0, 2)}, dependent={m: 1 + a_},
                                                          positive_parameters=(nu, a_)))
    step = prove_equal(2 / (L * B4), declare(2 / (L * (1 - 1 / m)), "the step bound 2/(L(1 - 1/m)) of Corollary 2"),
                       Domain("m > 1", box={}, dependent={B4: 1 - 1 / (1 + a_), m: 1 + a_},
                              positive_parameters=(L, a_)))
    v = all_hold(plug, as14, step)
    return outcome(le_str(sp.Symbol("E||grad J(theta_U)||^2"), printed, paper=False), v,
                   note="At m = 1, B = 0 and the step range is (0, oo) as Proposition 1 allows. The sentence of Corollary 2 "
                        "'where nu and L are provided in Lemma 3 and Theorem 6 respectively' swaps the two sources: "
                        "L is Lemma 3's r_max (G^2 + F)/(1 - gamma)^2 and nu is Theorem 6's (eq. 29), as the proof "
                        "in Appendix G.2 uses them.")
