r"""Test your own policy-gradient estimator: assertions with exact answers and stated error rates.

An estimator here is anything with the interface of :class:`upg_theory.estimators.Estimator`:
``monte_carlo(mdp, policy, n, rng)`` and, where they exist, exact ``moments(mdp, policy)`` -- every
:class:`~upg_theory.estimators.TrajectoryEstimator` built from a
:class:`~upg_theory.sampling.TrajectoryRule` has them (:func:`upg_theory.exact_moments.rule_moments`).

* :func:`assert_unbiased` -- ``E[g] = grad J`` (eq. 5): exactly (bias norm against a stated
  rounding tolerance) when exact moments exist, else by Monte Carlo z-tests at a stated
  family-wise error rate, with the smallest bias the test detects reported;
* :func:`assert_second_moment_below` -- ``E||g||^2 <= bound``, exactly or by a one-sided test;
* :func:`nu_bound` -- the paper's bound :math:`\nu` of eq. (29) at an MDP and a policy.

Hypothesis strategies (random MDPs and policies, edges included) are in
:mod:`upg_theory.testing.strategies` (needs hypothesis: ``pip install 'upg-theory[testing]'``).

Examples
--------
>>> import numpy as np
>>> from tabular_mdps import SoftmaxPolicy, evaluate, random_mdp
>>> from upg_theory.estimators import TrajectoryEstimator
>>> from upg_theory.sampling import GeometricHorizon, TrajectoryRule
>>> from upg_theory.testing import assert_unbiased
>>> mine = TrajectoryEstimator("ugpomdp_v", lambda mdp: TrajectoryRule(
...     "tail", 1.0, GeometricHorizon(1 - mdp.gamma),
...     baseline=lambda mdp, pol: evaluate(mdp, pol).V))
>>> mdp = random_mdp(4, 2, gamma=0.9, rng=0)
>>> report = assert_unbiased(mine, mdp, SoftmaxPolicy(np.zeros((4, 2))))
>>> report.method
'exact'
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tabular_mdps import els_constants, policy_gradient

from ..distributions import norm_isf

__all__ = ["assert_unbiased", "assert_second_moment_below", "nu_bound", "declared_bound",
           "Verdict", "EXACT_RTOL", "DEFAULT_N", "POWER"]

#: Relative tolerance of the exact checks, on the natural scale
#: ``max(||grad J||, r_max max_x ||psi_x|| / (1 - gamma)^2)`` of a gradient estimate's mean. The
#: exact moments come from linear solves whose relative error is at most about
#: ``(1+gamma)/(1-gamma) * 2.2e-16`` (4.4e-14 at gamma = 0.99, 4.4e-10 at the largest accepted
#: gamma, :data:`tabular_mdps.model.SOLVE_ERROR_MAX`); 1e-8 is above that everywhere and far below
#: the bias of any estimator that is not unbiased (a truncated GPOMDP's is ~1e-2, a horizon with
#: 0.995 gamma for gamma ~1e-3 of that scale).
EXACT_RTOL = 1e-8

#: Monte Carlo sample size of :func:`assert_unbiased` when no exact moments exist and ``n`` is None.
DEFAULT_N = 200_000

#: Power at which the smallest detectable bias is reported.
POWER = 0.8


@dataclass(frozen=True)
class Verdict:
    """What an assertion established (returned when it passes; its text is the failure message).

    Attributes
    ----------
    method : {"exact", "monte carlo"}
    passed : bool
    statistic : float
        Exact: the bias norm (or ``E||g||^2``). Monte Carlo: the largest ``|z|`` (or ``z``).
    threshold : float
        The tolerance (exact) or the critical value (Monte Carlo) the statistic was held to.
    detail : str
        One paragraph: the worst coordinate, its exact and estimated values, and, for Monte
        Carlo, the smallest bias detectable at this ``n`` with probability :data:`POWER`.
    """

    method: str
    passed: bool
    statistic: float
    threshold: float
    detail: str


def _scale(mdp, policy) -> float:
    psi2 = np.einsum("sad,sad->sa", *(2 * [np.asarray(policy.scores, dtype=np.float64)]))
    return float(mdp.r_max * math.sqrt(float(psi2.max())) / (1.0 - mdp.gamma) ** 2)


def _exact_moments(estimator, mdp, policy):
    """The estimator's exact moments, or None if it has none."""
    try:
        return estimator.moments(mdp, policy)
    except NotImplementedError:
        return None


