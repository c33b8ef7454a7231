r"""Lemma 4 (eqs. 2-5, Appendix C), eqs. (6)-(8) and (22)-(23), and the :math:`\alpha\to1` limit of Section 3.2.

Lemma 4's four forms of :math:`G(\theta)` are decided exactly on the finite MDPs of
:mod:`proofs_check.rational_mdp`, each computed by its own route and compared with
:math:`\nabla J` obtained by implicit differentiation of the Bellman solve:

* (5): :math:`\frac{1}{1-\gamma}\sum_{s,a} d_\rho(s)\pi(a|s)Q(s,a)\nabla\log\pi(a|s)` with
  :math:`d_\rho` from a state-level solve;
* (4): :math:`\sum_t\gamma^t E[\nabla\log\pi(a_t|s_t)Q(s_t,a_t)] = \sum_x\nu(x)\psi_x Q(x)`, the
  tower property applied to the reward-to-go, :math:`\nu = \mu_0^\top(I-\gamma K)^{-1}`;
* (3): the forward recursion of :math:`u_t(x) = E[1\{x_t = x\}\sum_{t'\le t}\psi_{t'}]`,
  :math:`U = \sum_t\gamma^t u_t = (\nu\circ\psi)(I-\gamma K)^{-1}`, contracted with :math:`r`;
* (2): (3) plus the terms :math:`t' > t`, :math:`\sum_x\nu(x)r_x\sum_{j\ge1}(K^j\psi)(x)`; the term
  :math:`j = 1` is computed and every later one is :math:`K^{j-1}` applied to it.

(2) is read as the iterated series of expectations (inner sum over :math:`t'`): the random series
:math:`\sum_{t'}\nabla\log\pi(a_{t'}|s_{t'})` itself does not converge.  The finite-horizon
estimators (6)-(8) are checked pathwise (symbolic rewards and scores) and in expectation (exact
truncation bias at the effective horizon :math:`H = (1-\gamma)^{-1}` of Appendix H.1).
"""

from __future__ import annotations

import functools
import sympy as sp

from .exact_verdicts import identity_on_instances, rational
from .notation import alpha, eq_str, gamma, k, x
from .primitives import Domain, Verdict, all_hold, prove_equal, prove_series
from .rational_mdp import (Fr, gradient, occupancy, pair_kernel, pair_law, premise_instances, q_values, scores, solve,
                           vec_mat, visitation)
from .registry import Registry, outcome
from .sites import declare

__all__ = ["registry", "H_PATHWISE", "BIAS_MAX_HORIZON", "truncated_means", "lemma4_forms"]

registry = Registry()
g = gamma
#: Pathwise identities (22) = (23), (7) = (8) are proved for every horizon H = 1, ..., H_PATHWISE.
H_PATHWISE = 8
#: The truncation bias is computed exactly on the instances whose effective horizon is at most this.
BIAS_MAX_HORIZON = 10
_SRC4 = "Lemma 4, Appendix C"


def _value(expr, mdp) -> Fr:
    """A printed expression in gamma at the instance's gamma, as a Fraction (it must be rational there)."""
    v = sp.sympify(expr).subs(g, rational(mdp.gamma))
    if not v.is_Rational:
        raise ValueError(f"{expr} is not rational at gamma = {mdp.gamma}")
    return Fr(int(v.p), int(v.q))


def _weighted(weights, vectors):
    """sum_x weights[x] * vectors[x] (d-vectors)."""
    d = len(vectors[0])
    return [sum(w * v[i] for w, v in zip(weights, vectors)) for i in range(d)]


def _k_apply(K, vectors):
    """(K f)(x) = sum_y K[x][y] f(y) for d-vectors f."""
    return [_weighted(row, vectors) for row in K]


