r"""Lemma 3 (smoothness, Section 4.2) and Lemma 5 (eqs. 54-55, Appendix I) on exact finite MDPs.

Assumption 5 is taken with its tightest constants at the policy (the proofs evaluate scores and
log-policy Hessians at :math:`\theta` only):

.. math:: G^2 = \max_s E_{a\sim\pi(\cdot|s)}\|\nabla\log\pi(a|s)\|^2, \qquad
          F = \max_s E_{a\sim\pi(\cdot|s)}\|\nabla^2\log\pi(a|s)\|,

both exact for the tabular softmax: :math:`\nabla^2\log\pi(a|s) = -(\mathrm{diag}\,\pi_s - \pi_s\pi_s^\top)`
whatever :math:`a`, whose norm is the largest root of :math:`\lambda^2 - t\lambda + e` (:math:`t` its
trace, :math:`e` the sum of its 2 x 2 principal minors; its third eigenvalue is 0 for three actions),
bracketed here between rationals 1e-30 apart.

Lemma 3, :math:`\|\nabla^2 J(\theta)\|_2 \le L = r_{\max}(G^2+F)/(1-\gamma)^2`, is decided from
the exact rational Hessian (:func:`proofs_check.rational_mdp.hessian`): it holds on an instance when
:math:`uI \mp \nabla^2 J` are positive definite (exact elimination) for a rational
:math:`u \ge \|\nabla^2 J\|_2` with :math:`u \le L`, and fails when a rational vector gives a
Rayleigh quotient above :math:`L`.
"""

from __future__ import annotations

import math

import mpmath as mp
import sympy as sp

from .exact_verdicts import ratio_bound_on_instances, rational
from .notation import F, G2, gamma, le_str, r_max
from .primitives import Verdict, prove_inequality
from .rational_mdp import Fr, log_hessian_block, premise_instances, scores, state_kernel, vec_mat, hessian
from .registry import Registry, outcome
from .sample_complexity import smoothness_L
from .sites import declare

__all__ = ["registry", "T_MAX", "score_constant", "hessian_constant_bounds", "lemma3_certificate"]

registry = Registry()
#: Lemma 5 is checked at every time t = 0, ..., T_MAX.
T_MAX = 8
_DIGITS = 30


def _state_g2(mdp):
    """E_a ||grad log pi(a|s)||^2 per state."""
    psi = scores(mdp)
    A = mdp.A
    return [sum(mdp.pi[s][a] * sum(c * c for c in psi[s * A + a]) for a in range(A)) for s in range(mdp.S)]


def score_constant(mdp):
    """G^2 of Assumption 5 at the policy (exact)."""
    return max(_state_g2(mdp))


def _sqrt_bounds(q):
    """Rationals ``lo <= sqrt(q) <= hi`` with ``hi - lo <= 10^-_DIGITS`` (exact integer square roots)."""
    scale = 10 ** _DIGITS
    num, den = int(q.numerator), int(q.denominator)
    root = math.isqrt(num * scale * scale * den) // 1     # floor(sqrt(q) * scale * den)
    lo = Fr(root, scale * den)
    hi = Fr(root + 1, scale * den)
    return lo, hi


def _block_norm_bounds(mdp, s):
    """Rational bounds of ||grad^2 log pi(.|s)||_2 = largest root of lambda^2 - t lambda + e."""
    C = [[-v for v in row] for row in log_hessian_block(mdp, s)]
    A = mdp.A
    if A > 3:
        raise ValueError("the closed form covers two and three actions")
    t = sum(C[i][i] for i in range(A))
    e = sum(C[i][i] * C[j][j] - C[i][j] * C[j][i] for i in range(A) for j in range(i + 1, A))
    lo, hi = _sqrt_bounds(t * t - 4 * e)
    return (t + lo) / 2, (t + hi) / 2


def hessian_constant_bounds(mdp):
    """``(F_low, F_high)``: rationals bracketing F of Assumption 5 at the policy."""
    b = [_block_norm_bounds(mdp, s) for s in range(mdp.S)]
    return max(lo for lo, _ in b), max(hi for _, hi in b)


def _positive_definite(M) -> bool:
    """Whether the symmetric rational matrix M is positive definite (all pivots > 0, no pivoting)."""
    a = [list(row) for row in M]
    n = len(a)
    for c in range(n):
        if a[c][c] <= 0:
            return False
        for i in range(c + 1, n):
            f = a[i][c] / a[c][c]
            if f:
                a[i] = [u - f * w for u, w in zip(a[i], a[c])]
    return True


def _shifted(H, u, sign):
    return [[(u if i == j else 0) + sign * H[i][j] for j in range(len(H))] for i in range(len(H))]


def lemma3_certificate(mdp, H=None):
    """``(upper, lower)``: rationals with ``lower <= ||hess J||_2 <= upper`` (exact certificates).

    ``upper`` is certified by positive definiteness of ``upper I -+ H``, ``lower`` is the Rayleigh
    quotient ``|v^T H v| / v^T v`` of a rational approximation ``v`` of the top eigenvector.
    """
    H = hessian(mdp) if H is None else H
    with mp.workdps(_DIGITS):
        E, Q = mp.eigsy(mp.matrix([[mp.mpf(int(v.numerator)) / int(v.denominator) for v in row] for row in H]))
        j = max(range(len(H)), key=lambda i: abs(E[i]))
        est = abs(E[j])
        vec = [Fr(mp.nstr(Q[i, j], _DIGITS - 5)) for i in range(len(H))]
    num = abs(sum(vec[i] * H[i][k] * vec[k] for i in range(len(H)) for k in range(len(H))))
    den = sum(c * c for c in vec)
    lower = num / den if den else Fr(0)
    upper = Fr(mp.nstr(est * (1 + mp.mpf(10) ** (12 - _DIGITS)), _DIGITS)) + Fr(1, 10**_DIGITS)
    while not (_positive_definite(_shifted(H, upper, -1)) and _positive_definite(_shifted(H, upper, 1))):
        upper = 2 * upper + Fr(1, 10**_DIGITS)          # never reached for an accurate estimate
    return upper, lower


