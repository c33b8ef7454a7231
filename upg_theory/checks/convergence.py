r"""Check 4: convergence of PG with unbiased estimators (Proposition 1 / Corollary 2, eq. 20).

PG (eq. 10) is run ``R`` times independently (seeds from ``SeedSequence.spawn``) with batch size
``m``, constant step :math:`\eta \in (0, 2/(L(1-1/m)))` and ``K`` updates.  At every iterate the
exact :math:`\|\nabla J(\theta^{(k)})\|^2` is recorded, so each run gives
:math:`\frac1K\sum_{k<K}\|\nabla J(\theta^{(k)})\|^2`, whose expectation is
:math:`\mathbb{E}\|\nabla J(\theta_U)\|^2` with :math:`\theta_U` uniform over the iterates.  Its mean
over runs (with a Student-t interval at a stated level) is compared with the right-hand side of (20)

.. math::
    \frac{2(J^\star-J^{(0)})}{\eta K(2-L\eta(1-1/m))} + \frac{L\nu\eta}{m(2-L\eta(1-1/m))},

with :math:`J^\star` by policy iteration with exact linear solves (:func:`tabular_mdps.optimal_value`,
computed once per MDP), :math:`L` of
Lemma 3 and :math:`\nu` of eq. (29).  Corollary 2 needs Assumptions 3-5 at every iterate, so
:math:`G^2, F` are by default the constants valid for *all* tabular softmax parameters,
:math:`G^2 = 1-1/A` and :math:`F = 1/2` (:func:`~upg_theory.checks.instances.softmax_sup_constants`).

GPOMDP (biased; Corollary 2 does not apply) is run on the same expected budget of transitions
:math:`K m\,\mathbb{E}[\ell]` for comparison: its batch size (or number of iterations) is set so
that :math:`K' m' H` matches.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

from tabular_mdps import SoftmaxPolicy

from .. import bounds
from ..distributions import t_ppf
from ._exact import exact_moments
from .bound_check import bound_value, make_estimator
from .instances import softmax_sup_constants
from .pg import exact_point, run_pg_many
from .result import NOT_APPLICABLE, CheckResult, combine_verdicts, describe_mdp, interval_verdict

__all__ = ["UNBIASED_CONFIGS", "default_step_size", "rhs_optimal_step_size", "optimal_J", "t_interval", "convergence_check",
           "convergence_suite"]

#: (estimator, alpha) pairs of the unbiased estimators covered by Corollary 2.
UNBIASED_CONFIGS = (("ugpomdp", None), ("alpha_ugpomdp", 0.5), ("qpgt", None), ("alpha_qpgt", 0.5),
                    ("rpg", None))


def default_step_size(L: float, m: int, fraction: float = 0.5) -> float:
    r"""``fraction`` of the upper end of the step interval of Corollary 2, :math:`2/(L(1-1/m))`.

    For ``m = 1`` the interval is :math:`(0, \infty)`; the step is then ``fraction * 2 / L``.
    The default ``fraction = 0.5`` gives :math:`1/(L(1-1/m))`, the end of the interval used in
    the proof of Corollary 3.
    """
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"eta_fraction must lie in (0, 1); got {fraction!r}")
    _, high = bounds.admissible_step_range(L, m)
    high = float(high)
    return fraction * (high if np.isfinite(high) else 2.0 / float(L))


def rhs_optimal_step_size(J_gap: float, K: int, m: int, L: float, nu: float) -> float:
    r"""The step size in :math:`(0, 2/(L(1-1/m)))` that minimises the right-hand side of eq. (20).

    Found by bounded scalar minimisation on a log scale (for ``m = 1`` the search interval is
    :math:`(0, 100/L)`; the noise term grows linearly in :math:`\eta` there, so the minimiser is
    interior).
    """
    _, high = bounds.admissible_step_range(L, m)
    high = float(high) if np.isfinite(high) else 100.0 / L
    if J_gap <= 0:
        return 1e-6 * high

    def f(u):
        return float(bounds.corollary2_rhs(J_gap, np.exp(u), K, m, L, nu))

    res = optimize.minimize_scalar(f, bounds=(np.log(high) - 40.0, np.log(high) + np.log1p(-1e-9)),
                                   method="bounded", options={"xatol": 1e-10})
    return float(np.exp(res.x))


def optimal_J(mdp, method: str = "pi") -> float:
    """:math:`J^\\star` from :func:`tabular_mdps.optimal_value`.

    The default ``"pi"`` is Howard's policy iteration: it stops at an optimal deterministic policy
    and evaluates it by an exact linear solve, so :math:`J^\\star` is exact to rounding (the
    occupancy LP, ``"lp"``, is exact only to its solver's tolerance; the two are compared in the
    tests).
    """
    from tabular_mdps import optimal_value

    return float(optimal_value(mdp, method=method).J_star)


def t_interval(values, level: float) -> tuple[float, float, float, float]:
    """Mean, standard error and two-sided Student-t interval ``(mean, se, low, high)`` of ``values``."""
    v = np.asarray(values, dtype=np.float64)
    if v.size < 2:
        raise ValueError("at least 2 runs are needed for a confidence interval (R >= 2)")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1); got {level!r}")
    mean = float(np.mean(v))
    se = float(np.std(v, ddof=1) / np.sqrt(v.size))
    t = t_ppf(0.5 + level / 2.0, v.size - 1)
    return mean, se, mean - t * se, mean + t * se


def _summarise(runs, level):
    avg = np.array([r.mean_grad_norm_sq for r in runs])
    mean, se, lo, hi = t_interval(avg, level)
    per_k = np.mean(np.stack([r.grad_norm_sq for r in runs]), axis=0)
    return {"mean_grad_norm_sq_theta_U": mean, "se": se, "ci_low": lo, "ci_high": hi,
            "per_run": avg.tolist(), "min_k_mean_grad_norm_sq": float(np.min(per_k[:-1])),
            "mean_grad_norm_sq_per_iterate": per_k.tolist(),
            "final_J_mean": float(np.mean([r.J[-1] for r in runs])),
            "mean_transitions": float(np.mean([r.n_transitions for r in runs]))}


def convergence_check(mdp, theta0, estimator: str = "ugpomdp", alpha=None, *, m: int = 4, K: int = 100,
                      R: int = 10, eta="optimal", eta_fraction: float = 0.5,
                      level: float = 0.99, rng=None, J_star: float | None = None, G2: float | None = None,
                      F: float | None = None, form: str = "printed", bound_scale: float = 1.0,
                      compare_gpomdp: bool = True, gpomdp_horizon: int | None = None,
                      gpomdp_match: str = "batch", start=None, expected_length=None) -> CheckResult:
    r"""Run PG with one unbiased estimator and compare :math:`\mathbb{E}\|\nabla J(\theta_U)\|^2` with eq. (20).

    Parameters
    ----------
    mdp : tabular_mdps.FiniteMDP
    theta0 : array_like, shape (S, A)
        Initial tabular softmax logits.
    estimator : str
        An unbiased estimator with a bound in eq. (29).
    alpha : float, optional
        For the ``alpha_*`` estimators.
    m, K, R : int
        Batch size, number of updates, number of independent runs (``R >= 2``).
    eta : float, "optimal" or None
        Step size; must lie in :math:`(0, 2/(L(1-1/m)))`.  ``"optimal"`` (default): the minimiser
        of the right-hand side of (20) (:func:`rhs_optimal_step_size`), the step for which the
        bound is tightest; ``None``: :func:`default_step_size` with ``eta_fraction``.
    eta_fraction : float
        Used when ``eta`` is not given.
    level : float
        Confidence level of the two-sided t interval across runs.
    rng : None, int or Generator
        Root of the run seeds (``spawn``).
    J_star : float, optional
        :math:`J^\star` (default: :func:`optimal_J`, by policy iteration).
    G2, F : float, optional
        Constants of Assumption 5 (default: valid for all tabular softmax parameters).
    form : {"printed", "unrelaxed"}
        Form of :math:`\nu`.
    bound_scale : float
        Multiplies the right-hand side of (20) (values below 1: a deliberately wrong bound).
    compare_gpomdp : bool
        Also run GPOMDP on the same expected transition budget.
    gpomdp_horizon : int, optional
        Its horizon (default ``round(1/(1-gamma))``).
    gpomdp_match : {"batch", "iterations"}
        Match the budget by GPOMDP's batch size (same K) or by its number of iterations (same m).
    start : tuple of float, optional
        ``(J, ||grad J||^2)`` at ``theta0`` (:func:`~upg_theory.checks.pg.exact_point`); computed
        here when not given. :func:`convergence_suite` evaluates ``theta0`` once for all its
        estimators, and every run of both PG series starts from that one evaluation.
    expected_length : float, optional
        :math:`\mathbb{E}[\ell]` of one trajectory of ``estimator`` (default: the mean of its
        rule's horizon law; from its exact moments for other estimators).

    Returns
    -------
    CheckResult
        ``numbers``: ``rhs`` (and its two terms), ``mean_grad_norm_sq_theta_U`` with ``ci_low``,
        ``ci_high``, ``ratio_to_rhs``, ``L``, ``nu``, ``eta``, ``eta_max``, ``J0``, ``J_star``,
        ``expected_transitions`` and, with ``compare_gpomdp``, a ``gpomdp`` block.
        ``verdict``: ``holds`` if the upper end of the interval is at most the bound,
        ``violated`` if the lower end exceeds it, ``inconclusive`` otherwise.
    """
    m, K, R = _checked_sizes(gpomdp_match, bound_scale, m, K, R)
    theta0 = np.asarray(theta0, dtype=np.float64)
    est = make_estimator(estimator, alpha)
    if not getattr(est, "unbiased", True):
        raise ValueError(f"estimator {estimator!r} is biased; Corollary 2 covers unbiased estimators only")
    G2_sup, F_sup = softmax_sup_constants(mdp.n_actions)
    G2 = G2_sup if G2 is None else float(G2)
    F = F_sup if F is None else float(F)
    g, r_max = mdp.gamma, mdp.r_max
    L = float(bounds.smoothness_constant(g, G2, F, r_max))
    if L == 0.0:
        return _trivial_result(mdp, estimator, alpha)
    nu = bound_value(estimator, g, alpha, G2, r_max, form)
    eta_max = float(bounds.admissible_step_range(L, m)[1])
    start = exact_point(mdp, SoftmaxPolicy(theta0)) if start is None else start
    J0 = float(start[0])
    J_star = optimal_J(mdp) if J_star is None else float(J_star)
    # J* >= J0 always; a negative gap beyond rounding means a wrong J*
    if J_star < J0 - 1e-9 * max(1.0, abs(J0)):
        raise ValueError(f"J_star = {J_star!r} is below J(theta0) = {J0!r}")
    J_gap = max(J_star - J0, 0.0)
    eta = _step_size(eta, eta_fraction, J_gap, K, m, L, nu, eta_max)
    denom = 2.0 - L * eta * (1.0 - 1.0 / m)
    rhs = float(bounds.corollary2_rhs(J_gap, eta, K, m, L, nu)) * bound_scale
    s_main, s_gp = np.random.default_rng(rng).spawn(2)
    summ = _summarise(run_pg_many(mdp, theta0, est, eta, K, m, R, rng=s_main, start=start), level)
    exp_len = (_expected_length(est, estimator, mdp, theta0, alpha) if expected_length is None
               else float(expected_length))
    numbers = {"rhs": rhs, "rhs_optimisation_term": 2.0 * J_gap / (eta * K * denom) * bound_scale,
               "rhs_noise_term": L * nu * eta / (m * denom) * bound_scale,
               "ratio_to_rhs": summ["mean_grad_norm_sq_theta_U"] / rhs if rhs > 0 else float("inf"),
               **summ, "level": float(level), "L": L, "nu": nu, "G2": G2, "F": F, "eta": eta,
               "eta_max": eta_max, "J0": J0, "J_star": J_star, "J_gap": J_gap,
               "expected_length": exp_len, "expected_transitions": K * m * exp_len}
    if compare_gpomdp:
        numbers["gpomdp"] = _gpomdp_block(mdp, theta0, eta, K, m, R, exp_len, level, s_gp,
                                          gpomdp_horizon, gpomdp_match, start)
    return CheckResult(
        name="convergence",
        inputs={"mdp": describe_mdp(mdp), "estimator": estimator, "alpha": None if alpha is None else float(alpha),
                "m": int(m), "K": int(K), "R": int(R), "eta_fraction": float(eta_fraction), "form": form,
                "bound_scale": float(bound_scale), "level": float(level)},
        numbers=numbers, verdict=interval_verdict(summ["ci_low"], summ["ci_high"], rhs),
        detail=_detail(estimator, alpha, numbers, R, bound_scale, K, m))


def _expected_length(est, estimator, mdp, theta0, alpha) -> float:
    r""":math:`\mathbb{E}[\ell]` of one trajectory: the mean of the rule's horizon law when the
    estimator is a trajectory rule (equal, bit for bit, to its exact moments' expected length on
    the built-in suite, and free), else from the exact moments."""
    rule = getattr(est, "rule", None)
    if callable(rule):
        return float(rule(mdp).horizons.mean_length())
    return float(exact_moments(estimator, mdp, SoftmaxPolicy(theta0), alpha).expected_length)


def _checked_sizes(gpomdp_match, bound_scale, m, K, R) -> tuple[int, int, int]:
    """Validate the options of :func:`convergence_check`; ``(m, K, R)`` as ints."""
    if gpomdp_match not in ("batch", "iterations"):
        raise ValueError(f"gpomdp_match must be 'batch' or 'iterations'; got {gpomdp_match!r}")
    if not (np.isfinite(bound_scale) and bound_scale > 0):
        raise ValueError(f"bound_scale must be a positive number; got {bound_scale!r}")
    for value, name, low in ((m, "m", 1), (K, "K", 1), (R, "R", 2)):
        if isinstance(value, bool) or int(value) != value or value < low:
            raise ValueError(f"{name} must be an integer >= {low}; got {value!r}")
    return int(m), int(K), int(R)


def _trivial_result(mdp, estimator, alpha) -> CheckResult:
    """L = 0 (r_max = 0 or a single action): J is constant and grad J = 0 at every iterate, so
    eq. (20) holds trivially and there is nothing to measure."""
    return CheckResult(
        name="convergence",
        inputs={"mdp": describe_mdp(mdp), "estimator": estimator,
                "alpha": None if alpha is None else float(alpha)},
        numbers={"L": 0.0}, verdict=NOT_APPLICABLE,
        detail=f"{estimator}: L = 0 (constant J: zero rewards or a single action); eq. (20) is trivial")


def _step_size(eta, eta_fraction, J_gap, K, m, L, nu, eta_max) -> float:
    """The step of :func:`convergence_check` (``"optimal"``, ``None`` or a number), checked."""
    if eta is None:
        eta = default_step_size(L, m, eta_fraction)
    elif isinstance(eta, str):
        if eta != "optimal":
            raise ValueError(f"eta must be a positive number, None or 'optimal'; got {eta!r}")
        eta = rhs_optimal_step_size(J_gap, K, m, L, nu)
    eta = float(eta)
    if not (0.0 < eta < eta_max):
        raise ValueError(f"eta must lie in (0, {eta_max:.6g}) = (0, 2/(L(1-1/m))); got {eta!r}")
    return eta


def _gpomdp_block(mdp, theta0, eta, K, m, R, exp_len, level, rng, horizon, match, start) -> dict:
    """GPOMDP (biased) on the same expected transition budget ``K m E[length]``, for comparison."""
    Hg = int(max(1, round(1.0 / (1.0 - mdp.gamma)))) if horizon is None else int(horizon)
    if match == "batch":
        m_g, K_g = max(1, int(round(m * exp_len / Hg))), K
    else:
        m_g, K_g = m, max(1, int(round(K * exp_len / Hg)))
    gp = _summarise(run_pg_many(mdp, theta0, "gpomdp", eta, K_g, m_g, R, rng=rng, horizon=Hg,
                                start=start), level)
    gp.pop("mean_grad_norm_sq_per_iterate")
    return {"horizon": Hg, "m": m_g, "K": K_g, "expected_transitions": float(K_g * m_g * Hg),
            "match": match, "verdict": NOT_APPLICABLE, **gp}


def _detail(estimator, alpha, n, R, bound_scale, K, m) -> str:
    """The one-line summary of :func:`convergence_check`."""
    detail = (f"{estimator}" + ("" if alpha is None else f"({float(alpha):g})")
              + f": E||grad J(theta_U)||^2 = {n['mean_grad_norm_sq_theta_U']:.4g} "
              f"[{n['ci_low']:.4g}, {n['ci_high']:.4g}] ({100 * n['level']:g}% t interval, R = {R}) vs "
              f"eq. (20) = {n['rhs']:.4g}" + (f" (scaled by {bound_scale:g})" if bound_scale != 1.0 else "")
              + f"; K = {K}, m = {m}, eta = {n['eta']:.3g} (max {n['eta_max']:.3g})")
    if "gpomdp" in n:
        gpb = n["gpomdp"]
        detail += (f"; GPOMDP(H={gpb['horizon']}, m={gpb['m']}, K={gpb['K']}) on the same budget: "
                   f"{gpb['mean_grad_norm_sq_theta_U']:.4g}")
    return detail


def convergence_suite(mdp, theta0, configs=UNBIASED_CONFIGS, *, rng=None, **kwargs) -> CheckResult:
    """:func:`convergence_check` for several unbiased estimators (independent seed streams).

    Returns
    -------
    CheckResult
        ``rows``: one summary per estimator (bound, estimate, interval, verdict, GPOMDP comparison).
    """
    rng = np.random.default_rng(rng)
    streams = rng.spawn(len(configs))
    run_kwargs = dict(kwargs)
    if run_kwargs.get("J_star") is None:
        run_kwargs["J_star"] = optimal_J(mdp)   # one policy iteration serves every estimator
    if run_kwargs.get("start") is None:         # one evaluation of theta0 serves every run
        run_kwargs["start"] = exact_point(mdp, SoftmaxPolicy(np.asarray(theta0, dtype=np.float64)))
    results = [convergence_check(mdp, theta0, name, a, rng=s, **run_kwargs)
               for (name, a), s in zip(configs, streams)]
    rows = []
    for (name, a), res in zip(configs, results):
        n = res.numbers
        if res.verdict == NOT_APPLICABLE and "rhs" not in n:
            rows.append({"estimator": name, "alpha": a, "verdict": res.verdict, "L": n.get("L")})
            continue
        row = {"estimator": name, "alpha": a, "rhs": n["rhs"], "estimate": n["mean_grad_norm_sq_theta_U"],
               "ci_low": n["ci_low"], "ci_high": n["ci_high"], "ratio_to_rhs": n["ratio_to_rhs"],
               "final_J_mean": n["final_J_mean"], "J_star": n["J_star"], "eta": n["eta"], "L": n["L"],
               "nu": n["nu"], "expected_transitions": n["expected_transitions"], "verdict": res.verdict}
        if "gpomdp" in n:
            row.update({"gpomdp_estimate": n["gpomdp"]["mean_grad_norm_sq_theta_U"],
                        "gpomdp_final_J_mean": n["gpomdp"]["final_J_mean"], "gpomdp_m": n["gpomdp"]["m"],
                        "gpomdp_K": n["gpomdp"]["K"]})
        rows.append(row)
    return CheckResult(
        name="convergence_suite",
        inputs={"mdp": describe_mdp(mdp), "configs": [[n, a] for n, a in configs],
                **{k: v for k, v in kwargs.items() if isinstance(v, (int, float, str))}},
        numbers={"worst_ratio_to_rhs": max((r["ratio_to_rhs"] for r in rows if "ratio_to_rhs" in r),
                                           default=None)},
        verdict=combine_verdicts(r.verdict for r in results),
        detail="; ".join(r.detail for r in results),
        rows=tuple(rows))
