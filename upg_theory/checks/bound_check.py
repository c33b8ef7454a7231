r"""Check 1: the single-trajectory second-moment bounds :math:`\mathbb{E}\|g(\tau\mid\theta)\|^2 \le \nu` (eq. 29).

For one MDP, one tabular softmax policy and one geometric-horizon estimator (UGPOMDP, Q-PGT,
:math:`\alpha`-UGPOMDP, :math:`\alpha`-QPGT, RPG) the check compares

* the exact :math:`\mathbb{E}\|g\|^2` (:mod:`upg_theory.exact_moments`, linear solves) with
  :math:`\nu` of eq. (29), evaluated with :math:`G^2` of Assumption 5 *at this policy*
  (:func:`tabular_mdps.els_constants`) and :math:`r_{\max}` of the MDP -- the proof of Theorem 8
  only uses :math:`\mathbb{E}_{a\sim\pi(\cdot|s)}\|\nabla\log\pi(a|s)\|^2 \le G^2` at the policy
  itself, so the bound must hold with these local constants;
* a Monte Carlo estimate of :math:`\mathbb{E}\|g\|^2` from the sampler (a two-sided normal
  interval at a stated level, from the streaming standard error) with the same :math:`\nu`, and
  with the exact value (the interval must cover it).

The tightness ratio :math:`\mathbb{E}\|g\|^2/\nu` is reported; a ratio above 1 contradicts the paper.
"""

from __future__ import annotations

import numpy as np

from tabular_mdps import els_constants

from .. import bounds
from ._exact import exact_moments
from .instances import Instance, default_instances
from ..statistics import compare_to_exact
from .result import (HOLDS, INCONCLUSIVE, MC_DISAGREES, VIOLATED, CheckResult, combine_verdicts, describe_mdp,
                     interval_verdict)

__all__ = [
    "GEOMETRIC_ESTIMATORS",
    "DEFAULT_ALPHAS",
    "DEFAULT_RTOL",
    "RARE_COUNT",
    "estimator_configs",
    "make_estimator",
    "bound_value",
    "second_moment_check",
    "second_moment_suite",
]

#: Estimators with a bound in eq. (29) (all have geometric horizons).
GEOMETRIC_ESTIMATORS = tuple(bounds.ESTIMATORS)
#: Default alpha grid of the alpha_* estimators.
DEFAULT_ALPHAS = (0.0, 0.25, 0.5, 0.75, 0.9)
#: Relative tolerance of ``E||g||^2 <= nu``: the exact second moments come from a few LU solves
#: of matrices with condition number ~ 1/(1-gamma)^2 <= 1e4 (gamma <= 0.99), i.e. relative
#: errors ~ 1e-12; the bound is attained exactly on some instances (ratio 1 up to rounding), so
#: the tolerance must exceed rounding but stay far below any meaningful violation.
DEFAULT_RTOL = 1e-9
#: Minimum expected number of draws of the rarest action for a Monte Carlo interval to be trusted.
RARE_COUNT = 30.0


def estimator_configs(estimators=GEOMETRIC_ESTIMATORS, alphas=DEFAULT_ALPHAS) -> list[tuple[str, float | None]]:
    """``(name, alpha)`` pairs: each ``alpha_*`` estimator with every alpha of the grid, the others once.

    Parameters
    ----------
    estimators : sequence of str
        Names from :data:`GEOMETRIC_ESTIMATORS`.
    alphas : sequence of float
        Alpha grid in [0, 1).

    Returns
    -------
    list of (str, float or None)
    """
    out = []
    for name in estimators:
        if name not in GEOMETRIC_ESTIMATORS:
            raise ValueError(f"estimators must be among {', '.join(GEOMETRIC_ESTIMATORS)}; got {name!r}")
        if name.startswith("alpha_"):
            for a in alphas:
                a = float(a)
                if not 0.0 <= a < 1.0:
                    raise ValueError(f"alpha must lie in [0, 1); got {a!r}")
                out.append((name, a))
        else:
            out.append((name, None))
    return out


