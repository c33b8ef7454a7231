r"""Lemmas 1 and 2 (Appendices E.1, E.2, D.1): expected horizons and unbiasedness.

The unbiasedness proofs are chains of expectations whose algebraic content is an identity of
the discount / continuation weights.  With :math:`p = \gamma^{1-\alpha}` (continuation
probability of :math:`H-1\sim\mathrm{Geom}(1-p)`) and :math:`x = \gamma^\alpha` (reward
discount), the key step is

.. math:: (1-p)\sum_{k\ge t} p^k \cdot x^t = p^t x^t = \gamma^t .

Each chain is also checked end to end for an expected reward (or reward-times-score) sequence
:math:`\mathbb{E}[r_t v_t] = \lambda^t` -- one mode of a finite Markov chain; by linearity in the
sequence, the rational identity obtained covers every sequence that is a combination of modes.
"""

from __future__ import annotations

import sympy as sp

from .notation import (GAMMA, LAMBDA_GAMMA, LAMBDA_XP, XP, alpha, b_, eq_str, gamma, k, lam, lt_str,
                       p, t, x)
from .primitives import (Domain, Verdict, all_hold, power_series_sum, prove_equal, prove_inequality, prove_limit,
                         prove_series, sympy_sum)
from .registry import Registry, outcome
from .sites import declare

__all__ = ["registry", "P_DOMAIN"]

registry = Registry()
g = gamma
oo = sp.oo

#: 0 < p = gamma**(1 - alpha) < 1.
P_DOMAIN = Domain("0 < p = gamma**(1 - alpha) < 1", box={p: (sp.Integer(0), sp.Integer(1))},
                  to_positive={p: 1 / (1 + b_)})
_A = sp.symbols("a0:6", real=True)  # a_t = r(s_t, a_t) v_t of one trajectory, t = 0..5
_EXCHANGE_K = 5
_FUBINI = ("The finite-K identity is exact; the infinite exchange also needs absolute convergence, "
           "sum_t gamma^t E|r_t| ||v_t|| <= r_max G sum_t gamma^t sqrt(t+1) < oo (Lemma 6, eq. 18), "
           "which is not checked symbolically.")


def _geometric_mean_weight(q):
    """(1 - q) sum_k q^k (k + 1), the mean of H when H - 1 ~ Geom(1 - q)."""
    return sp.Sum((1 - q) * q**k * (k + 1), (k, 0, oo))


# ----------------------------------------------------------------------------------------
# Lemma 1 (E.1)
# ----------------------------------------------------------------------------------------
@registry.check("lemma1.pmf", "Section 3.1 / Algorithm 1: Pr(H - 1 = k) = (1 - gamma) gamma^k")
def lemma1_pmf():
    return outcome(eq_str(sp.Sum((1 - g) * g**k, (k, 0, oo)), 1),
                   prove_series((1 - g) * g**k, k, 1, GAMMA))


@registry.check("lemma1.expected_horizon", "Lemma 1 and its proof, Appendix E.1")
def lemma1_expected_horizon():
    return outcome(eq_str(_geometric_mean_weight(g), 1 / (1 - g)),
                   prove_series((1 - g) * g**k * (k + 1), k, 1 / (1 - g), GAMMA))


def _exchange_verdict(weight_base, disc_base):
    K = _EXCHANGE_K
    lhs = sum(weight_base**kk * sum(disc_base**tt * _A[tt] for tt in range(kk + 1)) for kk in range(K + 1))
    rhs = sum(disc_base**tt * _A[tt] * sum(weight_base**kk for kk in range(tt, K + 1)) for tt in range(K + 1))
    dom = Domain("0 < gamma < 1, a_t real", box={**XP.box, **{a: (sp.Integer(-1), sp.Integer(1)) for a in _A}},
                 dependent=XP.dependent)
    return prove_equal(lhs, rhs, dom)


@registry.check("lemma1.exchange", "proof of Lemma 1, fifth line (change of the order of summation), Appendix E.1")
def lemma1_exchange():
    K = sp.Symbol("K", integer=True, nonnegative=True)
    a_t = sp.Function("a")(t)
    st = eq_str(sp.Sum(g**k * sp.Sum(a_t, (t, 0, k)), (k, 0, K)), sp.Sum(a_t * sp.Sum(g**k, (k, t, K)), (t, 0, K)))
    v = _exchange_verdict(g, sp.Integer(1))
    return outcome(st, v, note=f"Decided for K = {_EXCHANGE_K} with symbolic a_0..a_{_EXCHANGE_K}. {_FUBINI}",
                   instances=1)


