r"""Check 5: does unbiasedness pay?  Exact MSE of the averaged gradient estimate at a fixed transition budget.

With a budget of :math:`B` transitions (state-action pairs) an estimator whose trajectories have
expected length :math:`\mathbb{E}[\ell]` averages :math:`n = B/\mathbb{E}[\ell]` independent
trajectories, and the mean squared error of the average is, exactly,

.. math::
    \mathrm{MSE}(B) = \mathbb{E}\Big\|\frac1n\sum_{i=1}^n g_i - \nabla J\Big\|^2
    = \|\mathbb{E}g - \nabla J\|^2 + \frac{\mathbb{E}\|g - \mathbb{E}g\|^2\,\mathbb{E}[\ell]}{B}.

GPOMDP (eq. 7) with a fixed horizon :math:`H` trades bias (decaying like :math:`\gamma^H`) against
cost (:math:`\ell = H`); the unbiased estimators (UGPOMDP eq. 11, alpha-UGPOMDP eq. 12, Q-PGT
eq. 9, alpha-QPGT eq. 13, RPG) have only the variance term.  Every number comes from the exact
moments (:mod:`upg_theory.exact_moments`); no sampling.  GPOMDP at horizon :math:`H + 1` is
GPOMDP at :math:`H` plus :math:`\gamma^H r_H z_H` (:math:`z_H` the running sum of scores), so one
recursion to the largest horizon of the grid yields the moments of every shorter one
(:func:`~upg_theory.exact_moments.gpomdp_moments_by_horizon`): the whole grid costs what its
largest horizon costs.  (:math:`n` is treated as a real number, which is exact for the
expectation over a budget that is a multiple of the expected length.)
"""

from __future__ import annotations

import numpy as np

from tabular_mdps import policy_gradient

from ._exact import exact_moments
from .result import HOLDS, NOT_APPLICABLE, VIOLATED, CheckResult, describe_mdp

__all__ = ["DEFAULT_ALPHAS", "UNBIASED", "default_horizons", "estimator_statistics",
           "gpomdp_statistics_by_horizon", "mse", "mse_budget", "winners_by_budget", "winner_summary"]

#: Alpha grid of the alpha_* estimators.
DEFAULT_ALPHAS = (0.1, 0.25, 0.5, 0.75, 0.9)
#: Unbiased estimators compared with GPOMDP.
UNBIASED = ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg")


def default_horizons(gamma: float, n: int = 30, factor: float = 8.0) -> np.ndarray:
    """Geometric grid of horizons from 1 to ``ceil(factor / (1 - gamma))`` (about ``n`` distinct integers)."""
    top = max(2, int(np.ceil(factor / (1.0 - gamma))))
    return np.unique(np.round(np.geomspace(1, top, n)).astype(int))


def mse(bias_sq, variance, expected_length, budget):
    r"""Exact MSE of the average of ``budget / expected_length`` trajectories: :math:`\|b\|^2 + \sigma^2\,\mathbb{E}[\ell]/B`."""
    B = np.asarray(budget, dtype=np.float64)
    if np.any(B <= 0):
        raise ValueError(f"budget must be positive; got {budget!r}")
    return bias_sq + variance * expected_length / B


def estimator_statistics(mdp, policy, name: str, gradient=None, **params) -> dict:
    """Exact ``bias_sq``, ``variance`` and ``expected_length`` of one estimator configuration.

    Parameters
    ----------
    mdp, policy
    name : str
        Registry name.
    gradient : ndarray, optional
        Exact :math:`\\nabla J` (computed if not given).
    **params
        Estimator parameters (``alpha``, ``horizon``).

    Returns
    -------
    dict
    """
    mom = exact_moments(name, mdp, policy, **params)
    G = policy_gradient(mdp, policy) if gradient is None else gradient
    bias = np.asarray(mom.mean) - G
    return {"bias_sq": float(bias @ bias), "variance": float(mom.variance),
            "second_moment": float(mom.second_moment), "expected_length": float(mom.expected_length)}


