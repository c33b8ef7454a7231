r"""Theorem 8 (Appendix G.1), Parts I-V: every displayed line of (32), (33), (37), (39), (*),
the "So, (39) is upper bounded by" display, (43) and Part V; and Lemma 6 (eq. 56) used in them.

Probabilistic steps are checked as the deterministic inequality they reduce to, on an instance
with symbolic entries (said so in each ``method``):

* Cauchy-Schwarz :math:`\|\sum_t w_t r_t v_t\|^2 \le (\sum_t w_t r_t^2)(\sum_t w_t\|v_t\|^2)` --
  the difference is the weighted Lagrange sum
  :math:`\sum_{s<t} w_s w_t \|r_s v_t - r_t v_s\|^2` (a sum of squares);
* :math:`|r_t|\le r_{\max}` -- positivity after :math:`r_t = r_{\max}(c_t-1)/(c_t+1)`, :math:`c_t>0`;
* Assumption 5 (:math:`\mathbb{E}\|\nabla\log\pi\|^2 \le G^2`) -- positivity after
  :math:`e_t = G^2/(1+c_t)`;
* Lemma 6 -- exact enumeration on a 2-state, 2-action MDP with action-dependent transitions.

The series are decided in :math:`x = \gamma^\alpha`, :math:`p = \gamma^{1-\alpha}`
(:mod:`proofs_check.notation`), where they are rational.
"""

from __future__ import annotations

import functools
import itertools

import sympy as sp

from .notation import (GAMMA, XP, Y, alpha, eq_str, f1_closed, f1_printed, f2_closed, f2_printed, gamma, k,
                       le_str, p, r_max, t, x, y)
from .primitives import (Domain, Verdict, all_hold, power_series_sum, prove_equal, prove_inequality,
                         prove_series, sympy_sum)
from .registry import Registry, outcome, outcome_loosely, outcome_with_correction

__all__ = ["registry", "STAR_LINE3", "UPPER_BOUND_DISPLAY"]

registry = Registry()
g = gamma
oo = sp.oo
G2 = sp.Symbol("G2", positive=True)
_G1 = "Theorem 8, Appendix G.1"
_XPK = Domain(XP.description + ", k = 0, 1, ...", box=XP.box, integers={k: (0, 8)}, dependent=XP.dependent)
#: 0 < gamma < 1 with the constants G^2, r_max > 0 on the grid too (so that a wrong constant is caught).
_GAMMA_GR = Domain(GAMMA.description + ", G^2, r_max > 0",
                   box={**GAMMA.box, G2: (sp.Rational(1, 2), sp.Integer(3)), r_max: (sp.Rational(1, 2), sp.Integer(3))},
                   to_positive=GAMMA.to_positive, positive_parameters=(G2, r_max))

# ----------------------------------------------------------------------------------------
# printed pieces of Part III
# ----------------------------------------------------------------------------------------
_A_K = (1 - x ** (k + 1)) / (1 - x) - (k + 1) * x ** (k + 1)      # bracket of (39)'s last line
#: The five printed terms of the second line of (*) (gamma^(k+alpha) = (xp)^k x, etc.).
_STAR_LINE2_BASIS = (
    p**k / (1 - x),
    (x * p) ** k * x / (1 - x),
    (x * p) ** k * x ** (k + 2) / (1 - x),
    (k + 1) * (x * p) ** k * x,
    (k + 1) * (x * p) ** k * x ** (k + 2),
)
_STAR_LINE2_PRINTED = (1, -1, 1, -1, 1)
_STAR_LINE2_CORRECT = (1, -2, 1, -1, 1)
#: Third line of (*), term by term.
STAR_LINE3 = (
    1 / ((1 - x) * (1 - p)),
    -2 * x / ((1 - x) * (1 - x * p)),
    x**2 / ((1 - x) * (1 - x**2 * p)),
    -x / (1 - x * p) ** 2,
    x**2 / (1 - x**2 * p) ** 2,
)
#: The five terms of the display "So, (39) is upper bounded by" (divided by G^2 r_max^2).
UPPER_BOUND_DISPLAY = (
    1 / (1 - x) ** 3,
    -2 * (x - x * p) / ((1 - x) ** 3 * (1 - x * p)),
    (x**2 - x**2 * p) / ((1 - x) ** 3 * (1 - x**2 * p)),
    -(x - x * p) / ((1 - x) ** 2 * (1 - x * p) ** 2),
    (x**2 - x**2 * p) / ((1 - x) ** 2 * (1 - x**2 * p) ** 2),
)


@functools.lru_cache(maxsize=None)
def _s57_k():
    """sum_(t=0)^k (t+1) x^t by sympy summation (computed on first use, not at import)."""
    return sympy_sum((t + 1) * x**t, t, 0, k, _XPK)


def _star_summand():
    """Summand of (*) as in its first line: (gamma^((1-alpha)k) - gamma^(k+alpha)) * bracket."""
    return (p**k - (x * p) ** k * x) * _A_K


def _series(summand):
    return power_series_sum(summand, k)[0]


# ----------------------------------------------------------------------------------------
# deterministic reductions of the probabilistic steps
# ----------------------------------------------------------------------------------------
_N_TERMS = 3  # Cauchy-Schwarz instances: t = 0, 1, 2 with vectors in R^2
_R = sp.symbols("r0:4", real=True)
_V = [sp.symbols(f"v{i}_0:2", real=True) for i in range(_N_TERMS)]
_C = sp.symbols("c0:4", positive=True)
_E = sp.symbols("e0:4", positive=True)