@registry.check("lemma1.tail_weight", "proof of Lemma 1, sixth line: (1 - gamma) sum_(k>=t) gamma^k = gamma^t")
def lemma1_tail_weight():
    dom = Domain(GAMMA.description + ", t = 0, 1, ...", box=GAMMA.box, integers={t: (0, 6)})
    return outcome(eq_str((1 - g) * sp.Sum(g**k, (k, t, oo)), g**t),
                   prove_series((1 - g) * g**k, k, g**t, dom, lower=t, engine="generating"))


@registry.check("lemma1.unbiased", "Lemma 1, E[G^UGPOMDP] = G (eq. 3), proof in Appendix E.1")
def lemma1_unbiased():
    inner = sympy_sum(lam**t, t, 0, k, LAMBDA_GAMMA)
    lhs, _ = power_series_sum((1 - g) * g**k * inner, k)
    rhs = 1 / (1 - g * lam)
    st = eq_str((1 - g) * sp.Sum(g**k * sp.Sum(lam**t, (t, 0, k)), (k, 0, oo)),
                sp.Sum(g**t * lam**t, (t, 0, oo)))
    return outcome(st, prove_equal(lhs, rhs, LAMBDA_GAMMA),
                   note="E[r(s_t,a_t) v_t] = lambda^t (one chain mode); the identity is rational in lambda, "
                        "so it holds for every mode with |gamma lambda| < 1 and, by linearity, every sequence "
                        "that is a combination of modes.")


# A 2-state, 2-action MDP where action a moves to state a (s_(t+1) = a_t), started in state 0, with a
# tabular softmax policy pi(0|s) = q_s and fixed rational rewards: small enough for exact symbolic
# linear algebra, rich enough that every policy parameter matters.
_Q = sp.symbols("q0:2", positive=True)
_R_TABLE = ((sp.Integer(1), sp.Rational(-1, 2)), (sp.Rational(1, 3), sp.Integer(2)))
_PAIRS = tuple((s_, a) for s_ in range(2) for a in range(2))


def _pi(s_, a, q=_Q):
    return q[s_] if a == 0 else 1 - q[s_]


def _state_matrix(q=_Q):
    """P_pi (2 x 2): from s, action a leads to state a."""
    return sp.Matrix(2, 2, lambda s_, s2: _pi(s_, s2, q))


def _q_values(gam, q=_Q):
    """Q(s, a) = r(s, a) + gamma V(a), V = (I - gamma P_pi)^-1 r_pi (Bellman equation, solved)."""
    r_pi = sp.Matrix([sum(_pi(s_, a, q) * _R_TABLE[s_][a] for a in range(2)) for s_ in range(2)])
    V = (sp.eye(2) - gam * _state_matrix(q)).LUsolve(r_pi)
    return {(s_, a): _R_TABLE[s_][a] + gam * V[a] for s_, a in _PAIRS}


def _softmax_score(s_, a, q=_Q):
    """grad_theta log pi(a|s) for logits theta_(s', b), flattened (s', b)."""
    return [(1 if s2 == s_ else 0) * ((1 if b == a else 0) - _pi(s_, b, q)) for s2 in range(2) for b in range(2)]


def _gradient_by_differentiation(gam):
    """dJ/dtheta_(s,b) by sympy differentiation of J(q) = V(0): dq_s/dtheta_(s,0) = q_s(1-q_s) = -dq_s/dtheta_(s,1)."""
    r_pi = sp.Matrix([sum(_pi(s_, a) * _R_TABLE[s_][a] for a in range(2)) for s_ in range(2)])
    J = (sp.eye(2) - gam * _state_matrix()).LUsolve(r_pi)[0]
    grad = []
    for s_ in range(2):
        dJ = sp.diff(J, _Q[s_]) * _Q[s_] * (1 - _Q[s_])
        grad += [dJ, -dJ]
    return grad


_MDP_DOMAIN = Domain("0 < gamma < 1, 0 < pi(0|s) < 1", box={g: (0, 1), _Q[0]: (0, 1), _Q[1]: (0, 1)})