def _statistics(mean, second_moment, expected_length, gradient) -> dict:
    """The entries of :func:`estimator_statistics` from a mean and a second moment (same float ops)."""
    from ..exact_moments import Moments

    mom = Moments(mean=np.asarray(mean), second_moment=float(second_moment),
                  expected_length=float(expected_length))
    bias = np.asarray(mom.mean) - gradient
    return {"bias_sq": float(bias @ bias), "variance": float(mom.variance),
            "second_moment": float(mom.second_moment), "expected_length": float(mom.expected_length)}


def gpomdp_statistics_by_horizon(mdp, policy, horizons, gradient=None) -> dict[int, dict]:
    r"""Exact GPOMDP (eq. 7) ``bias_sq``, ``variance``, ``expected_length`` at every horizon, one pass.

    One call of :func:`~upg_theory.exact_moments.gpomdp_moments_by_horizon` to the largest
    horizon gives the moments of every shorter one (O(H_max) work instead of O(sum H)); horizons
    beyond :func:`~upg_theory.exact_moments.rounding_horizon` are read at that horizon, as
    :func:`~upg_theory.exact_moments.gpomdp_moments` does (their moments differ by less than
    rounding), with ``expected_length = H`` itself.

    Parameters
    ----------
    mdp, policy
    horizons : iterable of int
        Positive horizons.
    gradient : ndarray, optional
        Exact :math:`\nabla J` (computed if not given).

    Returns
    -------
    dict
        ``{H: statistics}``, each as :func:`estimator_statistics` returns.
    """
    from ..exact_moments import gpomdp_moments_by_horizon, rounding_horizon

    hs = sorted({int(h) for h in horizons})
    if not hs or hs[0] < 1:
        raise ValueError(f"horizons must be positive integers; got {horizons!r}")
    G = policy_gradient(mdp, policy) if gradient is None else gradient
    cap = rounding_horizon(mdp.gamma)
    means, second = gpomdp_moments_by_horizon(mdp, policy, min(hs[-1], cap))
    return {h: _statistics(means[min(h, cap)], second[min(h, cap)], h, G) for h in hs}


def _label(name, params):
    if "horizon" in params:
        return f"{name}(H={params['horizon']})"
    if "alpha" in params:
        return f"{name}({params['alpha']:g})"
    return name


def _crossovers(stats, H_ref, grid) -> dict:
    r"""Budgets beyond which the best unbiased UGPOMDP-family configuration beats GPOMDP.

    An unbiased configuration has :math:`\mathrm{MSE} = \sigma_u^2\ell_u/B`; GPOMDP(H) has
    :math:`\|b_H\|^2 + \sigma_H^2 H/B`; so the unbiased one is better exactly for
    :math:`B > (\sigma_u^2\ell_u - \sigma_H^2H)/\|b_H\|^2`.  The best unbiased configuration (the
    smallest :math:`\sigma_u^2\ell_u`) does not depend on B.
    """
    ug = [(st["variance"] * st["expected_length"], name, params) for name, params, st in stats
          if name in ("ugpomdp", "alpha_ugpomdp")]
    if not ug:
        return {}
    cost_u, name_u, params_u = min(ug, key=lambda t: t[0])

    def threshold(st):
        excess = cost_u - st["variance"] * st["expected_length"]
        if excess <= 0:
            return 0.0
        return float(excess / st["bias_sq"]) if st["bias_sq"] > 0 else float("inf")

    gp = {params["horizon"]: st for name, params, st in stats if name == "gpomdp"}
    return {"best_unbiased_config": _label(name_u, params_u), "best_unbiased_variance_times_length": cost_u,
            "crossover_budget_reference_horizon": threshold(gp[H_ref]),
            "crossover_budget_all_horizons": max(threshold(gp[h]) for h in grid)}


def winners_by_budget(per_budget) -> list[tuple[str, list[float]]]:
    """The configuration of least MSE at each budget, consecutive budgets with one winner merged.

    Parameters
    ----------
    per_budget : sequence of dict
        ``numbers["per_budget"]`` of :func:`mse_budget` (``budget``, ``best_overall``), in
        increasing order of budget.

    Returns
    -------
    list of (label, budgets)
        E.g. ``[("gpomdp(H=4)", [1e3]), ("alpha_ugpomdp(0.25)", [1e4, 1e5])]``.
    """
    runs: list[tuple[str, list[float]]] = []
    for e in sorted(per_budget, key=lambda e: float(e["budget"])):
        label = str(e["best_overall"])
        if runs and runs[-1][0] == label:
            runs[-1][1].append(float(e["budget"]))
        else:
            runs.append((label, [float(e["budget"])]))
    return runs