def _cauchy_schwarz_verdict(weights):
    """(sum w r^2)(sum w |v|^2) - |sum w r v|^2 equals the weighted Lagrange sum of squares."""
    n = _N_TERMS
    lhs_vec = [sum(weights[i] * _R[i] * _V[i][j] for i in range(n)) for j in range(2)]
    gap = (sum(weights[i] * _R[i] ** 2 for i in range(n)) * sum(weights[i] * (_V[i][0] ** 2 + _V[i][1] ** 2)
                                                                  for i in range(n))
           - sum(c**2 for c in lhs_vec))
    lagrange = sum(weights[s] * weights[u] * sum((_R[s] * _V[u][j] - _R[u] * _V[s][j]) ** 2 for j in range(2))
                   for s in range(n) for u in range(s + 1, n))
    free = {*_R[:n], *itertools.chain(*_V)}
    dom = Domain("r_t, v_t real, 0 < x < 1", box={**{s: (sp.Integer(-1), sp.Integer(1)) for s in free},
                                                     x: (sp.Integer(0), sp.Integer(1))})
    v = prove_equal(gap, lagrange, dom)
    return Verdict(v.holds, f"Lagrange identity (instance: {n} terms, vectors in R^2): difference = "
                            f"sum_(s<t) w_s w_t ||r_s v_t - r_t v_s||^2, a sum of non-negative terms; {v.method}",
                   v.detail)


_U = sp.symbols("u0:4", real=True)       # r_t = r_max u_t, u_t in [-1, 1]
_W = sp.symbols("w0:4", nonnegative=True)  # e_t = G^2 w_t, w_t in [0, 1]
#: Where the positive parameters r_max and G^2 are sampled: on both sides of 1.
_PARAMETER_RANGE = (sp.Rational(1, 4), sp.Integer(4))


def _r_bound_domain(n, with_x=False):
    """The premise |r_t| <= r_max in full: r_t = r_max u_t, u_t in [-1, 1] (endpoints too), r_max in [1/4, 4]."""
    box = {u: (sp.Integer(-1), sp.Integer(1)) for u in _U[:n]}
    box[r_max] = _PARAMETER_RANGE
    to_pos = {u: (c - 1) / (c + 1) for u, c in zip(_U[:n], _C)}
    if with_x:
        box[x] = (sp.Integer(0), sp.Integer(1))
        to_pos[x] = 1 / (1 + sp.Symbol("a", positive=True))
    return Domain("|r_t| <= r_max" + (", 0 < x < 1" if with_x else ""), box=box, to_positive=to_pos,
                  dependent={r: r_max * u for r, u in zip(_R[:n], _U)}, positive_parameters=(r_max,),
                  closed=tuple(_U[:n]))


def _e_bound_domain(n, with_x=False):
    """The premise 0 <= e_t <= G^2 in full: e_t = G^2 w_t, w_t in [0, 1] (endpoints too), G^2 in [1/4, 4]."""
    box = {w: (sp.Integer(0), sp.Integer(1)) for w in _W[:n]}
    box[G2] = _PARAMETER_RANGE
    to_pos = {w: 1 / (1 + c) for w, c in zip(_W[:n], _C)}
    if with_x:
        box[x] = (sp.Integer(0), sp.Integer(1))
        to_pos[x] = 1 / (1 + sp.Symbol("a", positive=True))
    return Domain(("0 < x < 1, " if with_x else "") + "0 <= e_t <= G^2", box=box, to_positive=to_pos,
                  dependent={e: G2 * w for e, w in zip(_E[:n], _W)}, positive_parameters=(G2,),
                  closed=tuple(_W[:n]))


_RMAX_NOTE = ("Instance with {n} rewards; |r_t| <= r_max sampled in full as r_t = r_max u_t, u_t in [-1, 1], r_max "
              "in [1/4, 4] (u_t = (c_t - 1)/(c_t + 1), c_t > 0, for the positivity argument).")


# ----------------------------------------------------------------------------------------
# eq. (32)
# ----------------------------------------------------------------------------------------
@registry.check("theorem8.eq32", f"eq. (32), proof of {_G1}")
def eq32():
    q = sp.Symbol("q", positive=True)
    u = sp.symbols("u0:2", real=True)
    w = sp.symbols("w0:2", real=True)
    values = [(u, q), (w, 1 - q)]
    G = [q * u[j] + (1 - q) * w[j] for j in range(2)]
    second = q * (u[0] ** 2 + u[1] ** 2) + (1 - q) * (w[0] ** 2 + w[1] ** 2)
    verdicts = []
    for mm in (2, 3):
        lhs = 0
        for combo in itertools.product(values, repeat=mm):
            prob = sp.Mul(*[c[1] for c in combo])
            mean = [sum(c[0][j] for c in combo) / mm for j in range(2)]
            lhs += prob * (mean[0] ** 2 + mean[1] ** 2)
        rhs = (1 - sp.Rational(1, mm)) * (G[0] ** 2 + G[1] ** 2) + second / mm
        dom = Domain("0 < q < 1", box={q: (0, 1), **{s: (-1, 1) for s in (*u, *w)}})
        verdicts.append(prove_equal(lhs, rhs, dom))
    v = all_hold(*verdicts)
    mm = sp.Symbol("m", positive=True)
    st = eq_str(sp.Function("E")(sp.Symbol("||G_hat||**2")),
                (1 - 1 / mm) * sp.Symbol("||G||**2") + sp.Function("E")(sp.Symbol("||g||**2")) / mm, paper=False)
    return outcome(st, Verdict(v.holds, "exact enumeration of m i.i.d. draws of a two-point distribution "
                                        f"in R^2 (symbolic values and probability), m = 2, 3; {verdicts[0].method}",
                               v.detail), instances=2)


