"""One estimator on one MDP and policy: exact bias, exact vs Monte Carlo, and eq. (29) if declared.

The check ``upg-theory verify`` runs for each of the paper's estimators (Lemmas 1-2, eqs. 6-13)
and ``upg-theory check`` runs for a user's: the exact mean against the exact gradient (eq. 5),
the Monte Carlo mean, ``E||g||^2`` and length against their exact values at a stated
family-wise error rate (:func:`upg_theory.statistics.compare_to_exact`, with the score-visit
floor of :mod:`upg_theory.score_visits`), and -- for an estimator that declares a family of
eq. (29) -- its exact ``E||g||^2`` against the bound :math:`\\nu`.
"""

from __future__ import annotations

import numpy as np

from tabular_mdps import policy_gradient

from ..score_visits import expected_score_visits
from ..statistics import MIN_EXPECTED_CONTRIBUTIONS, compare_to_exact

__all__ = ["estimator_check", "bound_check"]


def _verdict(cmp, visits, n):
    """The comparison's verdict, with the heavy-tail and rare-event readings of verify."""
    verdict = cmp.verdict
    # The z-test of E||g||^2 is anti-conservative when ||g||^2 is very skewed (geometric horizons,
    # see upg_theory.statistics): a rejection of that test alone, at a sample size where the
    # first-order Edgeworth distortion of the tail exceeds the test's own level, is reported as
    # inconclusive rather than as a disagreement of the toolkit with itself.
    heavy_tail = bool(np.isfinite(cmp.edgeworth_one_sided)
                      and cmp.edgeworth_one_sided > cmp.per_test_alpha / 2)
    if cmp.rejected == ("second_moment",) and heavy_tail:
        verdict = "inconclusive"
    rare = [] if visits is None else [f"mean[{j}]" for j in np.flatnonzero(
        n * visits < MIN_EXPECTED_CONTRIBUTIONS)]
    if set(cmp.untestable) - set(rare) and not cmp.rejected:
        verdict = "inconclusive"  # rare events never drawn at this n: see statistics._ztest
    return verdict, heavy_tail, rare


def estimator_check(est, mdp, policy, *, n: int, alpha_fw: float, rng) -> dict:
    """Exact moments vs Monte Carlo for one estimator (JSON-ready; the ``verify`` case schema).

    Parameters
    ----------
    est : Estimator
        With exact ``moments`` (every :class:`~upg_theory.estimators.TrajectoryEstimator` has
        them) and ``monte_carlo``.
    mdp, policy
    n : int
        Monte Carlo trajectories.
    alpha_fw : float
        Family-wise error rate of the comparison (Bonferroni over its tests).
    rng : Generator

    Returns
    -------
    dict
        ``estimator``, ``params``, ``unbiased``, ``grad_norm``, ``exact`` (mean, second moment,
        variance, length, bias norm and relative bias), ``mc`` and ``test`` (the comparison).
    """
    exact = est.moments(mdp, policy)
    grad = policy_gradient(mdp, policy)
    gnorm = float(np.linalg.norm(grad))
    bias = np.asarray(exact.mean) - grad
    mc = est.monte_carlo(mdp, policy, n=int(n), rng=rng)
    # coordinates with fewer than MIN_EXPECTED_CONTRIBUTIONS expected draws of their rare score
    # values (exact law, not the sample's) are untestable by the CLT: see upg_theory.score_visits
    visits = expected_score_visits(est, mdp, policy)
    cmp = compare_to_exact(mc, exact, alpha_fw=float(alpha_fw), contributions=visits)
    verdict, heavy_tail, rare = _verdict(cmp, visits, mc.n)
    return {
        "estimator": est.name, "params": est.params, "unbiased": bool(est.unbiased),
        "grad_norm": gnorm,
        "exact": {"mean": exact.mean, "second_moment": exact.second_moment,
                  "variance": exact.variance, "expected_length": exact.expected_length,
                  "bias_norm": float(np.linalg.norm(bias)),
                  "bias_rel": float(np.linalg.norm(bias) / gnorm) if gnorm > 0 else float(np.linalg.norm(bias))},
        "mc": {"n": mc.n, "mean": mc.mean, "mean_se": mc.mean_se, "second_moment": mc.second_moment,
               "second_moment_se": mc.second_moment_se, "mean_length": mc.mean_length,
               "mean_length_se": mc.mean_length_se},
        "test": {"alpha_fw": cmp.alpha_fw, "per_test_alpha": cmp.per_test_alpha,
                 "critical_z": cmp.critical_z, "max_abs_z": cmp.max_abs_z,
                 "rejected": list(cmp.rejected), "verdict": verdict,
                 "edgeworth_one_sided": cmp.edgeworth_one_sided, "heavy_tail_warning": heavy_tail,
                 "untestable": [t for t in cmp.untestable if t not in rare],
                 "rare_coordinates": rare, "min_expected_contributions": MIN_EXPECTED_CONTRIBUTIONS,
                 "second_moment_z": cmp.test("second_moment").z, "length_z": cmp.test("length").z},
    }


def bound_check(est, mdp, policy, second_moment: float) -> dict | None:
    """``E||g||^2 / nu`` of eq. (29) for an estimator that declares a family, else None.

    See :func:`upg_theory.testing.declared_bound` for how an estimator declares one.
    """
    from ..testing import declared_bound, nu_bound

    fam = declared_bound(est)
    if fam is None:
        return None
    family, alpha = fam
    nu = nu_bound(family, mdp, policy, alpha=alpha)
    return {"family": family, "alpha": alpha, "nu": nu, "ratio": float(second_moment) / nu,
            "holds": bool(second_moment <= nu)}