def make_estimator(name: str, alpha=None):
    """The estimator object for ``(name, alpha)`` (``alpha`` only passed to the ``alpha_*`` names)."""
    from .. import estimators

    if name.startswith("alpha_"):
        if alpha is None:
            raise ValueError(f"alpha is required for {name!r}")
        return estimators.make(name, alpha=float(alpha))
    if alpha is not None and name != "rpg" and float(alpha) != 0.0:
        raise ValueError(f"alpha is not a parameter of {name!r}")
    return estimators.make(name)


def bound_value(name: str, gamma: float, alpha=None, G2: float = 1.0, r_max: float = 1.0,
                form: str = "printed") -> float:
    """:math:`\\nu` of eq. (29) for a configuration (:func:`upg_theory.bounds.nu`, ``alpha`` only for alpha_*)."""
    a = alpha if name.startswith("alpha_") else None
    return float(bounds.nu(name, gamma, alpha=a, G2=G2, r_max=r_max, form=form))


def _ratio(value, bound):
    if bound > 0:
        return float(value / bound)
    return 0.0 if value <= 0 else float("inf")


def second_moment_check(mdp, policy, estimator: str, alpha=None, *, n_mc: int = 0, rng=None,
                        level: float = 0.999, form: str = "printed", bound_scale: float = 1.0,
                        rtol: float = DEFAULT_RTOL, chunk_size=None, exact=None,
                        rare_count: float = RARE_COUNT) -> CheckResult:
    r"""Exact and Monte Carlo :math:`\mathbb{E}\|g\|^2` against :math:`\nu` of eq. (29) for one configuration.

    Parameters
    ----------
    mdp : tabular_mdps.FiniteMDP
    policy : tabular_mdps.SoftmaxPolicy or LogLinearPolicy
    estimator : str
        One of :data:`GEOMETRIC_ESTIMATORS`.
    alpha : float, optional
        For ``alpha_ugpomdp`` / ``alpha_qpgt`` (required there).
    n_mc : int, default 0
        Monte Carlo trajectories (0: exact comparison only).
    rng : None, int or Generator
        Seed of the Monte Carlo run.
    level : float, default 0.999
        Confidence level of the two-sided normal interval of the Monte Carlo second moment.
    form : {"printed", "unrelaxed"}
        Form of eq. (29) (see :func:`upg_theory.bounds.nu`).
    bound_scale : float, default 1
        Multiplies :math:`\nu` (values below 1 give a deliberately wrong bound, for power checks).
    rtol : float
        Relative rounding tolerance of the exact comparison.
    chunk_size : int, optional
        Passed to the sampler (results do not depend on it).
    exact : Moments, optional
        Precomputed exact moments of this configuration (skips the solve).
    rare_count : float
        The Monte Carlo interval is trusted only if ``n_mc * min pi(a|s) >= rare_count``: with
        fewer expected draws of the rarest action its contribution to :math:`E\|g\|^2` may be
        missed entirely, and a missed exact value is then reported ``inconclusive``.

    Returns
    -------
    CheckResult
        ``numbers``: ``exact_second_moment``, ``nu``, ``ratio``, ``G2``, ``r_max``,
        ``expected_length``, ``exact_verdict`` and, with ``n_mc > 0``, ``mc_second_moment``,
        ``mc_se``, ``ci_low``, ``ci_high``, ``level``, ``mc_verdict``, ``mc_covers_exact`` (the
        z-test of :func:`upg_theory.statistics.compare_to_exact` at level ``1 - level``),
        ``mc_reliable``.  ``verdict``: ``violated`` if the exact value exceeds the bound, else
        ``mc_disagrees`` if the Monte Carlo interval misses the exact value (``inconclusive`` if
        rare actions make the interval unreliable), else ``holds``.
    """
    if not (np.isfinite(bound_scale) and bound_scale > 0):
        raise ValueError(f"bound_scale must be a positive number; got {bound_scale!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1); got {level!r}")
    G2, _ = els_constants(policy)
    r_max = mdp.r_max
    nu = bound_value(estimator, mdp.gamma, alpha, G2, r_max, form) * bound_scale
    mom = exact_moments(estimator, mdp, policy, alpha) if exact is None else exact
    E = float(mom.second_moment)
    ratio = _ratio(E, nu)
    exact_verdict = HOLDS if E <= nu * (1.0 + rtol) else VIOLATED
    numbers = {"exact_second_moment": E, "nu": nu, "ratio": ratio, "G2": float(G2), "r_max": r_max,
               "expected_length": float(mom.expected_length), "exact_verdict": exact_verdict}
    verdict = exact_verdict
    detail = f"exact E||g||^2 = {E:.6g}, nu = {nu:.6g}, ratio {ratio:.4g}"
    if n_mc:
        if int(n_mc) != n_mc or n_mc < 2:
            raise ValueError(f"n_mc must be 0 or an integer >= 2; got {n_mc!r}")
        mc = make_estimator(estimator, alpha).monte_carlo(mdp, policy, int(n_mc), rng=rng,
                                                          chunk_size=chunk_size)
        # coverage of the exact value: the project's z-test of the second moment at 1 - level
        cmp = compare_to_exact(mc, mom, alpha_fw=1.0 - level, check=("second_moment",))
        z = cmp.critical_z
        est_sm, se = float(mc.second_moment), float(mc.second_moment_se)
        lo, hi = est_sm - z * se, est_sm + z * se
        covers = not cmp.reject
        mc_verdict = interval_verdict(lo, hi, nu)
        p_min = float(np.min(policy.probs))
        reliable = bool(n_mc * p_min >= rare_count)
        numbers.update({"mc_second_moment": est_sm, "mc_se": se, "ci_low": lo, "ci_high": hi,
                        "level": float(level), "z": z, "mc_n": int(mc.n),
                        "mc_mean_length": float(mc.mean_length), "mc_verdict": mc_verdict,
                        "mc_covers_exact": covers, "mc_z_score": float(cmp.tests[0].z),
                        "mc_skewness": cmp.second_moment_skewness,
                        "mc_edgeworth_one_sided": cmp.edgeworth_one_sided,
                        "min_action_probability": p_min, "mc_reliable": reliable})
        detail += (f"; Monte Carlo {est_sm:.6g} in [{lo:.6g}, {hi:.6g}] ({100 * level:g}% normal "
                   f"interval, n = {mc.n}): {mc_verdict} vs nu, "
                   + ("covers" if covers else "misses") + " the exact value")
        if exact_verdict == HOLDS and not covers:
            if reliable:
                verdict = MC_DISAGREES
            else:
                verdict = INCONCLUSIVE
                detail += (f" (but n * min pi = {n_mc * p_min:.3g} < {rare_count:g}: rare actions are "
                           "unlikely to be sampled, so the normal interval is not trustworthy)")
    return CheckResult(
        name="second_moment_bound",
        inputs={"mdp": describe_mdp(mdp), "estimator": estimator,
                "alpha": None if alpha is None else float(alpha), "form": form,
                "bound_scale": float(bound_scale), "n_mc": int(n_mc), "rtol": float(rtol)},
        numbers=numbers, verdict=verdict, detail=detail)