# ----------------------------------------------------------------------------------------
# Lemma 6 (eq. 56)
# ----------------------------------------------------------------------------------------
def _lemma6_terms():
    """E||sum_t score_t||^2, E sum_t ||score_t||^2 and E sum_t (log pi_t)^2 on a 2-state MDP."""
    q = sp.symbols("q0:2", positive=True)   # pi(0 | s) for s = 0, 1
    pi = {(s, 0): q[s] for s in range(2)}
    pi.update({(s, 1): 1 - q[s] for s in range(2)})

    def score(s, a):  # grad of log softmax wrt theta_(s', b), flattened (s', b)
        return [(1 if s2 == s else 0) * ((1 if b == a else 0) - pi[(s, b)]) for s2 in range(2) for b in range(2)]

    horizon = 3
    lhs = rhs = printed = 0
    for actions in itertools.product(range(2), repeat=horizon):
        states = [0] + list(actions[:-1])  # s_0 = 0, s_(t+1) = a_t
        prob = sp.Mul(*[pi[(s, a)] for s, a in zip(states, actions)])
        total = [sum(score(s, a)[i] for s, a in zip(states, actions)) for i in range(4)]
        lhs += prob * sum(c**2 for c in total)
        rhs += prob * sum(sum(c**2 for c in score(s, a)) for s, a in zip(states, actions))
        printed += prob * sum(sp.log(pi[(s, a)]) ** 2 for s, a in zip(states, actions))
    dom = Domain("0 < pi(0|s) < 1", box={q[0]: (0, 1), q[1]: (0, 1)})
    return lhs, rhs, printed, dom


@registry.check("lemma6.eq56", "Lemma 6, eq. (56), Appendix I (used in (33) and (39))")
def lemma6():
    lhs, rhs, printed, dom = _lemma6_terms()
    st = ("Eq(E(Norm(Sum(grad(log(pi(a_h|s_h))), (h, 0, t)))**2), "
          "Sum(E(Norm(log(pi(a_h|s_h)))**2), (h, 0, t)))")
    return outcome_with_correction(
        st, prove_equal(lhs, printed, dom), prove_equal(lhs, rhs, dom),
        correction="the right side of (56) must read sum_h E||grad log pi(a_h|s_h)||^2 (the gradient is "
                   "missing), as used in (33) and (39)",
        consequence="With the gradient the identity holds (the cross terms E<score_h, score_l> vanish since "
                    "E_a[grad log pi(a|s)] = 0); the proofs use this corrected form, so their results stand.",
        note="Decided exactly on a 2-state, 2-action MDP with s_(t+1) = a_t, s_0 = 0, softmax policy, "
             "3 steps (symbolic pi(0|s)); the general case is the martingale argument of [58, Lemma B.6].")


# ----------------------------------------------------------------------------------------
# Part I: (33)
# ----------------------------------------------------------------------------------------
@registry.check("theorem8.part1.cauchy_schwarz", f"eq. (33), fourth line (Cauchy-Schwarz), Part I of {_G1}")
def part1_cauchy_schwarz():
    st = le_str(sp.Symbol("||Sum(r_t*v_t, (t, 0, k))||**2"),
                sp.Sum(sp.Symbol("r_t") ** 2, (t, 0, k)) * sp.Sum(sp.Symbol("||v_t||**2"), (t, 0, k)), paper=False)
    return outcome(st, _cauchy_schwarz_verdict([1] * _N_TERMS), instances=1)


@registry.check("theorem8.part1.r_max", f"eq. (33), fifth line (|r| <= r_max), Part I of {_G1}")
def part1_r_max():
    n = 4
    lhs = sum(r**2 for r in _R[:n])
    st = le_str(sp.Sum(sp.Symbol("r_t") ** 2, (t, 0, k)), (k + 1) * r_max**2, paper=False)
    return outcome(st, prove_inequality(lhs, n * r_max**2, _r_bound_domain(n)), note=_RMAX_NOTE.format(n=n), instances=1)


@registry.check("theorem8.part1.assumption5", f"eq. (33), seventh line (eq. 18 / Lemma 5), Part I of {_G1}")
def part1_assumption5():
    n = 3
    e_terms = sum(sum(_E[tp] for tp in range(tt + 1)) for tt in range(n))
    dom = _e_bound_domain(n)
    st = le_str(sp.Sum(sp.Sum(sp.Symbol("e_tp"), (sp.Symbol("tp"), 0, t)), (t, 0, k)),
                G2 * sp.Sum(t + 1, (t, 0, k)), paper=False)
    return outcome(st, prove_inequality(e_terms, G2 * sum(tt + 1 for tt in range(n)), dom),
                   note=f"Instance k = {n - 1}; e_t = E||grad log pi(a_t|s_t)||^2 <= G^2 sampled in full as "
                        "e_t = G^2 w_t, w_t in [0, 1], G^2 in [1/4, 4] (w_t = 1/(1 + c_t) for the positivity "
                        "argument).", instances=1)


@registry.check("theorem8.part1.inner_sum", f"eq. (33), eighth line: sum_(t=0)^k (t+1) = (k+1)(k+2)/2, Part I of {_G1}")
def part1_inner_sum():
    dom = Domain("k = 0, 1, ...", integers={k: (0, 8)})
    return outcome(eq_str(sp.Sum(t + 1, (t, 0, k)), (k + 1) * (k + 2) / 2, paper=False),
                   prove_series(t + 1, t, (k + 1) * (k + 2) / 2, dom, upper=k))


@registry.check("theorem8.part1.final", f"eq. (33), last line via (60), Part I of {_G1}")
def part1_final():
    series = _series((1 - g) * g**k * (k + 1) ** 2 * (k + 2) / 2)
    v_val = prove_equal(series, 3 / (1 - g) ** 3 - 2 / (1 - g) ** 2, GAMMA)
    v_le = prove_inequality(series, 3 / (1 - g) ** 3, GAMMA)
    st = le_str((1 - g) * sp.Sum(g**k * (k + 1) ** 2 * (k + 2), (k, 0, oo)) / 2, 3 / (1 - g) ** 3, paper=False)
    return outcome(st, all_hold(v_val, v_le),
                   note="The series equals 3/(1-gamma)^3 - 2/(1-gamma)^2 = (1+2 gamma)/(1-gamma)^3 exactly.")


