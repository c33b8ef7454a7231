r"""Learning curves and the statistics that decide the findings.

With :math:`\hat J^{(k)} = (J^{(k)} - J^{(0)})/(J^* - J^{(0)})` (0 at the start, 1 at the optimum):

* **per-iteration area** :math:`A_{\mathrm{it}} = \frac1K\sum_{k=0}^{K-1}\tfrac12(\hat J^{(k)}+\hat J^{(k+1)})`
  (trapezoid rule over the iterations; the paper's curves of Figs. 3, 4, 5, 8, 10, 11);
* **per-interaction area** at a budget ``B`` of sampled transitions,
  :math:`A_{\mathrm{int}}(B) = \frac1B\int_0^B \hat J(t)\,dt`, where :math:`\hat J(t)` is the value
  of the iterate in force after ``t`` transitions (a step function; Figs. 9 and 12). ``B`` is the
  smallest total of the runs compared, so that every run covers ``[0, B]``.

Both lie in :math:`[\hat J_{\min}, 1]`, :math:`\hat J_{\min} = (J_{\min} - J^{(0)})/(J^* - J^{(0)}) \le 0`
with :math:`J_{\min} = \min_\pi J(\pi)` (:func:`worst_value`); 1 means optimal from the first
step. The curves are summarised by the mean over runs and a 95 % t-confidence band (the paper's
"95 % confidence interval"); the figures draw the normalised curves (:func:`normalised_curves`),
whose band is clipped to the attainable range :math:`[\hat J_{\min}, 1]`: the mean of the runs
lies in that range, so the clipped interval covers it whenever the t-interval does (the same
coverage).
"""

from __future__ import annotations

import numpy as np

from ..distributions import t_ppf

__all__ = ["normalise", "auc_iterations", "auc_interactions", "step_values", "band",
           "iteration_curves", "interaction_curves", "worst_value", "clipped_band",
           "normalised_curves", "transitions_per_iteration"]


def normalise(J, J0: float, J_star: float) -> np.ndarray:
    """:math:`(J - J_0)/(J^* - J_0)`."""
    return (np.asarray(J, dtype=np.float64) - J0) / (J_star - J0)


def auc_iterations(Jn) -> np.ndarray:
    """Per-iteration area of normalised curves ``Jn`` (..., K+1)."""
    Jn = np.asarray(Jn, dtype=np.float64)
    return 0.5 * (Jn[..., :-1] + Jn[..., 1:]).mean(axis=-1)


def auc_interactions(Jn, interactions, budget: float) -> np.ndarray:
    """Per-interaction area up to ``budget`` of normalised curves ``Jn`` (R, K+1).

    ``interactions`` (R, K+1) are the cumulative transition counts (first column 0); each run's
    total must be at least ``budget``.
    """
    Jn = np.atleast_2d(np.asarray(Jn, dtype=np.float64))
    c = np.atleast_2d(np.asarray(interactions, dtype=np.float64))
    if budget <= 0:
        raise ValueError(f"budget is {budget}, expected > 0")
    if np.any(c[:, -1] < budget):
        raise ValueError("a run stops before the budget")
    starts = np.minimum(c, budget)
    ends = np.minimum(np.concatenate([c[:, 1:], np.full((c.shape[0], 1), np.inf)], axis=1), budget)
    return np.sum(Jn * (ends - starts), axis=1) / budget


def step_values(Jn, interactions, grid) -> np.ndarray:
    """``Jn`` of the iterate in force at each point of ``grid`` (R, G); NaN past a run's total."""
    Jn = np.atleast_2d(np.asarray(Jn, dtype=np.float64))
    c = np.atleast_2d(np.asarray(interactions))
    out = np.empty((Jn.shape[0], len(grid)))
    for i in range(Jn.shape[0]):
        idx = np.searchsorted(c[i], grid, side="right") - 1
        out[i] = Jn[i, idx]
        out[i, np.asarray(grid) > c[i, -1]] = np.nan
    return out


def band(values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (axis 0) and its 95 % t-confidence band ``(mean, low, high)``."""
    v = np.asarray(values, dtype=np.float64)
    R = v.shape[0]
    mean = v.mean(axis=0)
    if R < 2:
        return mean, mean.copy(), mean.copy()
    half = t_ppf(0.975, R - 1) * v.std(axis=0, ddof=1) / np.sqrt(R)
    return mean, mean - half, mean + half


def iteration_curves(J) -> dict:
    """``{"mean", "low", "high"}`` of exact-J curves (R, K+1) against the iteration."""
    m, lo, hi = band(J)
    return {"mean": m, "low": lo, "high": hi}


def interaction_curves(J, interactions, grid) -> dict:
    """``{"mean", "low", "high"}`` of exact-J step curves on ``grid``; NaN where any run has ended."""
    v = step_values(J, interactions, grid)
    m, lo, hi = band(v)
    return {"mean": m, "low": lo, "high": hi}


def worst_value(mdp) -> float:
    r""":math:`J_{\min} = \min_\pi \rho^\top V^\pi = -\max_\pi \rho^\top V^\pi_{-r}`: the optimal value of
    the same MDP with negated rewards (:func:`tabular_mdps.optimal_value`), negated."""
    from tabular_mdps import optimal_value

    return 0.0 - float(optimal_value(mdp.with_rewards(-np.asarray(mdp.r)), method="pi").J_star)


def clipped_band(values, low: float, high: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`band` with the interval clipped to ``[low, high]`` (NaN stays NaN)."""
    mean, lo, hi = band(values)
    return mean, np.clip(lo, low, high), np.clip(hi, low, high)


def normalised_curves(J, J0: float, J_star: float, J_min: float, interactions=None,
                      grid=None) -> dict:
    """``{"mean", "low", "high"}`` of the normalised curves :func:`normalise` of ``J`` (R, K+1).

    Against the iteration, or -- with ``interactions`` (R, K+1) and ``grid`` -- against the
    number of sampled transitions (the step curves of :func:`step_values`; NaN where a run has
    ended). The 95 % t-band is clipped to ``[normalise(J_min), 1]`` (:func:`clipped_band`).
    """
    Jn = normalise(J, J0, J_star)
    if interactions is not None:
        Jn = step_values(Jn, interactions, grid)
    low = float(normalise(J_min, J0, J_star))
    m, lo, hi = clipped_band(Jn, min(low, 1.0), 1.0)
    return {"mean": m, "low": lo, "high": hi}


def transitions_per_iteration(interactions) -> float:
    """Mean number of sampled transitions per iteration of runs ``interactions`` (R, K+1)."""
    c = np.atleast_2d(np.asarray(interactions, dtype=np.float64))
    return float(c[:, -1].mean() / (c.shape[1] - 1))