def _as_instance(k, inst):
    if isinstance(inst, Instance):
        return inst.name, inst.mdp, inst.policy
    mdp, pol = inst
    return f"instance{k}", mdp, pol


def second_moment_suite(instances=None, *, estimators=GEOMETRIC_ESTIMATORS, alphas=DEFAULT_ALPHAS,
                        n_mc: int = 0, rng=None, fwer: float = 1e-3, form: str = "printed",
                        bound_scale: float = 1.0, mc_max_length: float = 50.0,
                        rtol: float = DEFAULT_RTOL, quick: bool = True) -> CheckResult:
    r"""Check 1 over a suite of MDPs and policies, for every estimator and alpha of the grid.

    Monte Carlo intervals (when ``n_mc > 0``) are run only for configurations whose exact expected
    trajectory length is at most ``mc_max_length`` (cost control) and whose rarest action is
    expected at least :data:`RARE_COUNT` times in ``n_mc`` draws; their individual level is
    ``1 - fwer / n_intervals`` (Bonferroni), so that the probability that *any* interval misses
    its exact value is at most ``fwer`` (up to the normal approximation).

    Parameters
    ----------
    instances : list of Instance or (mdp, policy) pairs, optional
        Default :func:`~upg_theory.checks.instances.default_instances` (random MDPs including
        near-deterministic policies with logit scale 5-10 and gamma up to 0.99, plus structured
        instances).
    estimators, alphas
        See :func:`estimator_configs`.
    n_mc : int
        Monte Carlo trajectories per eligible configuration.
    rng : None, int or Generator
        Seeds the instances (when defaulted) and the Monte Carlo runs (one spawned stream each).
    fwer : float
        Family-wise error rate of all Monte Carlo intervals together.
    form, bound_scale, rtol
        As in :func:`second_moment_check`.
    mc_max_length : float
        Largest exact expected length for which Monte Carlo is run.
    quick : bool
        Size of the default instance suite.

    Returns
    -------
    CheckResult
        ``rows``: one per (instance, estimator, alpha); ``numbers``: worst ratio overall and per
        estimator, counts of each verdict, the per-interval level.
    """
    if not 0.0 < fwer < 1.0:
        raise ValueError(f"fwer must lie in (0, 1); got {fwer!r}")
    rng = np.random.default_rng(rng)
    if instances is None:
        instances = default_instances(rng=rng, quick=quick)
    configs = estimator_configs(estimators, alphas)
    cases = []
    for k, inst in enumerate(instances):
        name, mdp, pol = _as_instance(k, inst)
        for est_name, a in configs:
            mom = exact_moments(est_name, mdp, pol, a)
            cases.append((name, mdp, pol, est_name, a, mom))
    mc_cases = [i for i, c in enumerate(cases)
                if n_mc and c[5].expected_length <= mc_max_length and n_mc * np.min(c[2].probs) >= RARE_COUNT]
    level = 1.0 - fwer / max(len(mc_cases), 1)
    streams = dict(zip(mc_cases, rng.spawn(len(mc_cases)))) if mc_cases else {}
    rows, verdicts = [], []
    for i, (name, mdp, pol, est_name, a, mom) in enumerate(cases):
        res = second_moment_check(mdp, pol, est_name, a, n_mc=n_mc if i in streams else 0,
                                  rng=streams.get(i), level=level, form=form, bound_scale=bound_scale,
                                  rtol=rtol, exact=mom)
        verdicts.append(res.verdict)
        rows.append({"instance": name, "estimator": est_name, "alpha": a, "gamma": mdp.gamma,
                     "n_states": mdp.n_states, "n_actions": mdp.n_actions, **res.numbers,
                     "verdict": res.verdict})
    worst = max(rows, key=lambda r: r["ratio"]) if rows else None
    per_est = {}
    for r in rows:
        key = r["estimator"]
        if key not in per_est or r["ratio"] > per_est[key]["ratio"]:
            per_est[key] = {"ratio": r["ratio"], "instance": r["instance"], "alpha": r["alpha"]}
    counts = {v: verdicts.count(v) for v in sorted(set(verdicts))}
    mc_rows = [r for r in rows if "mc_covers_exact" in r]
    return CheckResult(
        name="second_moment_suite",
        inputs={"n_instances": len(instances), "estimators": list(estimators), "alphas": list(alphas),
                "n_mc": int(n_mc), "fwer": float(fwer), "form": form, "bound_scale": float(bound_scale),
                "mc_max_length": float(mc_max_length), "rtol": float(rtol)},
        numbers={"n_checked": len(rows), "worst_ratio": worst["ratio"] if worst else None,
                 "worst_case": ({"instance": worst["instance"], "estimator": worst["estimator"],
                                 "alpha": worst["alpha"]} if worst else None),
                 "worst_ratio_per_estimator": per_est, "verdict_counts": counts,
                 "n_mc_intervals": len(mc_rows), "interval_level": level if mc_rows else None,
                 "n_mc_not_covering": sum(not r["mc_covers_exact"] for r in mc_rows)},
        verdict=combine_verdicts(verdicts),
        detail=(f"{len(rows)} configurations; worst E||g||^2/nu = {worst['ratio']:.4g} "
                f"({worst['estimator']}, alpha={worst['alpha']}, {worst['instance']}); "
                f"{len(mc_rows)} Monte Carlo intervals at family-wise error {fwer:g}"
                if worst else "no configurations"),
        rows=tuple(rows))