# ----------------------------------------------------------------------------------------
# Part II: (37), (38)
# ----------------------------------------------------------------------------------------
@registry.check("theorem8.part2.eq35", f"eq. (35), second line (and eq. (41)), Part II of {_G1}")
def part2_eq35():
    c, q = sp.symbols("c q", real=True)
    v = sp.symbols("w0:3", real=True)
    lhs = sum((c * q * vi) ** 2 for vi in v)
    rhs = c**2 * q**2 * sum(vi**2 for vi in v)
    dom = Domain("c, Q, score entries real", box={s: (-1, 1) for s in (c, q, *v)})
    st = eq_str(sp.Symbol("||Q_hat*grad log pi/(1 - gamma)||**2"),
                sp.Symbol("Q_hat**2*||grad log pi||**2") / (1 - g) ** 2, paper=False)
    return outcome(st, prove_equal(lhs, rhs, dom),
                   note="||c v||^2 = c^2 ||v||^2 (instance v in R^3, c = Q_hat/(1-gamma)). The remaining lines "
                        "of (35), (41) condition on (s_(H1-1), a_(H1-1)) (tower property) and (36), (42) restart "
                        "the chain (Markov property): probabilistic steps without algebraic content.", instances=1)


@registry.check("theorem8.part2.r_max", f"eq. (37), fourth line (|r| <= r_max), Part II of {_G1}")
def part2_r_max():
    n = 3
    lhs = sum(_R[:n]) ** 2
    st = le_str(sp.Sum(sp.Symbol("r_t"), (t, 0, k)) ** 2, (k + 1) ** 2 * r_max**2, paper=False)
    return outcome(st, prove_inequality(lhs, n**2 * r_max**2, _r_bound_domain(n)), note=_RMAX_NOTE.format(n=n), instances=1)


@registry.check("theorem8.part2.final", f"eq. (37), last line via (59), Part II of {_G1}")
def part2_final():
    series = _series((1 - g) * g**k * (k + 1) ** 2)
    v_val = prove_equal(series, (1 + g) / (1 - g) ** 2, GAMMA)
    v_le = prove_inequality(series, 2 / (1 - g) ** 2, GAMMA)
    st = le_str((1 - g) * sp.Sum(g**k * (k + 1) ** 2, (k, 0, oo)), 2 / (1 - g) ** 2, paper=False)
    return outcome(st, all_hold(v_val, v_le), note="The series equals (1+gamma)/(1-gamma)^2 exactly.")


@registry.check("theorem8.part2.eq38", f"eq. (38), Part II of {_G1}")
def part2_eq38():
    lhs = G2 / (1 - g) ** 2 * (2 * r_max**2 / (1 - g) ** 2)
    rhs = 2 * G2 * r_max**2 / (1 - g) ** 4
    st = eq_str(sp.Mul(G2 / (1 - g) ** 2, 2 * r_max**2 / (1 - g) ** 2, evaluate=False), rhs, paper=False)
    return outcome(st, prove_equal(lhs, rhs, _GAMMA_GR))


# ----------------------------------------------------------------------------------------
# Part III: (39), (*), the bound display
# ----------------------------------------------------------------------------------------
_PART3 = f"Part III of {_G1}"


@registry.check("theorem8.part3.eq39.line4", f"eq. (39), fourth line (splitting gamma^(alpha t)), {_PART3}")
def part3_line4():
    rr, vv = sp.symbols("r v", positive=True)
    dom = Domain("0 < x < 1, t = 0, 1, ...", box={x: (0, 1), rr: (0, 2), vv: (0, 2)}, integers={t: (0, 6)})
    lhs = x**t * rr * vv
    printed = x**t * rr * x ** (t / 2) * vv
    corrected = x ** (t / 2) * rr * x ** (t / 2) * vv
    st = eq_str(x**t * sp.Symbol("r_t") * sp.Symbol("v_t"),
                sp.Mul(x**t, sp.Symbol("r_t"), x ** (t / 2), sp.Symbol("v_t"), evaluate=False))
    return outcome_with_correction(
        st, prove_equal(lhs, printed, dom), prove_equal(lhs, corrected, dom),
        correction="gamma^(alpha t) r_t v_t = (gamma^(alpha t/2) r_t)(gamma^(alpha t/2) v_t); the printed "
                   "line carries gamma^(alpha t) r_t gamma^(alpha t/2) v_t = gamma^(3 alpha t/2) r_t v_t",
        consequence="The next line (Cauchy-Schwarz with weights gamma^(alpha t)) uses the corrected split, so "
                    "the result stands.")


@registry.check("theorem8.part3.eq39.cauchy_schwarz", f"eq. (39), first inequality (Cauchy-Schwarz), {_PART3}")
def part3_cauchy_schwarz():
    st = le_str(sp.Symbol("||Sum(gamma**(alpha*t)*r_t*v_t, (t, 0, k))||**2"),
                sp.Sum(g ** (alpha * t) * sp.Symbol("r_t") ** 2, (t, 0, k))
                * sp.Sum(g ** (alpha * t) * sp.Symbol("||v_t||**2"), (t, 0, k)), paper=False)
    return outcome(st, _cauchy_schwarz_verdict([x**i for i in range(_N_TERMS)]),
                   note="Weights w_t = gamma^(alpha t) = x^t > 0.", instances=1)


@registry.check("theorem8.part3.eq39.r_max", f"eq. (39), second inequality (|r| <= r_max), {_PART3}")
def part3_r_max():
    n = 4
    lhs = sum(x**i * _R[i] ** 2 for i in range(n))
    rhs = r_max**2 * sum(x**i for i in range(n))
    st = le_str(sp.Sum(x**t * sp.Symbol("r_t") ** 2, (t, 0, k)), r_max**2 * sp.Sum(x**t, (t, 0, k)))
    return outcome(st, prove_inequality(lhs, rhs, _r_bound_domain(n, with_x=True)), note=_RMAX_NOTE.format(n=n), instances=1)


@registry.check("theorem8.part3.eq39.geometric", f"eq. (39), seventh line: sum_(t=0)^k gamma^(alpha t), {_PART3}")
def part3_geometric():
    return outcome(eq_str(sp.Sum(x**t, (t, 0, k)), (1 - x ** (k + 1)) / (1 - x)),
                   prove_series(x**t, t, (1 - x ** (k + 1)) / (1 - x), _XPK, upper=k))