def _exact_unbiased(estimator, mdp, policy, mom) -> Verdict:
    G = np.asarray(mom.gradient if mom.gradient is not None else policy_gradient(mdp, policy))
    bias = np.asarray(mom.mean, dtype=np.float64) - G
    tol = EXACT_RTOL * max(float(np.linalg.norm(G)), _scale(mdp, policy))
    j = int(np.argmax(np.abs(bias)))
    norm = float(np.linalg.norm(bias))
    rel = norm / max(float(np.linalg.norm(G)), 1e-300)
    detail = (f"{_name(estimator)}: exact ||E g - grad J|| = {norm:.3e} (relative {rel:.3e}), "
              f"tolerance {tol:.3e} (EXACT_RTOL = {EXACT_RTOL:g} of the gradient's scale); worst "
              f"coordinate {j}: E g = {mom.mean[j]:.10g}, grad J = {G[j]:.10g}")
    return Verdict("exact", norm <= tol, norm, tol, detail)


def _name(estimator) -> str:
    return f"estimator {getattr(estimator, 'name', type(estimator).__name__)!r}"


def _contributions(estimator, mdp, policy):
    """Exact expected minority-score draws per coordinate (None without a trajectory rule)."""
    from ..score_visits import expected_score_visits

    try:
        return expected_score_visits(estimator, mdp, policy)
    except (ValueError, NotImplementedError):
        return None


def _mc_unbiased(estimator, mdp, policy, n: int, fwer: float, rng) -> Verdict:
    from ..statistics import MIN_EXPECTED_CONTRIBUTIONS, compare_to_exact

    G = policy_gradient(mdp, policy)
    mc = estimator.monte_carlo(mdp, policy, n, rng=rng)
    contrib = _contributions(estimator, mdp, policy)
    cmp = compare_to_exact(mc, None, fwer, mean=G, check=("mean",), contributions=contrib)
    tested = [t for t in cmp.tests if not math.isnan(t.z)]
    if not tested:
        best = float(np.max(contrib)) if contrib is not None and np.max(contrib) > 0 else 0.0
        need = math.ceil(MIN_EXPECTED_CONTRIBUTIONS / best) if best > 0 else math.inf
        return Verdict("monte carlo", False, math.nan, cmp.critical_z,
                       f"{_name(estimator)}: no coordinate is testable at n = {n} (every one rests "
                       f"on fewer than 1000 expected draws of its rare score values); use exact "
                       f"moments or n >= {need}")
    worst = max(tested, key=lambda t: abs(t.z))
    z_power = norm_isf(1.0 - POWER)
    detect = (cmp.critical_z + z_power) * np.array([t.se for t in tested])
    detail = (f"{_name(estimator)}: Monte Carlo, n = {n}, FWER {fwer:g} over {len(cmp.tests)} "
              f"coordinates (Bonferroni, |z| <= {cmp.critical_z:.3f}); worst {worst.name}: sampled "
              f"{worst.estimate:.6g} +- {worst.se:.2g}, grad J = {worst.expected:.6g}, "
              f"z = {worst.z:.2f}; the smallest bias detected with probability {POWER:g} is "
              f"{detect.min():.3g} to {detect.max():.3g} per coordinate "
              f"({len(cmp.tests) - len(tested)} coordinates untestable at this n)")
    return Verdict("monte carlo", not cmp.reject, float(abs(worst.z)), cmp.critical_z, detail)


def assert_unbiased(estimator, mdp, policy, *, n: int | None = None, fwer: float = 1e-3,
                    rng=0) -> Verdict:
    """Assert ``E[g] = grad J`` (eq. 5; Lemmas 1-2 for the paper's estimators).

    Parameters
    ----------
    estimator : Estimator
    mdp : FiniteMDP
    policy : SoftmaxPolicy or LogLinearPolicy
    n : int, optional
        None: exact, from ``estimator.moments`` (every rule has them), falling back to Monte
        Carlo with :data:`DEFAULT_N` trajectories only when there are none. An integer: Monte
        Carlo with ``n`` trajectories (this tests the sampler itself, not only its rule).
    fwer : float
        Family-wise error rate of the Monte Carlo z-tests (Bonferroni over the coordinates):
        a correct estimator fails with probability at most ``fwer``. Coordinates whose sample
        mean rests on fewer than 1000 expected draws of a rare score value are not tested
        (:func:`upg_theory.score_visits.expected_score_visits`), so that near-deterministic
        policies do not fail correct estimators.
    rng : seed
        Seed of the Monte Carlo run (deterministic by default).

    Returns
    -------
    Verdict
        When the assertion holds.

    Raises
    ------
    AssertionError
        With the verdict's detail: the worst coordinate, its exact (or sampled) value and
        ``grad J``, and for Monte Carlo the smallest bias this ``n`` detects (its power).
    """
    mom = _exact_moments(estimator, mdp, policy) if n is None else None
    if mom is not None:
        v = _exact_unbiased(estimator, mdp, policy, mom)
    else:
        v = _mc_unbiased(estimator, mdp, policy, DEFAULT_N if n is None else int(n), fwer, rng)
    if not v.passed:
        raise AssertionError(v.detail)
    return v