def lemma4_forms(mdp, disc_expr=g, scale_expr=1 / (1 - g)):
    """The four printed forms (2)-(5) of G on ``mdp`` and grad J, as lists of Fractions.

    Parameters
    ----------
    mdp : RationalMDP
    disc_expr, scale_expr : sympy expressions in gamma
        The printed reward discount of (2)-(4) and the factor of (5) (mutation sites).

    Returns
    -------
    dict
        ``{"eq2", "eq3", "eq4", "eq5", "grad", "k_psi"}``; ``k_psi`` is the list of K psi per pair.
    """
    disc, scale = _value(disc_expr, mdp), _value(scale_expr, mdp)
    psi, K = scores(mdp), pair_kernel(mdp)
    r = [mdp.r[s][a] for s, a in mdp.pairs()]
    Q, nu = q_values(mdp, disc), occupancy(mdp, disc)
    d_rho = visitation(mdp)
    law = [d_rho[s] * mdp.pi[s][a] for s, a in mdp.pairs()]
    eq5 = [scale * v for v in _weighted([w * q for w, q in zip(law, Q)], psi)]
    eq4 = _weighted([w * q for w, q in zip(nu, Q)], psi)
    n = len(r)
    M_t = [[(1 if i == j else 0) - disc * K[j][i] for j in range(n)] for i in range(n)]
    U = solve(M_t, [[w * c for c in v] for w, v in zip(nu, psi)])   # U (I - disc K) = nu o psi
    eq3 = [sum(U[y][i] * r[y] for y in range(n)) for i in range(mdp.d)]
    k_psi = _k_apply(K, psi)                                          # the terms t' = t + 1
    extra = _weighted([a * b for a, b in zip(nu, r)], k_psi)
    eq2 = [a + b for a, b in zip(eq3, extra)]
    return {"eq2": eq2, "eq3": eq3, "eq4": eq4, "eq5": eq5, "grad": gradient(mdp), "k_psi": k_psi}


@functools.lru_cache(maxsize=None)
def _forms_default():
    return tuple((m.name, lemma4_forms(m)) for m in premise_instances())


def _forms(key: str):
    """The forms on every instance, with the printed constant that ``key``'s form uses declared.

    (2)-(4) use the reward discount gamma, (5) the factor 1/(1 - gamma); ``"k_psi"`` uses neither.
    """
    disc, scale = g, 1 / (1 - g)
    if key in ("eq2", "eq3", "eq4"):
        disc = declare(g, f"reward discount gamma of ({key[2:]})")
    elif key == "eq5":
        scale = declare(1 / (1 - g), "the factor 1/(1 - gamma) of (5)")
    if disc == g and scale == 1 / (1 - g):
        return _forms_default()
    return tuple((m.name, lemma4_forms(m, disc, scale)) for m in premise_instances())


_NOTE4 = ("Instances: rational_mdp.premise_instances (1-3 states, 2-3 actions, gamma from 0 to 1 - 1e-3, rewards "
          "+-r_max with r_max in {1/4, 1, 4}, uniform / random / nearly deterministic softmax policies, "
          "deterministic, random and absorbing transitions, point-mass and spread rho); grad J by implicit "
          "differentiation of V = (I - gamma P_pi)^-1 r_pi, exact.")


def _lemma4_check(key: str, lhs_text: str, what: str):
    forms = _forms(key)
    v = identity_on_instances(((name, f[key], f["grad"]) for name, f in forms), what)
    st = eq_str(sp.Symbol(lhs_text), sp.Symbol("grad J(theta)"), paper=False)
    return outcome(st, v, note=_NOTE4)


@registry.check("lemma4.eq2", f"eq. (2) (and eq. (21)), {_SRC4}")
def lemma4_eq2():
    return _lemma4_check("eq2", "E[sum_t gamma^t r_t sum_(t'>=0) grad log pi(a_t'|s_t')]",
                         "(3) plus the terms t' > t, sum_x nu(x) r(x) sum_(j>=1) (K^j psi)(x) (the term j = 1 "
                         "computed, the later ones K^(j-1) applied to it), read as the iterated series of "
                         "expectations")


@registry.check("lemma4.eq3", f"eq. (3), {_SRC4}")
def lemma4_eq3():
    return _lemma4_check("eq3", "E[sum_t gamma^t r_t sum_(t'<=t) grad log pi(a_t'|s_t')]",
                         "forward recursion U (I - gamma K) = nu o psi contracted with r")


@registry.check("lemma4.eq4", f"eq. (4), {_SRC4}")
def lemma4_eq4():
    return _lemma4_check("eq4", "E[sum_t grad log pi(a_t|s_t) sum_(t'>=t) gamma^t' r_t']",
                         "tower property on the reward-to-go: sum_x nu(x) psi_x Q(x)")