def _line67_by_enumeration():
    """Lines 6 and 7 of (39) on the 2-state MDP of :func:`_lemma6_terms`, by exact enumeration.

    Returns ``(line6, printed7, corrected7, domain)``: sum_t x^t E||sum_(t'<=t) score_t'||^2 (line 6),
    sum_t x^t E||score_t||^2 (line 7 as printed, t' read as t) and sum_t x^t sum_(t'<=t)
    E||score_t'||^2 (line 7 with the inner sum), for t = 0, 1, 2.
    """
    q = sp.symbols("q0:2", positive=True)
    pi = {(s_, 0): q[s_] for s_ in range(2)}
    pi.update({(s_, 1): 1 - q[s_] for s_ in range(2)})

    def score(s_, a):
        return [(1 if s2 == s_ else 0) * ((1 if b == a else 0) - pi[(s_, b)]) for s2 in range(2) for b in range(2)]

    horizon = 3
    line6 = printed = corrected = 0
    for actions in itertools.product(range(2), repeat=horizon):
        states = [0] + list(actions[:-1])  # s_0 = 0, s_(t+1) = a_t
        prob = sp.Mul(*[pi[(s_, a)] for s_, a in zip(states, actions)])
        sq = [sum(c**2 for c in score(s_, a)) for s_, a in zip(states, actions)]
        for tt in range(horizon):
            partial = [sum(score(s_, a)[i] for s_, a in zip(states[:tt + 1], actions[:tt + 1])) for i in range(4)]
            line6 += prob * x**tt * sum(c**2 for c in partial)
            printed += prob * x**tt * sq[tt]
            corrected += prob * x**tt * sum(sq[: tt + 1])
    dom = Domain("0 < pi(0|s) < 1, 0 < x < 1", box={q[0]: (0, 1), q[1]: (0, 1), x: (0, 1)})
    return line6, printed, corrected, dom


@registry.check("theorem8.part3.eq39.line7", f"eq. (39), seventh line (Lemma 6 applied), {_PART3}")
def part3_line7():
    line6, printed, corrected, dom = _line67_by_enumeration()
    st = le_str(sp.Sum(x**t * sp.Symbol("E||Sum(grad log pi(a_tp|s_tp), (tp, 0, t))||**2"), (t, 0, k)),
                sp.Sum(x**t * sp.Symbol("E||grad log pi(a_tp|s_tp)||**2"), (t, 0, k)))
    return outcome_with_correction(
        st, prove_inequality(line6, printed, dom), prove_equal(line6, corrected, dom),
        correction="the inner sum over t' is missing: sum_t gamma^(alpha t) sum_(t'=0)^t "
                   "E||grad log pi(a_t'|s_t')||^2 (Lemma 6); as printed the t' index is unbound and, read "
                   "as t, the line drops t non-negative terms from each inner sum",
        consequence="The next line, G^2 sum_t gamma^(alpha t)(t+1), is the bound of the corrected line "
                    "(checked in theorem8.part3.eq39.line8), so the result stands.",
        note="Both readings decided against line 6 computed independently: exact enumeration of the "
             "trajectories of a 2-state, 2-action MDP with s_(t+1) = a_t, s_0 = 0, softmax policy (symbolic "
             "pi(0|s)), t = 0, 1, 2, symbolic x = gamma^alpha.")


@registry.check("theorem8.part3.eq39.line8", f"eq. (39), eighth line (eq. 18 / Lemma 5), {_PART3}")
def part3_line8():
    n = 3
    dom = _e_bound_domain(n, with_x=True)
    lhs = sum(x**tt * sum(_E[tp] for tp in range(tt + 1)) for tt in range(n))
    rhs = G2 * sum(x**tt * (tt + 1) for tt in range(n))
    st = le_str(sp.Sum(x**t * sp.Sum(sp.Symbol("e_tp"), (sp.Symbol("tp"), 0, t)), (t, 0, k)),
                G2 * sp.Sum(x**t * (t + 1), (t, 0, k)))
    return outcome(st, prove_inequality(lhs, rhs, dom), note=f"Instance k = {n - 1}; e_t <= G^2.", instances=1)


@registry.check("theorem8.part3.eq39.eq57", f"eq. (39), last line: sum_t gamma^(alpha t)(t+1) by (57), {_PART3}")
def part3_eq57():
    closed = (1 - x ** (k + 1)) / (1 - x) ** 2 - (k + 1) * x ** (k + 1) / (1 - x)
    return outcome(eq_str(sp.Sum(x**t * (t + 1), (t, 0, k)), closed),
                   prove_series((t + 1) * x**t, t, closed, _XPK, upper=k))


@registry.check("theorem8.part3.eq39.line9", f"eq. (39), last line (the (1 - gamma^(alpha(k+1))) product), {_PART3}")
def part3_line9():
    line8_k = (1 - x ** (k + 1)) / (1 - x) * _s57_k()
    printed_k = (1 - x ** (k + 1)) * _A_K
    corrected_k = (1 - x ** (k + 1)) / (1 - x) ** 2 * _A_K
    line8 = (1 - p) * _series(p**k * line8_k)
    printed = (1 - p) * _series(p**k * printed_k)
    v_printed = prove_inequality(line8, printed, XP)
    v_ratio = prove_equal(printed / line8, (1 - x) ** 2, XP)
    v_corrected = prove_equal(line8_k, corrected_k, _XPK)
    st = le_str((1 - p) * sp.Sum(p**k * (1 - x ** (k + 1)) / (1 - x) * sp.Sum(x**t * (t + 1), (t, 0, k)), (k, 0, oo)),
                (1 - p) * sp.Sum(p**k * printed_k, (k, 0, oo)))
    # the correction states the ratio too: it is verified only if the ratio check holds
    return outcome_with_correction(
        st, v_printed, all_hold(v_corrected, v_ratio),
        correction="(1 - gamma^(alpha(k+1)))/(1 - gamma^alpha) * sum_(t=0)^k gamma^(alpha t)(t+1) = "
                   "(1 - gamma^(alpha(k+1)))/(1 - gamma^alpha)^2 * ((1 - gamma^(alpha(k+1)))/(1 - gamma^alpha) "
                   "- (k+1) gamma^(alpha(k+1))) by (57); the printed last line drops the factor "
                   f"1/(1 - gamma^alpha)^2 and is smaller than the line before by (1-gamma^alpha)^2 "
                   f"(ratio check: {v_ratio.method}: {'exact' if v_ratio.holds else 'FAILED'})",
        consequence="The next display ('So, (39) is upper bounded by') equals (1-gamma^(1-alpha))/(1-gamma^alpha)^2 "
                    "times (*) exactly, i.e. it re-instates the missing factor, so f1 and the result stand.")