def _budget_text(budgets) -> str:
    if len(budgets) == 1:
        return f"B = {budgets[0]:.0e}"
    return f"B = {budgets[0]:.0e} to {budgets[-1]:.0e}"


def winner_summary(numbers: dict) -> str:
    """One sentence: which configuration has the least exact MSE at which budget, and the crossover.

    Parameters
    ----------
    numbers : dict
        ``numbers`` of :func:`mse_budget` (or its JSON form).

    Returns
    -------
    str
        E.g. ``"least MSE: gpomdp(H=4) at B = 1e+03; alpha_ugpomdp(0.25) at B = 1e+04 to 1e+06;
        the best UGPOMDP-family configuration beats GPOMDP at every horizon of the grid for
        B > 3.5e+04"``.
    """
    runs = winners_by_budget(numbers.get("per_budget") or [])
    if not runs:
        return "no budgets"
    text = "least MSE: " + "; ".join(f"{label} at {_budget_text(b)}" for label, b in runs)
    cross = numbers.get("crossover_budget_all_horizons")
    best_u = numbers.get("best_unbiased_config")
    if cross is not None and best_u is not None:
        cross = float(cross)
        if cross == 0.0:
            text += f"; {best_u} beats GPOMDP at every horizon of the grid at every budget"
        elif np.isfinite(cross):
            text += f"; {best_u} beats GPOMDP at every horizon of the grid for B > {cross:.2g}"
        else:
            text += (f"; at no budget does {best_u} beat GPOMDP at every horizon of the grid (some horizon "
                     "has no bias and a smaller variance x length)")
    return text


def _budget_entry(at_b: list, b: float, grid: set, H_ref: int, unbiased) -> tuple[dict, str | None]:
    """The summary of one budget's rows and its verdict (``None`` without a UGPOMDP-family row)."""
    gp = [r for r in at_b if r["estimator"] == "gpomdp" and r["horizon"] in grid]
    best_gp = min(gp, key=lambda r: r["mse"])
    ref = next(r for r in at_b if r["estimator"] == "gpomdp" and r["horizon"] == H_ref)
    entry = {"budget": b, "gpomdp_best_horizon": best_gp["horizon"], "gpomdp_best_mse": best_gp["mse"],
             "gpomdp_best_horizon_interior": bool(min(grid) < best_gp["horizon"] < max(grid)),
             "gpomdp_reference_horizon": H_ref, "gpomdp_reference_mse": ref["mse"]}
    for name in unbiased:
        cand = [r for r in at_b if r["estimator"] == name]
        if cand:
            best = min(cand, key=lambda r: r["mse"])
            entry[f"{name}_mse"] = best["mse"]
            if name.startswith("alpha_"):
                entry[f"{name}_best_alpha"] = best["alpha"]
    overall = min(at_b, key=lambda r: r["mse"])
    entry["best_overall"] = overall["label"]
    entry["best_overall_mse"] = overall["mse"]
    ug = [r["mse"] for r in at_b if r["estimator"] in ("ugpomdp", "alpha_ugpomdp")]
    if not ug:
        return entry, None
    entry["best_ugpomdp_family_mse"] = min(ug)
    entry["unbiased_beats_reference_gpomdp"] = bool(min(ug) <= ref["mse"])
    entry["unbiased_beats_best_gpomdp"] = bool(min(ug) <= best_gp["mse"])
    return entry, (HOLDS if min(ug) <= ref["mse"] else VIOLATED)


def _configuration_statistics(mdp, policy, horizons, alphas, unbiased, G) -> list:
    """``(name, params, statistics)`` of GPOMDP at each horizon (one pass) and each unbiased configuration."""
    gp = gpomdp_statistics_by_horizon(mdp, policy, horizons, G)
    stats = [("gpomdp", {"horizon": int(h)}, gp[int(h)]) for h in horizons]
    for name in unbiased:
        grid = [{"alpha": float(a)} for a in alphas] if name.startswith("alpha_") else [{}]
        stats += [(name, params, estimator_statistics(mdp, policy, name, gradient=G, **params))
                  for params in grid]
    return stats


