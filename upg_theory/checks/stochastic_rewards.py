r"""Audit finding: do the :math:`\nu` bounds of eq. (29) hold for bounded *stochastic* rewards?

The paper assumes deterministic rewards :math:`r(s, a)` and names that a limitation (Section 5).
Real environments pay :math:`R(s, a, s')`, a reward that is random given the pair. This check
answers the question exactly, with the joint law of (next state, reward) in the exact second
moments (:mod:`upg_theory.exact_moments`, ``docs/derivations.md`` Section 9), in three parts:

1. **Suite-like instances** with rewards on transitions (uniform, "spread" rewards of high
   variance, zero-mean :math:`\pm1` coins; dense and Garnet kernels; several discounts): the ratio
   :math:`\mathbb{E}\|g\|^2/\nu` with :math:`r_{\max} = \max|R(s,a,s')|` over the support of P
   (``mdp.r_max``) for every geometric-horizon estimator of eq. (29).
2. **Tightness search over R**: every estimator is linear in the reward table, so
   :math:`\mathbb{E}\|g\|^2 = z^\top M z` for the vector :math:`z` of transition rewards on the
   support of P, with :math:`M` positive semi-definite (by polarisation of exact second moments,
   :func:`transition_reward_quadratic_form`). The ratio is invariant under :math:`z\mapsto cz`,
   so its supremum over :math:`R\in[-1,1]^{S\times A\times S}` is attained at a vertex
   :math:`z\in\{-1,1\}^{n}` (:func:`upg_theory.checks.tightness.best_reward_vertex`). The same
   :math:`M` restricted to rewards constant in :math:`s'` (:math:`B^\top M B`) gives the supremum
   over deterministic rewards on the same kernel and policy, for comparison.
3. **The wrong constant**: the same instances with :math:`r_{\max}` of the *expected* rewards
   :math:`\max|E[R\mid s,a]|` (what a model that keeps only :math:`r(s,a)` would plug in).

Why the bound survives (the argument, checked by parts 1-2). The proof of Theorem 8 (Appendix G)
uses the rewards in exactly two steps: the Cauchy-Schwarz inequality
:math:`\|\sum_t x^t r_t v_t\|^2 \le \sum_t x^t r_t^2 \sum_t x^t\|v_t\|^2` (33, 39) and the bound
:math:`|r_t| \le r_{\max}` (33, 37, 39, 43); both hold *pathwise*, for every realisation, whatever
the law of :math:`r_t` given the past and the future. After them no reward is left: the remaining
expectations :math:`\mathbb{E}\|\sum_{t'\le t}\psi_{t'}\|^2 = \sum_{t'\le t}\mathbb{E}\|\psi_{t'}\|^2
\le (t+1)G^2` use only that :math:`a_t\sim\pi(\cdot|s_t)` (the score sums are martingales), and
the Q-PGT parts (35, 41) condition on the selected pair, which is unaffected. So eq. (29) holds
for any rewards with :math:`|r_t| \le r_{\max}` almost surely -- in particular for
:math:`R(s,a,s')` with :math:`r_{\max} = \max|R|` -- but **not** with :math:`r_{\max}` of the
expected rewards: zero-mean coin rewards have :math:`E[R|s,a] = 0`, so that :math:`\nu` is 0 while
:math:`\mathbb{E}\|g\|^2 > 0`.
"""

from __future__ import annotations

import itertools

import numpy as np

from tabular_mdps import FiniteMDP, SoftmaxPolicy, els_constants, random_mdp

from ._exact import moments_function
from .bound_check import DEFAULT_RTOL, bound_value
from .result import HOLDS, VIOLATED, CheckResult, describe_mdp
from .tightness import best_reward_vertex, proof_chain_ratio_bound

__all__ = [
    "CONFIGS",
    "coin_mdp",
    "transition_reward_support",
    "transition_reward_quadratic_form",
    "stochastic_reward_instances",
    "stochastic_reward_ratios",
    "stochastic_reward_tightness",
    "stochastic_reward_check",
]

#: Geometric-horizon estimators of eq. (29): (name, alpha).
CONFIGS = (("ugpomdp", None), ("alpha_ugpomdp", 0.5), ("qpgt", None), ("alpha_qpgt", 0.5),
           ("rpg", None))