@registry.check("theorem8.part3.star.line1", f"(*) first line: (1 - gamma^(alpha(k+1))) gamma^((1-alpha)k), {_PART3}")
def part3_star_line1():
    lhs = (1 - x ** (k + 1)) * p**k
    rhs = p**k - (x * p) ** k * x
    return outcome(eq_str(lhs, rhs), prove_equal(lhs, rhs, _XPK))


@registry.check("theorem8.part3.star.line2.exponent", f"(*) second line: exponent k + alpha(k+2), {_PART3}")
def part3_star_exponent():
    dom = Domain("0 < alpha, gamma < 1, k = 0, 1, ...", box={alpha: (0, 1), g: (0, 1)}, integers={k: (0, 8)})
    lhs = g ** (k + alpha) * (g**alpha) ** (k + 1)
    rhs = g ** (k + alpha * (k + 2))
    return outcome(eq_str(sp.Mul(g ** (k + alpha), (g**alpha) ** (k + 1), evaluate=False), rhs, paper=False),
                   prove_equal(lhs, rhs, dom),
                   note="gamma^(k+alpha) * gamma^(alpha(k+1)) = gamma^(k+alpha(k+2)): the exponent is right.")


@registry.check("theorem8.part3.star.line2", f"(*) second line, term by term, {_PART3}")
def part3_star_line2():
    summand = _star_summand()
    printed = sum(c * b for c, b in zip(_STAR_LINE2_PRINTED, _STAR_LINE2_BASIS))
    corrected = sum(c * b for c, b in zip(_STAR_LINE2_CORRECT, _STAR_LINE2_BASIS))
    v_printed = prove_equal(summand, printed, _XPK)
    v_corrected = prove_equal(summand, corrected, _XPK)
    # term by term: the printed line differs from the expansion by exactly one copy of term 2
    v_term2 = prove_equal(summand - printed, -_STAR_LINE2_BASIS[1], _XPK)
    terms = ["gamma^((1-alpha)k)/(1-gamma^alpha)", "gamma^(k+alpha)/(1-gamma^alpha)",
             "gamma^(k+alpha(k+2))/(1-gamma^alpha)", "(k+1) gamma^(k+alpha)", "(k+1) gamma^(k+alpha(k+2))"]
    table = "; ".join(f"{n}: printed {cp:+d}, correct {cc:+d}"
                      for n, cp, cc in zip(terms, _STAR_LINE2_PRINTED, _STAR_LINE2_CORRECT))
    st = eq_str(summand, printed)
    # the correction states the term-by-term difference too: verified only if that identity holds
    return outcome_with_correction(
        st, v_printed, all_hold(v_corrected, v_term2),
        correction=f"coefficients ({table}); the expansion minus the printed line is exactly "
                   f"-gamma^(k+alpha)/(1-gamma^alpha) ({v_term2.method}). The -gamma^(k+alpha)/(1-gamma^alpha) "
                   "term arises twice: from gamma^((1-alpha)k) * (-gamma^(alpha(k+1)))/(1-gamma^alpha) and from "
                   "-gamma^(k+alpha) * 1/(1-gamma^alpha)",
        consequence="The third line of (*) already carries the correct -2 gamma^alpha/((1-gamma^alpha)(1-gamma)), "
                    "so (*) and the result stand.")


@registry.check("theorem8.part3.star.line3", f"(*) third line, via (58) with gamma and gamma^(1+alpha), {_PART3}")
def part3_star_line3():
    corrected = [c * b for c, b in zip(_STAR_LINE2_CORRECT, _STAR_LINE2_BASIS)]
    termwise = [prove_equal(_series(term), target, XP) for term, target in zip(corrected, STAR_LINE3)]
    total = prove_equal(_series(_star_summand()), sum(STAR_LINE3), XP)
    v = all_hold(*termwise, total)
    st = eq_str(sp.Sum(_star_summand(), (k, 0, oo)), sum(STAR_LINE3))
    return outcome(st, Verdict(v.holds, "each of the five series of the (corrected) second line and the whole "
                                        f"(*) summed in closed form; {total.method}", v.detail))


@registry.check("theorem8.part3.upper_bound_display",
                f"display 'So, (39) is upper bounded by' (first expression), {_PART3}")
def part3_upper_bound():
    corrected_39 = [(1 - p) / (1 - x) ** 2 * s for s in STAR_LINE3]
    termwise = [prove_equal(a, b, XP) for a, b in zip(UPPER_BOUND_DISPLAY, corrected_39)]
    v = all_hold(*termwise)
    star = sum(STAR_LINE3)
    printed_39 = (1 - p) * star
    v_ratio = prove_equal(sum(UPPER_BOUND_DISPLAY) / printed_39, 1 / (1 - x) ** 2, XP)
    st = eq_str(sum(UPPER_BOUND_DISPLAY), (1 - p) / (1 - x) ** 2 * sp.Symbol("STAR"))
    v = all_hold(v, v_ratio)  # the ratio is the same statement divided by (1 - p) * (*): a second route
    return outcome(st, Verdict(v.holds, f"term by term: display term i == (1-gamma^(1-alpha))/(1-gamma^alpha)^2 "
                                        f"* term i of (*) line 3; {termwise[0].method}", v.detail),
                   if_verified="It is an equality in disguise, not a further relaxation: with "
                               "gamma^alpha (1 - gamma^(1-alpha)) = gamma^alpha - gamma and "
                               "gamma^(2 alpha)(1 - gamma^(1-alpha)) = gamma^(2 alpha) - gamma^(1+alpha), the factor "
                               "(1-gamma^(1-alpha)) and 1/(1-gamma^alpha)^2 are absorbed exactly as printed. "
                               "It equals the corrected last line of (39); against the printed last line "
                               f"(1-gamma^(1-alpha)) * (*) it is larger by exactly 1/(1-gamma^alpha)^2 "
                               f"(ratio check: {v_ratio.method}: {'exact' if v_ratio.holds else 'FAILED'}).")