@registry.check("lemma4.eq5", f"eq. (5), {_SRC4}")
def lemma4_eq5():
    return _lemma4_check("eq5", "1/(1-gamma) E_(s~d_rho, a~pi)[Q(s,a) grad log pi(a|s)]",
                         "d_rho by a state-level solve, Q by a pair-level solve")


@registry.check("lemma4.proof.future_actions",
                f"proof of Lemma 4, Appendix C: E[grad log pi(a_l|s_l) gamma^k r(s_k, a_k)] = 0 for 0 <= k < l")
def lemma4_future_actions():
    forms = _forms("k_psi")
    zero = declare(0, "the printed value 0 of E_(a_l)[grad log pi(a_l|s_l) | s_(0:l), a_(0:l-1)]")
    rows = []
    for name, f in forms:
        flat = [c for vec in f["k_psi"] for c in vec]
        rows.append((name, flat, [Fr(zero)] * len(flat)))
    v = identity_on_instances(rows, "E[grad log pi(a_(t+1)|s_(t+1)) | s_t, a_t] = (K psi)(s_t, a_t) for every pair")
    st = eq_str(sp.Symbol("E[grad log pi(a_l|s_l) gamma^k r_k]"), 0, paper=False)
    return outcome(st, v, note="The expectation conditions on (s_k, a_k) = x: it is r(x) gamma^k (K^(l-k) psi)(x), "
                               "and K^(l-k) psi = K^(l-k-1) (K psi). " + _NOTE4)


@registry.check("lemma4.proof.visitation",
                f"proof of (5), {_SRC4}: sum_t gamma^t Pr(s_t = s, a_t = a) = d_rho(s) pi(a|s)/(1 - gamma)")
def lemma4_visitation():
    scale = declare(1 / (1 - g), "the factor 1/(1 - gamma) of the last line of the proof of (5)")
    rows = []
    for m in premise_instances():
        c = _value(scale, m)
        d_rho = visitation(m)
        rows.append((m.name, occupancy(m), [c * d_rho[s] * m.pi[s][a] for s, a in m.pairs()]))
    v = identity_on_instances(rows, "pair-level occupancy mu_0^T (I - gamma K)^-1 against the state-level d_rho")
    st = eq_str(sp.Symbol("sum_t gamma^t Pr(s_t = s, a_t = a)"), sp.Symbol("d_rho(s) pi(a|s)/(1 - gamma)"), paper=False)
    return outcome(st, v, note=_NOTE4)


# ----------------------------------------------------------------------------------------
# (22) = (23) and (7) = (8): pathwise identities
# ----------------------------------------------------------------------------------------
_R = sp.symbols(f"r0:{H_PATHWISE}", real=True)
_PSI = sp.symbols(f"psi0:{H_PATHWISE}", real=True)
_PATH_DOMAIN = Domain("0 < gamma < 1, rewards and score coordinates real",
                      box={g: (0, 1), **{s: (-1, 1) for s in _R + _PSI}})


def _pathwise(weight, offset):
    """all_hold over H of sum_t w^t r_t sum_(t'<=t) psi_t' = sum_t (sum_(t'=t+offset)^(H-1) w^t' r_t') psi_t.

    ``offset`` is the printed lower index of the inner sum of (23) / (8) relative to t (0).
    """
    verdicts = []
    for H in range(1, H_PATHWISE + 1):
        lhs = sum(weight**t * _R[t] * sum(_PSI[u] for u in range(t + 1)) for t in range(H))
        rhs = sum(sum(weight**u * _R[u] for u in range(t + offset, H)) * _PSI[t] for t in range(H))
        verdicts.append(prove_equal(sp.expand(lhs), sp.expand(rhs), _PATH_DOMAIN))
    v = all_hold(*verdicts)
    return Verdict(v.holds, f"symbolic rewards r_0..r_(H-1), scores psi_0..psi_(H-1) (one coordinate; the identity is "
                            f"linear in each), every H = 1..{H_PATHWISE}: {verdicts[0].method}", v.detail,
                   instances=H_PATHWISE)