@registry.check("lemma1.qpgt_unbiased", "Appendix D.1, unbiasedness of Q-PGT (Algorithm 4): s_(H1-1) ~ d_rho")
def lemma1_qpgt_unbiased():
    # Algorithm 4 as printed: Pr(H1 - 1 = k) = (1-gamma) gamma^k, gradient Q(s, a) grad log pi(a|s)/(1-gamma)
    # at (s, a) = (s_(H1-1), a_(H1-1)); the law of s_(H1-1) is sum_k Pr(H1-1 = k) rho^T P_pi^k.
    first = declare(1 - g, "Pr(H1 - 1 = 0) = 1 - gamma")
    cont = declare(g, "continuation probability gamma of H1")
    scale = declare(1 / (1 - g), "the factor 1/(1 - gamma) of Algorithm 4")
    law = first * (sp.eye(2) - cont * _state_matrix()).T.LUsolve(sp.Matrix([1, 0]))
    Q = _q_values(g)
    mean = [scale * sum(law[s_] * _pi(s_, a) * Q[(s_, a)] * _softmax_score(s_, a)[i] for s_, a in _PAIRS)
            for i in range(4)]
    grad = _gradient_by_differentiation(g)
    v = all_hold(*[prove_equal(m_, d_, _MDP_DOMAIN) for m_, d_ in zip(mean, grad)])
    return outcome(eq_str(sp.Symbol("E[G_QPGT]"), sp.Symbol("grad J"), paper=False),
                   Verdict(v.holds, "exact expectation of Algorithm 4 (law of s_(H1-1) by a linear solve, Q by the "
                                    "Bellman equation) against dJ/dtheta by sympy differentiation of J; "
                                    f"{v.method.split(';')[0]}", v.detail), instances=1,
                   note="Instance: 2-state, 2-action MDP, s_(t+1) = a_t, s_0 = 0, rewards (1, -1/2; 1/3, 2), "
                        "softmax policy with symbolic pi(0|s) and symbolic gamma. Q is exact here; that the "
                        "Q-hat of Algorithm 4 is unbiased for Q is lemma2.qhat_unbiased at alpha = 0.")


# ----------------------------------------------------------------------------------------
# Lemma 2 (E.2)
# ----------------------------------------------------------------------------------------
@registry.check("lemma2.pmf", "Section 3.2 / Algorithm 5: Pr(H - 1 = k) = (1 - gamma^(1-alpha)) gamma^(k(1-alpha))")
def lemma2_pmf():
    return outcome(eq_str(sp.Sum((1 - p) * p**k, (k, 0, oo)), 1), prove_series((1 - p) * p**k, k, 1, P_DOMAIN))


@registry.check("lemma2.expected_horizon", "Lemma 2 and its proof, Appendix E.2 (via eq. 58 with gamma^(1-alpha))")
def lemma2_expected_horizon():
    return outcome(eq_str(_geometric_mean_weight(p), 1 / (1 - p)),
                   prove_series((1 - p) * p**k * (k + 1), k, 1 / (1 - p), P_DOMAIN))


@registry.check("lemma2.expected_horizon_monotone",
                "Section 3.2 after Lemma 2: E[H] increases from 1/(1-gamma) (alpha = 0) to oo (alpha -> 1)")
def lemma2_expected_horizon_monotone():
    increasing_in_p = prove_inequality(sp.Integer(0), sp.diff(1 / (1 - p), p), P_DOMAIN, strict=True)
    at_zero = prove_equal((1 / (1 - p)).subs(p, g), 1 / (1 - g), GAMMA)
    to_infinity = prove_limit(1 / (1 - p), p, 1, sp.oo, P_DOMAIN, direction="-")
    v = all_hold(increasing_in_p, at_zero, to_infinity)
    method = (f"E[H] = 1/(1-p) with p = gamma^(1-alpha); d/dp: {increasing_in_p.method}; "
              f"dp/dalpha = -p log(gamma) > 0 for 0 < gamma < 1; alpha = 0 gives p = gamma; "
              f"alpha -> 1 gives p -> 1-: {to_infinity.method}")
    st = f"{lt_str(0, sp.Derivative(1 / (1 - g ** (1 - alpha)), alpha))} & {eq_str(sp.Limit(1 / (1 - g ** (1 - alpha)), alpha, 1, '-'), sp.oo)}"
    return outcome(st, Verdict(v.holds, method, v.detail))


@registry.check("lemma2.tail_weight",
                "proof of Lemma 2, sixth line: (1 - gamma^(1-alpha)) sum_(k>=t) gamma^(k(1-alpha)) gamma^(alpha t) = gamma^t")
def lemma2_tail_weight():
    dom = Domain(XP.description + ", t = 0, 1, ...", box=XP.box, integers={t: (0, 6)}, dependent=XP.dependent)
    st = eq_str((1 - p) * sp.Sum(p**k, (k, t, oo)) * x**t, (x * p) ** t)
    return outcome(st, prove_series((1 - p) * p**k * x**t, k, (x * p) ** t, dom, lower=t, engine="generating"))


@registry.check("lemma2.exponent", "proof of Lemma 2, last lines: gamma^(alpha t) gamma^(t(1-alpha)) = gamma^t")
def lemma2_exponent():
    dom = Domain("0 < alpha, gamma < 1, t = 0, 1, ...", box={alpha: (0, 1), g: (0, 1)}, integers={t: (0, 6)})
    lhs = g ** (alpha * t) * g ** (t * (1 - alpha))
    return outcome(eq_str(sp.Mul(g ** (alpha * t), g ** (t * (1 - alpha)), evaluate=False), g**t, paper=False),
                   prove_equal(lhs, g**t, dom))