@registry.check("theorem8.part3.f1_form", f"display after (39): the bound equals f1(gamma^alpha), eq. (30), {_PART3}")
def part3_f1_form():
    lhs = sum(UPPER_BOUND_DISPLAY)
    rhs = f1_printed(x, x * p)
    return outcome(eq_str(lhs, rhs), prove_equal(lhs, rhs, XP))


@registry.check("theorem8.part3.final_value", f"Part III end to end: corrected (39) = f1(gamma^alpha), {_PART3}")
def part3_final_value():
    series = (1 - p) * _series(p**k * (1 - x ** (k + 1)) / (1 - x) * _s57_k())
    st = eq_str((1 - p) * sp.Sum(p**k * (1 - x ** (k + 1)) / (1 - x) * sp.Sum(x**t * (t + 1), (t, 0, k)), (k, 0, oo)),
                f1_closed(x, x * p))
    return outcome(st, prove_equal(series, f1_closed(x, x * p), XP),
                   note="The series of the eighth line of (39), summed directly, equals f1(gamma^alpha): the "
                        "bound G^2 r_max^2 f1(gamma^alpha) of Part III holds.")


# ----------------------------------------------------------------------------------------
# Part IV: (43), (44)
# ----------------------------------------------------------------------------------------
_PART4 = f"Part IV of {_G1}"


@registry.check("theorem8.part4.eq43.r_max", f"eq. (43), inequality (|r| <= r_max), {_PART4}")
def part4_r_max():
    n = 3
    lhs = sum(x**i * _R[i] for i in range(n)) ** 2
    rhs = r_max**2 * sum(x**i for i in range(n)) ** 2
    st = le_str(sp.Sum(x**t * sp.Symbol("r_t"), (t, 0, k)) ** 2, r_max**2 * sp.Sum(x**t, (t, 0, k)) ** 2)
    return outcome(st, prove_inequality(lhs, rhs, _r_bound_domain(n, with_x=True)), note=_RMAX_NOTE.format(n=n), instances=1)


@registry.check("theorem8.part4.eq43.line5", f"eq. (43), fifth line: (sum gamma^(alpha t))^2, {_PART4}")
def part4_line5():
    closed = (1 - x ** (k + 1)) ** 2 / (1 - x) ** 2
    v = prove_series(x**t, t, (1 - x ** (k + 1)) / (1 - x), _XPK, upper=k)
    return outcome(eq_str(sp.Sum(x**t, (t, 0, k)) ** 2, closed), v)


@registry.check("theorem8.part4.eq43.line6", f"eq. (43), sixth line: expanding the square, {_PART4}")
def part4_line6():
    lhs = (1 - x ** (k + 1)) ** 2
    rhs = 1 - 2 * x ** (k + 1) + x ** (2 * (k + 1))
    return outcome(eq_str(lhs, rhs), prove_equal(lhs, rhs, _XPK))


@registry.check("theorem8.part4.eq43.line7", f"eq. (43), seventh line: exponents k+alpha and (1+alpha)k+2alpha, {_PART4}")
def part4_line7():
    dom = Domain("0 < alpha, gamma < 1, k = 0, 1, ...", box={alpha: (0, 1), g: (0, 1)}, integers={k: (0, 8)})
    v1 = prove_equal(g ** ((1 - alpha) * k) * g ** (alpha * (k + 1)), g ** (k + alpha), dom)
    v2 = prove_equal(g ** ((1 - alpha) * k) * g ** (2 * alpha * (k + 1)), g ** ((1 + alpha) * k + 2 * alpha), dom)
    lhs = g ** ((1 - alpha) * k) * (1 - 2 * g ** (alpha * (k + 1)) + g ** (2 * alpha * (k + 1)))
    rhs = g ** ((1 - alpha) * k) - 2 * g ** (k + alpha) + g ** ((1 + alpha) * k + 2 * alpha)
    return outcome(eq_str(lhs, rhs, paper=False), all_hold(v1, v2))


@registry.check("theorem8.part4.eq43.line8", f"eq. (43), eighth line: the three geometric series, {_PART4}")
def part4_line8():
    summand = p**k - 2 * (x * p) ** k * x + (x**2 * p) ** k * x**2
    closed = 1 / (1 - p) - 2 * x / (1 - x * p) + x**2 / (1 - x**2 * p)
    return outcome(eq_str(sp.Sum(summand, (k, 0, oo)), closed),
                   prove_series(summand, k, closed, XP, engine="generating"))


@registry.check("theorem8.part4.eq43.line9", f"eq. (43), last line: equals f2(gamma^alpha), eq. (31), {_PART4}")
def part4_line9():
    lhs = (1 - p) / (1 - x) ** 2 * (1 / (1 - p) - 2 * x / (1 - x * p) + x**2 / (1 - x**2 * p))
    rhs = f2_printed(x, x * p)
    return outcome(eq_str(lhs, rhs), prove_equal(lhs, rhs, XP))


@registry.check("theorem8.part4.final_value", f"Part IV end to end: (43) series = f2(gamma^alpha), {_PART4}")
def part4_final_value():
    series = (1 - p) * _series(p**k * ((1 - x ** (k + 1)) / (1 - x)) ** 2)
    st = eq_str((1 - p) * sp.Sum(p**k * sp.Sum(x**t, (t, 0, k)) ** 2, (k, 0, oo)), f2_closed(x, x * p))
    return outcome(st, prove_equal(series, f2_closed(x, x * p), XP))