def assert_second_moment_below(estimator, mdp, policy, bound: float, *, n: int | None = None,
                               fwer: float = 1e-3, rng=0) -> Verdict:
    """Assert ``E||g||^2 <= bound`` (e.g. ``bound = nu_bound(...)``, eq. 29).

    Exact (``E||g||^2 <= bound (1 + EXACT_RTOL)``) when exact moments exist and ``n`` is None;
    otherwise a one-sided z-test that rejects when the sample mean of ``||g_i||^2`` exceeds
    ``bound`` by more than ``norm_isf(fwer)`` standard errors. Heavy tails make that test
    anti-conservative below ``n ~ 1e5`` for geometric horizons (:mod:`upg_theory.statistics`).

    Raises
    ------
    AssertionError
        With ``E||g||^2``, the bound and their ratio.
    """
    bound = float(bound)
    if not math.isfinite(bound) or bound < 0:
        raise ValueError(f"bound is {bound!r}, expected a finite number >= 0")
    mom = _exact_moments(estimator, mdp, policy) if n is None else None
    if mom is not None:
        m2 = float(mom.second_moment)
        ok = m2 <= bound * (1.0 + EXACT_RTOL)
        v = Verdict("exact", ok, m2, bound, f"{_name(estimator)}: exact E||g||^2 = {m2:.6g}, "
                    f"bound {bound:.6g}, ratio {m2 / bound if bound else math.inf:.6g}")
    else:
        n = DEFAULT_N if n is None else int(n)
        mc = estimator.monte_carlo(mdp, policy, n, rng=rng)
        zc = norm_isf(fwer)
        z = (mc.second_moment - bound) / mc.second_moment_se if mc.second_moment_se > 0 else \
            (math.inf if mc.second_moment > bound else -math.inf)
        v = Verdict("monte carlo", z <= zc, float(z), zc,
                    f"{_name(estimator)}: Monte Carlo E||g||^2 = {mc.second_moment:.6g} +- "
                    f"{mc.second_moment_se:.2g} (n = {n}), bound {bound:.6g}, one-sided z = "
                    f"{z:.2f} (critical {zc:.3f} at error rate {fwer:g})")
    if not v.passed:
        raise AssertionError(v.detail)
    return v


#: The estimator families eq. (29) bounds, by registry name.
_FAMILIES = ("ugpomdp", "qpgt", "alpha_ugpomdp", "alpha_qpgt", "rpg")


def declared_bound(estimator):
    """``(family, alpha)`` of eq. (29) that bounds ``estimator``, or None.

    The paper's estimators (:func:`upg_theory.estimators.make`) declare themselves by name; any
    other estimator declares a family with an attribute ``nu_family = ("alpha_ugpomdp", 0.5)``.
    """
    fam = getattr(estimator, "nu_family", None)
    if fam is not None:
        name, alpha = fam
        return str(name), alpha
    name = getattr(estimator, "name", None)
    if name in _FAMILIES:
        return name, getattr(estimator, "params", {}).get("alpha")
    return None


def nu_bound(family: str, mdp, policy, alpha: float | None = None) -> float:
    r"""The bound :math:`\nu` of eq. (29) (Theorems 6/8) at this MDP and policy.

    :math:`G^2` is the smallest constant of Assumption 5 at the policy
    (:func:`tabular_mdps.els_constants`) and :math:`r_{\max}` the MDP's.

    Parameters
    ----------
    family : {"ugpomdp", "qpgt", "alpha_ugpomdp", "alpha_qpgt", "rpg"}
    alpha : float, optional
        Required for the ``alpha_*`` families.
    """
    from ..bounds import nu

    G2, _ = els_constants(policy)
    return float(nu(family, mdp.gamma, alpha=alpha, G2=G2, r_max=mdp.r_max))