@registry.check("lemma2.exchange", "proof of Lemma 2, fifth line (change of the order of summation), Appendix E.2")
def lemma2_exchange():
    K = sp.Symbol("K", integer=True, nonnegative=True)
    a_t = sp.Function("a")(t)
    st = eq_str(sp.Sum(p**k * sp.Sum(x**t * a_t, (t, 0, k)), (k, 0, K)),
                sp.Sum(x**t * a_t * sp.Sum(p**k, (k, t, K)), (t, 0, K)))
    return outcome(st, _exchange_verdict(p, x),
                   note=f"Decided for K = {_EXCHANGE_K} with symbolic a_0..a_{_EXCHANGE_K}. {_FUBINI}", instances=1)


def _alpha_chain_verdict():
    inner = sympy_sum((x * lam) ** t, t, 0, k, LAMBDA_XP)
    lhs, _ = power_series_sum((1 - p) * p**k * inner, k)
    rhs, _ = power_series_sum((x * p * lam) ** t, t)
    return prove_equal(lhs, rhs, LAMBDA_XP)


_MODE_NOTE = ("Expected sequence lambda^t (one chain mode); the identity is rational in lambda, hence "
              "holds for every convergent mode and, by linearity, for combinations of modes.")


@registry.check("lemma2.ugpomdp_unbiased", "Lemma 2, E[G^alpha-UGPOMDP] = G (eq. 3), proof in Appendix E.2")
def lemma2_ugpomdp_unbiased():
    st = eq_str((1 - p) * sp.Sum(p**k * sp.Sum(x**t * lam**t, (t, 0, k)), (k, 0, oo)),
                sp.Sum((x * p) ** t * lam**t, (t, 0, oo)))
    return outcome(st, _alpha_chain_verdict(), note="E[r(s_t,a_t) v_t] = lambda^t. " + _MODE_NOTE)


_R_PAIR = sp.symbols("r0:2", real=True)  # r(s, a) on the two state-action pairs of the Q-hat instance


def _pair_matrix():
    """Transition matrix of the state-action chain of the Q-hat instance (two pairs, eigenvalues 1, -5/12).

    An MDP with two states and one action each: M[(s,a), (s',a')] = P(s'|s,a) pi(a'|s') = P(s'|s).
    """
    return sp.Matrix([[sp.Rational(1, 3), sp.Rational(2, 3)], [sp.Rational(3, 4), sp.Rational(1, 4)]])


@registry.check("lemma2.qhat_unbiased",
                "proof of Lemma 2, E[Q-hat(s_(H1-1), a_(H1-1)) | s, a] = Q(s, a) (chain after eq. 24), Appendix E.2")
def lemma2_qhat_unbiased():
    # Q-hat of Algorithm 7 as printed (eq. 42): sum_(t=0)^(H2-1) gamma^(alpha t) r(s_t, a_t), H2 - 1 ~
    # Geom(1 - gamma^(1-alpha)). E over H2 = k + 1 of the finite sum sum_(t<=k) (xM)^t r =
    # (I - (xM)^(k+1)) (I - xM)^-1 r, then the geometric series in k -- no exchange of sums.
    first = declare(1 - p, "Pr(H2 - 1 = 0) = 1 - gamma^(1-alpha)")
    cont = declare(p, "continuation probability gamma^(1-alpha) of H2")
    disc = declare(x, "reward discount gamma^alpha of Q-hat")
    M, I4, r = _pair_matrix(), sp.eye(2), sp.Matrix(_R_PAIR)
    # E[Q-hat] = (I - first disc M (I - cont disc M)^-1) (I - disc M)^-1 r; all factors are polynomials in M
    w = (I4 - disc * M).LUsolve(r)
    mean_qhat = w - first * disc * M * (I4 - cont * disc * M).LUsolve(w)
    q_bellman = (I4 - x * p * M).LUsolve(r)                       # Q = r + gamma M Q, gamma = x p
    dom = Domain(XP.description + ", rewards real", box={**XP.box, **{ri: (-1, 1) for ri in _R_PAIR}},
                 dependent=XP.dependent)
    v = all_hold(*[prove_equal(a_, b_, dom) for a_, b_ in zip(mean_qhat, q_bellman)])
    st = eq_str(sp.Symbol("E[Q_hat(s, a)]"), sp.Symbol("Q(s, a)"), paper=False)
    return outcome(st, Verdict(v.holds, "exact expectation of Q-hat over H2 (finite geometric sums, then the series "
                                        "in k) against Q solved from the Bellman equation; "
                                        f"{v.method.split(';')[0]}", v.detail), instances=1,
                   note="Instance: a chain of two state-action pairs with transition matrix (1/3, 2/3; 3/4, 1/4), "
                        "symbolic rewards r(s, a) (the identity is linear in r) and symbolic x = gamma^alpha, "
                        "p = gamma^(1-alpha). At alpha = 0 this is the Q-hat of Algorithm 4.")