@registry.check("theorem8.part4.eq44", f"eq. (44), {_PART4}")
def part4_eq44():
    # (41): E||g||^2 = E[A B]/(1-gamma)^2 with A = ||grad log pi(a|s)||^2 >= 0 and B = E[Q_hat^2 | s, a];
    # (18): E[A] <= G^2; (43): B <= r_max^2 f2(gamma^alpha) =: R for every (s, a). Instance: (s, a) takes two
    # values with probabilities w, 1 - w; A = G^2 t s/w, G^2 t (1-s)/(1-w) (so E[A] = G^2 t <= G^2) and
    # B = R u_1, R u_2 with 0 < t, s, u_i <= 1.
    R = sp.Symbol("R", positive=True)
    w, sh, tt, u1, u2 = sp.symbols("w s_A t_A u1 u2", positive=True)
    cs = sp.symbols("c_w c_s c_t c_1 c_2", positive=True)
    a1, a2 = G2 * tt * sh / w, G2 * tt * (1 - sh) / (1 - w)
    lhs = (w * a1 * R * u1 + (1 - w) * a2 * R * u2) / (1 - g) ** 2
    printed = G2 * R / (1 - g) ** 2
    dom = Domain("0 < w, s, t, u_i < 1, 0 < gamma < 1, G^2, R > 0",
                 box={w: (0, 1), sh: (0, 1), tt: (0, 1), u1: (0, 1), u2: (0, 1), g: (0, 1),
                      G2: (sp.Rational(1, 2), 3), R: (sp.Rational(1, 2), 3)},
                 to_positive={w: 1 / (1 + cs[0]), sh: 1 / (1 + cs[1]), tt: 1 / (1 + cs[2]), u1: 1 / (1 + cs[3]),
                              u2: 1 / (1 + cs[4]), g: 1 / (1 + sp.Symbol("a", positive=True))},
                 positive_parameters=(G2, R))
    st = le_str(sp.Symbol("E||g||**2"), G2 * r_max**2 * sp.Function("f2")(g**alpha) / (1 - g) ** 2, paper=False)
    return outcome(st, prove_inequality(lhs, printed, dom), instances=1,
                   note="R = r_max^2 f2(gamma^alpha) (43). Decided on an instance where (s_(H1-1), a_(H1-1)) takes "
                        "two values: E[A B] <= (sup B) E[A] needs B bounded pointwise, as (43) gives; (18) bounds "
                        "only the mean of A.")


# ----------------------------------------------------------------------------------------
# Part V: RPG
# ----------------------------------------------------------------------------------------
_PART5 = f"Part V of {_G1}"
_PART5_LINES = (
    ((1 - y**2) - 2 * (y - y**2)) / ((1 - y**2) * (1 - y) ** 2) + y * (y - y**2) / ((1 - y) ** 2 * (1 - y**3)),
    ((1 - y**2) - (y - y**2)) / ((1 - y**2) * (1 - y) ** 2)
    - ((y - y**2) / ((1 - y**2) * (1 - y) ** 2) - y * (y - y**2) / ((1 - y) ** 2 * (1 - y**3))),
    1 / ((1 - y**2) * (1 - y)) - (y / ((1 - y**2) * (1 - y)) - y**2 / ((1 - y) * (1 - y**3))),
    1 / (1 - y**2) * (1 / (1 - y) - y / (1 - y**3)),
    (1 + y**2) / ((1 - y**2) * (1 - y**3)),
)


@registry.check("theorem8.part5.line1", f"Part V, first line: (31) at x = sqrt(gamma), {_PART5}")
def part5_line1():
    lhs = f2_printed(y, y**2)
    return outcome(eq_str(lhs, _PART5_LINES[0]), prove_equal(lhs, _PART5_LINES[0], Y))


def _part5_step(i):
    def check():
        a, b = _PART5_LINES[i - 1], _PART5_LINES[i]
        return outcome(eq_str(a, b), prove_equal(a, b, Y))
    return check


for _i in range(1, len(_PART5_LINES)):
    registry.add(f"theorem8.part5.line{_i + 1}", f"Part V, line {_i + 1} of the f2(sqrt(gamma)) chain, {_PART5}",
                 _part5_step(_i))


#: Part V's printed nu over G^2 r_max^2, 2/((1-gamma)^3 (1-gamma sqrt(gamma))), in y = sqrt(gamma).
PART5_NU = 2 / ((1 - y**2) ** 3 * (1 - y**3))


@registry.check("theorem8.part5.nu",
                f"Part V: 'in this case we have nu = 2G^2 r_max^2/((1-gamma)^3(1-gamma sqrt(gamma)))', and the RPG row "
                f"of eq. (29) against the alpha-QPGT row at alpha = 1/2, {_PART5}")
def part5_nu():
    exact = G2 * r_max**2 * _PART5_LINES[-1] / (1 - y**2) ** 2
    printed = G2 * r_max**2 * PART5_NU
    dom = Domain(Y.description, box={**Y.box, G2: (sp.Rational(1, 2), 3), r_max: (sp.Rational(1, 2), 3)},
                 to_positive=Y.to_positive, dependent=Y.dependent, positive_parameters=(G2, r_max))
    st = eq_str(G2 * r_max**2 * sp.Function("f2")(sp.sqrt(g)) / (1 - g) ** 2,
                2 * G2 * r_max**2 / ((1 - g) ** 3 * (1 - g * sp.sqrt(g))), paper=False)
    return outcome_loosely(
        st, prove_equal(exact, printed, dom), prove_inequality(exact, printed, dom),
        printed=printed, exact=exact, back={y: sp.sqrt(gamma)},
        slack="G^2 r_max^2 f2(sqrt(gamma))/(1-gamma)^2 = (1+gamma) G^2 r_max^2/((1-gamma)^3(1-gamma sqrt(gamma))); "
              "Part V and the RPG row of (29) replace 1 + gamma by 2, so the table (29) is not single-valued at "
              "alpha = 1/2 (the alpha-QPGT row is the tighter value). The factor tends to 1 as gamma -> 1 and "
              "Theorem 6 for RPG stands with either value")