@registry.check("sec2_2.eq22_eq23", "eqs. (22)-(23), Appendix D.1: (23) from (22) by the change in order of summation")
def eq22_eq23():
    offset = declare(0, "the lower index t' = t + 0 of the inner sum of (23)")
    st = eq_str(sp.Symbol("sum_(t<H) r_t sum_(t'<=t) psi_t'"), sp.Symbol("sum_(t<H) (sum_(t'=t)^(H-1) r_t') psi_t"),
                paper=False)
    return outcome(st, _pathwise(sp.Integer(1), int(offset)),
                   note="Trajectory by trajectory, so Algorithms 2 and 3 give the same estimate.")


@registry.check("sec2_2.pgt_equals_gpomdp", "Section 2.2 after eq. (8): 'PGT (8) is equivalent to GPOMDP (7)'")
def pgt_equals_gpomdp():
    offset = declare(0, "the lower index t' = t + 0 of the inner sum of (8)")
    st = eq_str(sp.Symbol("sum_(t<H) gamma^t r_t sum_(t'<=t) psi_t'"),
                sp.Symbol("sum_(t<H) (sum_(t'=t)^(H-1) gamma^t' r_t') psi_t"), paper=False)
    return outcome(st, _pathwise(g, int(offset)),
                   note="Trajectory by trajectory, hence equal in law (equal means, second moments).")


# ----------------------------------------------------------------------------------------
# the truncation bias of (6)-(8)
# ----------------------------------------------------------------------------------------
def truncated_means(mdp, H: int):
    """Exact ``(E[(7)], E[(6)])`` of one trajectory truncated at ``H`` (fixed horizon).

    ``E[(7)] = sum_(t<H) gamma^t sum_x u_t(x) r(x)`` with the forward recursion
    ``u_(t+1) = u_t K + mu_(t+1) o psi``; ``E[(6)]`` adds the terms ``t' > t`` of (6),
    ``sum_(t<H) gamma^t sum_x mu_t(x) r(x) sum_(j=1)^(H-1-t) (K^j psi)(x)``.
    """
    psi, K = scores(mdp), pair_kernel(mdp)
    r = [mdp.r[s][a] for s, a in mdp.pairs()]
    mu = pair_law(mdp)
    u = [[m_ * c for c in v] for m_, v in zip(mu, psi)]
    powers, w = [], psi
    for _ in range(H - 1):
        w = _k_apply(K, w)
        powers.append(w)
    mean7, mean6 = [Fr(0)] * mdp.d, [Fr(0)] * mdp.d
    disc = Fr(1)
    n = len(r)
    for t in range(H):
        if t:
            mu = vec_mat(mu, K)
            uK = [[sum(u[x_][i] * K[x_][y] for x_ in range(n)) for i in range(mdp.d)] for y in range(n)]
            u = [[a + mu[y] * c for a, c in zip(uK[y], psi[y])] for y in range(n)]
        term = _weighted(r, u)
        later = [Fr(0)] * mdp.d
        for j in range(H - 1 - t):
            later = [a + b for a, b in zip(later, _weighted([m_ * rr for m_, rr in zip(mu, r)], powers[j]))]
        mean7 = [a + disc * b for a, b in zip(mean7, term)]
        mean6 = [a + disc * (b + c) for a, b, c in zip(mean6, term, later)]
        disc *= mdp.gamma
    return mean7, mean6


@registry.check("sec2_2.truncation_bias",
                "Section 3.1: 'REINFORCE (6) and GPOMDP (7) are biased gradient estimator of J(theta), due to the "
                "truncation' (also Remark 1; PGT (8) = (7))")