# ----------------------------------------------------------------------------- the quadratic form
def transition_reward_support(mdp: FiniteMDP) -> np.ndarray:
    """Flat indices ``(s*A + a)*S + s'`` of the transitions with ``P(s'|s,a) > 0`` (dense MDPs)."""
    return np.flatnonzero(np.asarray(mdp.to_dense().P).ravel() > 0)


def transition_reward_quadratic_form(mdp: FiniteMDP, policy, estimator: str, alpha=None):
    r""":math:`M` with :math:`\mathbb{E}\|g\|^2 = z^\top M z` for transition rewards ``z`` on P's support.

    By polarisation: :math:`M_{ii} = E(e_i)`, :math:`M_{ij} = (E(e_i+e_j)-E(e_i)-E(e_j))/2`, i.e.
    :math:`n(n+1)/2` exact second moments with rewards on transitions (``n`` = support size).

    Returns
    -------
    M : ndarray, shape (n, n)
    support : ndarray, shape (n,)
        Flat (S, A, S) indices of the support, the order of ``z``.
    """
    moments = moments_function(estimator, alpha)
    dense = mdp.to_dense()
    S, A = dense.n_states, dense.n_actions
    support = transition_reward_support(dense)
    n = support.size

    def E(z):
        R = np.zeros(S * A * S)
        R[support] = z
        return float(moments(dense.with_rewards(R.reshape(S, A, S)), policy).second_moment)

    eye = np.eye(n)
    diag = np.array([E(eye[i]) for i in range(n)])
    M = np.diag(diag)
    for i, j in itertools.combinations(range(n), 2):
        M[i, j] = M[j, i] = 0.5 * (E(eye[i] + eye[j]) - diag[i] - diag[j])
    return M, support