@registry.check("lemma3.smoothness", "Lemma 3 (Lemma 4.4 in [58]), Section 4.2: ||grad^2 J(theta)|| <= L = "
                                     "r_max (G^2 + F)/(1 - gamma)^2 under Assumption 5")
def lemma3_smoothness():
    L_printed = declare(smoothness_L(), "L of Lemma 3")
    upper_rows, lower_rows = [], []
    for m in premise_instances():
        g2, (f_lo, f_hi) = score_constant(m), hessian_constant_bounds(m)
        at = {gamma: rational(m.gamma), r_max: rational(m.r_max), G2: rational(g2)}
        L_lo = sp.sympify(L_printed).subs(at).subs(F, rational(f_lo))
        L_hi = sp.sympify(L_printed).subs(at).subs(F, rational(f_hi))
        up, lo = lemma3_certificate(m)
        upper_rows.append((m.name, rational(up), min(L_lo, L_hi)))
        lower_rows.append((m.name, rational(lo), max(L_lo, L_hi)))
    sure = ratio_bound_on_instances(upper_rows, "certified upper bound of ||hess J||_2 against the lower end of L")
    if sure.holds is True:
        v = sure
    else:
        worst = max(lower_rows, key=lambda t: t[1] / t[2])
        above = prove_inequality(1, worst[1] / worst[2], _one(), strict=True)
        v = Verdict(False if above.holds is True else None,
                    f"certified lower bound of ||hess J||_2 against the upper end of L: {above.method}",
                    f"on the instance {worst[0]}: ||hess J||_2 >= {sp.N(worst[1], 12)} > L = {sp.N(worst[2], 12)}"
                    if above.holds else sure.detail, instances=len(lower_rows))
    st = le_str(sp.Symbol("||grad^2 J(theta)||_2"), smoothness_L(), paper=False)
    return outcome(st, v, note="Instances: rational_mdp.premise_instances, exact Hessian of J by second-order implicit "
                               "differentiation of the Bellman solve; G^2 and F are Assumption 5's tightest constants "
                               "at the policy (the proof uses them at theta only), r_max = max |r|.")


def _one():
    from .exact_verdicts import ONE_POINT

    return ONE_POINT


def _state_laws(mdp, T):
    """Pr(s_t = s) for t = 0..T."""
    Ppi = state_kernel(mdp)
    law, out = list(mdp.rho), []
    for _ in range(T + 1):
        out.append(law)
        law = vec_mat(law, Ppi)
    return out


@registry.check("lemma5.eq54", "Lemma 5 (Lemma B.4 in [58]), eq. (54), Appendix I: E_tau ||grad log pi(a_t|s_t)||^2 <= G^2")
def lemma5_eq54():
    bound = declare(G2, "the bound G^2 of (54)")
    rows = []
    for m in premise_instances():
        per_state, g2 = _state_g2(m), score_constant(m)
        b = sp.sympify(bound).subs(G2, rational(g2))
        for t, law in enumerate(_state_laws(m, T_MAX)):
            rows.append((f"{m.name}, t={t}", rational(sum(p * v for p, v in zip(law, per_state))), b))
    v = ratio_bound_on_instances(rows, "exact E_tau ||grad log pi(a_t|s_t)||^2 = sum_s Pr(s_t = s) E_a||grad log pi||^2")
    return outcome(le_str(sp.Symbol("E_tau ||grad log pi(a_t|s_t)||^2"), G2, paper=False), v,
                   note=f"Instances: rational_mdp.premise_instances at t = 0..{T_MAX}; G^2 = max_s E_a||grad log pi||^2 "
                        "(the tightest constant of eq. (18)).")


def _block_norm_exact(mdp, s):
    """||grad^2 log pi(.|s)||_2 as an exact algebraic number (largest root of the quadratic)."""
    C = [[-v for v in row] for row in log_hessian_block(mdp, s)]
    A = mdp.A
    t = rational(sum(C[i][i] for i in range(A)))
    e = rational(sum(C[i][i] * C[j][j] - C[i][j] * C[j][i] for i in range(A) for j in range(i + 1, A)))
    return (t + sp.sqrt(t * t - 4 * e)) / 2


@registry.check("lemma5.eq55", "Lemma 5 (Lemma B.4 in [58]), eq. (55), Appendix I: E_tau ||grad^2 log pi(a_t|s_t)|| <= F")
def lemma5_eq55():
    bound = declare(F, "the bound F of (55)")
    rows = []
    for m in premise_instances():
        per_state = [_block_norm_exact(m, s) for s in range(m.S)]
        b = sp.sympify(bound).subs(F, sp.Max(*per_state))
        for t, law in enumerate(_state_laws(m, T_MAX)):
            rows.append((f"{m.name}, t={t}", sp.Add(*[rational(p) * v for p, v in zip(law, per_state)]), b))
    v = ratio_bound_on_instances(rows, "exact E_tau ||grad^2 log pi(a_t|s_t)||_2 = "
                                       "sum_s Pr(s_t = s) ||grad^2 log pi(.|s)||_2")
    return outcome(le_str(sp.Symbol("E_tau ||grad^2 log pi(a_t|s_t)||"), F, paper=False), v,
                   note=f"Instances: rational_mdp.premise_instances at t = 0..{T_MAX}; F = max_s ||grad^2 log pi(.|s)||_2 "
                        "(the tightest constant of eq. (18); the softmax log-Hessian does not depend on a).")