def truncation_bias():
    horizon = declare(1 / (1 - g), "the truncation horizon H = (1 - gamma)^-1 of Appendix H.1")
    rows7, rows6, biased, n = [], [], [], 0
    for m in premise_instances():
        H = max(1, round(_value(horizon, m)))
        if H > BIAS_MAX_HORIZON:
            continue
        n += 1
        mean7, mean6 = truncated_means(m, H)
        G = gradient(m)
        rows7.append((f"{m.name}, H={H}", mean7, G))
        rows6.append((m.name, mean6, mean7))
        if any(a != b for a, b in zip(mean7, G)):
            biased.append(m.name)
    unbiased = identity_on_instances(rows7, "exact E[(7)] at H = round((1-gamma)^-1) against grad J")
    same = identity_on_instances(rows6, "exact E[(6)] against E[(7)] (the terms t' > t of (6) vanish)")
    holds = None if unbiased.holds is None else (unbiased.holds is False)
    v = all_hold(Verdict(holds, f"biased on {len(biased)} of {n} instances: {unbiased.method}", unbiased.detail),
                 same)
    st = f"Ne(E[G_REINFORCE_H], grad J) & Ne(E[G_GPOMDP_H], grad J)"
    return outcome(st, Verdict(v.holds, v.method, v.detail, instances=n),
                   note=f"Instances: those of rational_mdp.premise_instances with H = round(1/(1-gamma)) <= "
                        f"{BIAS_MAX_HORIZON} (gamma <= 9/10); at gamma = 0 (H = 1) the truncation is exact and the "
                        f"estimators are unbiased, so 'biased' is read as 'biased in general' (an instance with "
                        f"E[G_H] != grad J exists). E[(6)] = E[(7)] is decided on the same instances.")


# ----------------------------------------------------------------------------------------
# alpha -> 1 (Section 3.2)
# ----------------------------------------------------------------------------------------
_h, _n, _mx = sp.symbols("h n M", positive=True, integer=True)
_LIMIT_DOMAIN = Domain("0 < gamma < 1, h, n, M = 1, 2, ...", box={g: (0, 1)}, integers={_h: (1, 6), _n: (0, 6),
                                                                                       _mx: (0, 6)})


@registry.check("sec3_2.alpha_to_1_recovers_gpomdp",
                "Section 3.2 after Lemma 2: 'if alpha -> 1, alpha-UPG will recover the vanilla PG for "
                "infinite-horizon gamma-discounted rewards'")
def alpha_to_one():
    cont = declare(g ** (1 - alpha), "continuation probability gamma^(1-alpha) of H - 1 ~ Geom(1 - gamma^(1-alpha))")
    disc = declare(g**alpha, "reward discount gamma^alpha of (12)")
    at_one = {alpha: 1}
    untruncated = prove_equal((1 - cont**_h).subs(at_one), 0, _LIMIT_DOMAIN)
    weights = prove_equal((disc**_n).subs(at_one), g**_n, _LIMIT_DOMAIN)
    second = prove_equal((cont**_mx * disc**_n).subs(at_one), g**_n, _LIMIT_DOMAIN)
    dom = Domain("0 < x0 < 1", box={x: (0, 1)})
    dominated = prove_series((k + 1) * x**k, k, 1 / (1 - x) ** 2, dom, engine="generating")
    v = all_hold(untruncated, weights, second, dominated)
    method = ("each weight is gamma^(c(alpha)) with c linear in alpha, continuous at alpha = 1 for 0 < gamma < 1, so "
              f"its limit is its value there: Pr(H <= h) = 1 - gamma^((1-alpha)h) -> 0: {untruncated.method}; reward "
              f"weights gamma^(alpha t) -> gamma^t: {weights.method}; second-moment weights Pr(H > max(t,t')) "
              f"gamma^(alpha(t+t')) -> gamma^(t+t'): {second.method}; domination for alpha >= alpha0 by (t+1)(t'+1) "
              f"x0^(t+t'), x0 = gamma^alpha0, summable: {dominated.method}")
    st = eq_str(sp.Limit(sp.Symbol("G_alpha_UGPOMDP"), alpha, 1, "-"), sp.Symbol("sum_(t>=0) gamma^t r_t v_t"), paper=False)
    return outcome(st, Verdict(v.holds, method, v.detail),
                   note="(12) as alpha -> 1: the horizon is no longer truncated and the weights become gamma^t, so the "
                        "estimate tends to GPOMDP (7) with H = oo pathwise, and its mean and second moment "
                        "(|r_t| <= r_max, ||v_t||^2 <= (t+1) sum ||psi||^2) by dominated convergence. E[H] -> oo is "
                        "lemma2.expected_horizon_monotone.")