def _pair_embedding(support: np.ndarray, S: int, A: int) -> np.ndarray:
    """``B`` (n, S*A): ``z = B r`` puts the pair reward ``r(s, a)`` on every transition of (s, a)."""
    B = np.zeros((support.size, S * A))
    B[np.arange(support.size), support // S] = 1.0
    return B


# -------------------------------------------------------------------------------- the instances
def coin_mdp(gamma: float) -> FiniteMDP:
    """Two states, two actions, ``P(.|s,a)`` uniform, reward +1 into state 0 and -1 into state 1:
    ``E[R|s,a] = 0`` and ``Var R = 1`` everywhere (the largest reward variance at ``|R| <= 1``)."""
    P = np.full((2, 2, 2), 0.5)
    R = np.empty((2, 2, 2))
    R[:, :, 0], R[:, :, 1] = 1.0, -1.0
    return FiniteMDP(P, R, np.array([0.5, 0.5]), gamma)


def _biased_coin_mdp(gamma: float) -> FiniteMDP:
    """As :func:`coin_mdp` with ``P(0|s,a) = 0.8``, reward +1 into 0 and -1 into 1 except that
    action 1 pays +1 either way: a mean of 0.6 or 1 with a variance of 0.64 or 0."""
    P = np.empty((2, 2, 2))
    P[:, :, 0], P[:, :, 1] = 0.8, 0.2
    R = np.empty((2, 2, 2))
    R[:, :, 0], R[:, :, 1] = 1.0, -1.0
    R[:, 1, 1] = 1.0
    return FiniteMDP(P, R, np.array([1.0, 0.0]), gamma)


def stochastic_reward_instances(rng=0, quick: bool = True) -> list[tuple[str, FiniteMDP, np.ndarray]]:
    """``(name, mdp, theta)`` with rewards on transitions: designed high-variance MDPs and random
    suite-like ones (uniform, "spread" and +-1-coin rewards; dense and Garnet kernels).

    Parameters
    ----------
    rng : seed for the random instances and policies.
    quick : bool
        Fewer random instances and discounts.
    """
    gen = np.random.default_rng(rng)
    gammas = (0.5, 0.9) if quick else (0.0, 0.5, 0.9, 0.99)
    out = []
    for g in gammas:
        out.append((f"coin(g={g})", coin_mdp(g), np.zeros((2, 2))))
        out.append((f"biased_coin(g={g})", _biased_coin_mdp(g), np.array([[0.0, 1.5], [-1.0, 0.5]])))
    shapes = [(3, 2, None), (5, 3, 2)] if quick else [(3, 2, None), (5, 3, 2), (8, 4, 3), (20, 4, 4)]
    kinds = ("uniform", "spread", "coin")
    for (S, A, b), kind, g in itertools.product(shapes, kinds, gammas):
        base = random_mdp(S, A, gamma=g, branching=b, rng=int(gen.integers(2 ** 31)))
        if kind == "uniform":
            R = gen.uniform(-1.0, 1.0, (S, A, S))
        elif kind == "spread":
            R = np.clip(gen.uniform(-0.3, 0.3, (S, A, 1)) + 0.7 * gen.choice([-1.0, 1.0], (S, A, S)),
                        -1.0, 1.0)
        else:
            R = gen.choice([-1.0, 1.0], (S, A, S))
        theta = gen.standard_normal((S, A))
        out.append((f"{kind}_{S}x{A}{'' if b is None else f'_b{b}'}(g={g})", base.with_rewards(R),
                    theta))
    return out


# ------------------------------------------------------------------------------------ the parts
def _ratio(E: float, nu: float) -> float:
    if nu > 0:
        return E / nu
    return 0.0 if E <= 0 else float("inf")


def stochastic_reward_ratios(instances, configs=CONFIGS) -> list[dict]:
    r"""Part 1 and 3: exact :math:`\mathbb{E}\|g\|^2/\nu` with :math:`r_{\max}=\max|R|` and with
    :math:`\max|E[R|s,a]|`, one row per (instance, estimator)."""
    rows = []
    for name, mdp, theta in instances:
        pol = SoftmaxPolicy(theta)
        G2, _ = els_constants(pol)
        r_max_bar = float(np.max(np.abs(mdp.r)))
        for est, alpha in configs:
            E = float(moments_function(est, alpha)(mdp, pol).second_moment)
            nu = bound_value(est, mdp.gamma, alpha, G2, mdp.r_max)
            nu_bar = bound_value(est, mdp.gamma, alpha, G2, r_max_bar)
            rows.append({"part": "suite", "instance": name, "estimator": est, "alpha": alpha,
                         "gamma": mdp.gamma, "r_max": mdp.r_max, "r_max_expected": r_max_bar,
                         "second_moment": E, "nu": nu, "ratio": _ratio(E, nu),
                         "ratio_expected_r_max": _ratio(E, nu_bar)})
    return rows


def stochastic_reward_tightness(gammas=(0.5, 0.9), configs=CONFIGS, rng=0, n_policies: int = 2,
                                shapes=((2, 2, None), (3, 2, 2))) -> list[dict]:
    r"""Part 2: the largest :math:`\mathbb{E}\|g\|^2/\nu` over :math:`R\in[-1,1]^{S\times A\times S}`
    (exact, at a vertex of the box) against the largest over rewards constant in :math:`s'`, on
    small kernels ``(S, A, branching)`` with a uniform and random policies."""
    gen = np.random.default_rng(rng)
    rows = []
    for (S, A, b), g in itertools.product(shapes, gammas):
        mdp = random_mdp(S, A, gamma=g, branching=b, rng=int(gen.integers(2 ** 31)))
        thetas = [np.zeros((S, A))] + [gen.standard_normal((S, A)) for _ in range(n_policies - 1)]
        for k, theta in enumerate(thetas):
            pol = SoftmaxPolicy(theta)
            G2, _ = els_constants(pol)
            for est, alpha in configs:
                M, support = transition_reward_quadratic_form(mdp, pol, est, alpha)
                nu1 = bound_value(est, g, alpha, G2, 1.0)          # r_max = 1 at a vertex
                z, v = best_reward_vertex(M, rng=gen)
                B = _pair_embedding(support, S, A)
                _, v_pair = best_reward_vertex(B.T @ M @ B, rng=gen)
                a = alpha if est.startswith("alpha_") else None
                rows.append({"part": "tightness", "instance": f"{S}x{A}{'' if b is None else f'_b{b}'}"
                             f"(g={g}, policy {k})", "estimator": est, "alpha": alpha, "gamma": g,
                             "ratio": _ratio(v, nu1), "ratio_pair_rewards": _ratio(v_pair, nu1),
                             "proof_chain_bound": float(proof_chain_ratio_bound(est, g, a)),
                             "support_size": int(support.size)})
    return rows


def _summary(rows, key):
    worst = max(rows, key=lambda r: r[key])
    return float(worst[key]), f"{worst['estimator']} on {worst['instance']}"


def stochastic_reward_check(rng=0, quick: bool = True, rtol: float = DEFAULT_RTOL) -> CheckResult:
    r"""Do the :math:`\nu` bounds of eq. (29) hold for bounded stochastic rewards :math:`R(s,a,s')`?

    Parameters
    ----------
    rng : seed of the random instances, policies and vertex searches.
    quick : bool
        Fewer instances (the full run adds discounts 0 and 0.99 and larger kernels).
    rtol : float
        Relative tolerance of ``E||g||^2 <= nu`` (rounding of the exact solves, see
        :data:`upg_theory.checks.bound_check.DEFAULT_RTOL`).

    Returns
    -------
    CheckResult
        ``holds`` if every ratio with ``r_max = max|R|`` is at most ``1 + rtol`` (suite and
        tightness search), ``violated`` otherwise; the numbers include the largest ratios, the
        pair-reward supremum on the same kernels, and the largest ratio with the expected rewards'
        ``r_max`` (above 1: that constant is not a valid substitute).
    """
    seeds = np.random.SeedSequence(rng if isinstance(rng, int) else None).spawn(2)
    suite = stochastic_reward_ratios(stochastic_reward_instances(np.random.default_rng(seeds[0]),
                                                                 quick))
    tight = stochastic_reward_tightness(gammas=(0.5, 0.9) if quick else (0.1, 0.5, 0.9),
                                        rng=np.random.default_rng(seeds[1]),
                                        n_policies=2 if quick else 3)
    max_suite, where_suite = _summary(suite, "ratio")
    max_tight, where_tight = _summary(tight, "ratio")
    max_bar, where_bar = _summary(suite, "ratio_expected_r_max")
    gain = max(r["ratio"] - r["ratio_pair_rewards"] for r in tight)
    excess_chain = max(r["ratio"] - r["proof_chain_bound"] for r in tight)
    ok = max(max_suite, max_tight) <= 1.0 + rtol and excess_chain <= rtol
    verdict = HOLDS if ok else VIOLATED
    gain_txt = (f"on these kernels and policies stochastic rewards did not raise the supremum over "
                f"deterministic rewards (difference {max(gain, 0.0):.1g})" if gain <= 1e-9 else
                f"stochastic rewards raise the supremum over deterministic rewards on the same "
                f"kernel and policy by up to {gain:.3g}")
    bar_txt = "infinite" if not np.isfinite(max_bar) else f"{max_bar:.3g}"
    detail = (
        f"eq. (29) {'holds' if ok else 'FAILS'} for rewards on transitions with r_max = max|R(s,a,s')|: "
        f"largest E||g||^2/nu {max_suite:.4f} on {len(suite)} suite-like cases ({where_suite}) and "
        f"{max_tight:.4f} in the exact search over R in [-1,1]^(SxAxS) ({where_tight}; "
        f"never above the proof-chain bound, by at most {excess_chain:.2g}; {gain_txt}). The proof of Theorem 8 uses the rewards only through Cauchy-Schwarz and "
        f"|r_t| <= r_max, both pathwise (33, 37, 39, 43), so it covers bounded stochastic rewards; "
        f"with r_max of the expected rewards instead the ratio reaches {bar_txt} ({where_bar}): "
        f"that constant is not valid.")
    numbers = {"max_ratio_suite": max_suite, "max_ratio_search": max_tight,
               "max_gain_over_pair_rewards": float(gain),
               "max_excess_over_proof_chain": float(excess_chain),
               "max_ratio_with_expected_reward_r_max": max_bar,
               "n_suite_cases": len(suite), "n_search_cases": len(tight), "rtol": rtol}
    inputs = {"quick": bool(quick), "configs": [list(c) for c in CONFIGS],
              "coin_mdp": describe_mdp(coin_mdp(0.9))}
    return CheckResult(name="stochastic_rewards_nu_bound", inputs=inputs, numbers=numbers,
                       verdict=verdict, detail=detail, rows=tuple(suite + tight))