def mse_budget(mdp, policy, budgets, *, horizons=None, alphas=DEFAULT_ALPHAS, unbiased=UNBIASED,
               reference_horizon: int | None = None) -> CheckResult:
    r"""Exact MSE at each budget for GPOMDP over a range of horizons and for the unbiased estimators.

    Parameters
    ----------
    mdp : tabular_mdps.FiniteMDP
    policy : tabular_mdps.SoftmaxPolicy
    budgets : sequence of float
        Transition budgets :math:`B`.
    horizons : sequence of int, optional
        GPOMDP horizons (default :func:`default_horizons`).
    alphas : sequence of float
        Alpha grid of ``alpha_ugpomdp`` and ``alpha_qpgt``.
    unbiased : sequence of str
        Unbiased estimators to include.
    reference_horizon : int, optional
        The truncation of the paper's experiments, :math:`H = 1/(1-\gamma)` (rounded) by default.

    Returns
    -------
    CheckResult
        ``rows``: one per (budget, configuration) with ``budget``, ``estimator``, ``label``,
        ``horizon``/``alpha``, ``bias_sq``, ``variance``, ``expected_length``, ``n_trajectories``,
        ``mse`` -- a table for a figure of MSE against B per estimator.  ``numbers["per_budget"]``:
        per budget the best GPOMDP horizon (and whether it is interior to the grid), the best alpha
        of each alpha_* estimator, the best configuration overall and the comparison with GPOMDP at
        the reference horizon.  ``verdict``: ``holds`` if at every budget the best of UGPOMDP /
        alpha-UGPOMDP has an MSE no larger than GPOMDP at the reference horizon (the comparison of
        the paper's experiments), ``violated`` otherwise.
    """
    B = np.asarray(budgets, dtype=np.float64).ravel()
    if B.size == 0 or np.any(~np.isfinite(B)) or np.any(B <= 0):
        raise ValueError(f"budgets must be positive finite numbers; got {budgets!r}")
    g = mdp.gamma
    H = default_horizons(g) if horizons is None else np.asarray(horizons, dtype=int).ravel()
    if H.size == 0 or np.any(H < 1):
        raise ValueError(f"horizons must be positive integers; got {horizons!r}")
    H = np.unique(H)
    H_ref = int(max(1, round(1.0 / (1.0 - g)))) if reference_horizon is None else int(reference_horizon)
    if H_ref < 1:
        raise ValueError(f"reference_horizon must be a positive integer; got {reference_horizon!r}")
    G = policy_gradient(mdp, policy)
    stats = _configuration_statistics(mdp, policy, sorted(set(H.tolist()) | {H_ref}), alphas, unbiased, G)
    rows = []
    for b in B:
        for name, params, st in stats:
            rows.append({"budget": float(b), "estimator": name, "label": _label(name, params),
                         "horizon": params.get("horizon"), "alpha": params.get("alpha"), **st,
                         "n_trajectories": float(b / st["expected_length"]),
                         "mse": float(mse(st["bias_sq"], st["variance"], st["expected_length"], b))})
    grid = set(H.tolist())
    crossover = _crossovers(stats, H_ref, grid)
    per_budget, verdicts = [], []
    for b in B:
        entry, v = _budget_entry([r for r in rows if r["budget"] == b], float(b), grid, H_ref, unbiased)
        per_budget.append(entry)
        if v is not None:
            verdicts.append(v)
    verdict = (VIOLATED if VIOLATED in verdicts else HOLDS) if verdicts else NOT_APPLICABLE
    numbers_extra = crossover
    return CheckResult(
        name="mse_budget",
        inputs={"mdp": describe_mdp(mdp), "budgets": B.tolist(), "horizons": H.tolist(),
                "alphas": [float(a) for a in alphas], "unbiased": list(unbiased), "reference_horizon": H_ref},
        numbers={"per_budget": per_budget, "grad_norm_sq": float(G @ G), **numbers_extra},
        verdict=verdict,
        detail=("claim: at every budget the best of UGPOMDP / alpha-UGPOMDP has MSE <= GPOMDP with "
                f"H = {H_ref} (the paper's truncation 1/(1-gamma)); "
                + winner_summary({"per_budget": per_budget, **numbers_extra})),
        rows=tuple(rows))
