r"""Check 3: smoothness of J, :math:`\|\nabla^2 J(\theta)\|_2 \le L` (Lemma 3, Assumption 3).

.. math:: L = \frac{r_{\max}}{(1-\gamma)^2}\,(G^2 + F)

The Hessian is exact (complex-step differentiation of the exact gradient, eq. 5); its spectral
norm is the largest absolute eigenvalue of the symmetric matrix. Up to
:data:`~tabular_mdps.hessian.DENSE_HESSIAN_MAX_PARAMS` parameters the whole Hessian is formed and
``eigvalsh`` gives the norm; above, Lanczos runs on Hessian-vector products that reuse one
factorisation of :math:`I - \gamma P_\pi` (:func:`tabular_mdps.hessian.hessian_norm`), and the
result reports the Lanczos residual ``||H x - lambda x|| / |lambda|`` (a bound on the norm's
relative error). By default ``G^2`` and ``F`` are the constants of Assumption 5 *at the policy
checked* (:func:`tabular_mdps.els_constants`). The proof of Lemma 3 only evaluates scores and
log-policy Hessians at :math:`\theta` itself, so the lemma must hold pointwise with these local
constants; ``constants="sup"`` uses the constants valid for all tabular softmax parameters instead
(:func:`~upg_theory.checks.instances.softmax_sup_constants`).

With local constants the inequality is asymptotically tight: for one state, two actions,
:math:`\gamma = 0` and rewards :math:`(1, -1)`, :math:`\|\nabla^2 J\|/L = |1 - 2\pi(a_0)|`, which
tends to 1 as the policy becomes deterministic.
"""

from __future__ import annotations

import numpy as np

from tabular_mdps import SoftmaxPolicy, els_constants
from tabular_mdps.hessian import HESSIAN_NORM_METHODS, hessian_norm

from .. import bounds
from .instances import Instance, default_instances, softmax_sup_constants
from .result import HOLDS, VIOLATED, CheckResult, combine_verdicts, describe_mdp

__all__ = ["smoothness_check", "smoothness_suite", "policy_scales", "hessian_spectral_norm", "CONSTANTS_CHOICES"]

#: Accepted values of ``constants``.
CONSTANTS_CHOICES = ("local", "sup")

#: Relative tolerance of the comparison ``||hess J|| <= L``: the complex-step Hessian is exact to a
#: few ulp per entry and the eigenvalue solver is backward stable, so a genuine violation shows up
#: far above 1e-9 while rounding stays far below it.
DEFAULT_RTOL = 1e-9


def _rounded_norm(mdp, policy, method: str = "auto") -> tuple[float, str, float | None]:
    """``(norm, method used, Lanczos residual or None)``, the norm to 12 significant digits."""
    res = hessian_norm(mdp, policy, method=method)
    # LAPACK's eigenvalues move in the last ulp with the memory alignment of its work arrays (which
    # depends on what the process allocated before): 12 significant digits keep results.json the
    # same for every --jobs, far finer than the 1e-9 tolerance of the comparison with L (and than
    # Lanczos's residual, LANCZOS_TOL = 1e-12; the residual itself is kept to 3 digits)
    residual = None if res.residual is None else float(f"{res.residual:.3g}")
    return float(f"{res.norm:.12g}"), res.method, residual


def hessian_spectral_norm(mdp, policy, method: str = "auto") -> float:
    """:math:`\\|\\nabla^2 J(\\theta)\\|_2` (largest absolute eigenvalue of the exact Hessian, Lemma 3).

    ``method``: ``"dense"`` (complex-step Hessian and ``eigvalsh``), ``"lanczos"`` (Hessian-vector
    products) or ``"auto"`` (dense up to ``DENSE_HESSIAN_MAX_PARAMS`` parameters); see
    :func:`tabular_mdps.hessian.hessian_norm`. Rounded to 12 significant digits.
    """
    return _rounded_norm(mdp, policy, method)[0]


def _constants(policy, constants):
    if constants == "local":
        return els_constants(policy)
    if constants == "sup":
        return softmax_sup_constants(policy.n_actions)
    raise ValueError(f"constants must be one of {', '.join(CONSTANTS_CHOICES)}; got {constants!r}")


def smoothness_check(mdp, policy, *, constants: str = "local", bound_scale: float = 1.0,
                     rtol: float = DEFAULT_RTOL, hessian_method: str = "auto") -> CheckResult:
    r"""Compare :math:`\|\nabla^2 J(\theta)\|_2` with :math:`L` of Lemma 3 at one policy.

    Parameters
    ----------
    mdp : tabular_mdps.FiniteMDP
    policy : tabular_mdps.SoftmaxPolicy or LogLinearPolicy
    constants : {"local", "sup"}
        ``G^2, F`` at this policy, or valid for all tabular softmax parameters.
    bound_scale : float, default 1
        Multiplies :math:`L` (values below 1 give a deliberately wrong bound, for power checks).
    rtol : float
        Relative tolerance for rounding in ``ratio <= 1``.
    hessian_method : {"auto", "dense", "lanczos"}
        How :math:`\|\nabla^2 J\|_2` is computed (:func:`hessian_spectral_norm`).

    Returns
    -------
    CheckResult
        ``numbers``: ``hessian_norm``, ``L``, ``ratio``, ``G2``, ``F``, ``hessian_method`` (the
        path taken, ``"dense"`` or ``"lanczos"``) and ``hessian_residual`` (Lanczos's relative
        residual, ``None`` on the dense path); verdict ``holds`` or ``violated``.
    """
    if not (np.isfinite(bound_scale) and bound_scale > 0):
        raise ValueError(f"bound_scale must be a positive number; got {bound_scale!r}")
    if hessian_method not in HESSIAN_NORM_METHODS:
        raise ValueError(f"hessian_method must be one of {', '.join(HESSIAN_NORM_METHODS)}; "
                         f"got {hessian_method!r}")
    G2, F = _constants(policy, constants)
    L = float(bounds.smoothness_constant(mdp.gamma, G2, F, mdp.r_max)) * bound_scale
    norm, method, residual = _rounded_norm(mdp, policy, hessian_method)
    ratio = norm / L if L > 0 else (0.0 if norm == 0 else np.inf)
    verdict = HOLDS if ratio <= 1.0 + rtol else VIOLATED
    detail = (f"||hess J||_2 = {norm:.6g} {'<=' if verdict == HOLDS else '>'} L = {L:.6g} "
              f"(ratio {ratio:.4g}; constants {constants}"
              + (f", bound scaled by {bound_scale:g}" if bound_scale != 1.0 else "")
              + (f"; Lanczos, relative residual {residual:.2g}" if residual is not None else "") + ")")
    return CheckResult(
        name="smoothness",
        inputs={"mdp": describe_mdp(mdp), "constants": constants, "bound_scale": float(bound_scale),
                "rtol": float(rtol)},
        numbers={"hessian_norm": norm, "L": L, "ratio": float(ratio), "G2": float(G2), "F": float(F),
                 "hessian_method": method, "hessian_residual": residual},
        verdict=verdict, detail=detail)


def _is_uniform(policy) -> bool:
    """Whether every state's action distribution is uniform (to rounding)."""
    probs = np.asarray(policy.probs)
    return bool(np.allclose(probs, 1.0 / probs.shape[-1], rtol=0.0, atol=1e-15))


def policy_scales(n_policies: int, logit_scales=(0.0, 1.0, 5.0, 10.0), *, include_uniform: bool = True):
    """Logit scales of the extra random policies of :func:`smoothness_suite`, uniform at most once.

    The scale 0 gives the uniform policy whatever the random draw, so it is used once (and not at
    all when ``include_uniform`` is false, e.g. because the instance's own policy is uniform);
    the other scales are cycled through.

    Parameters
    ----------
    n_policies : int
        Number of extra policies.
    logit_scales : sequence of float
        Non-negative scales of the Gaussian logits.
    include_uniform : bool, default True

    Returns
    -------
    list of float
        ``n_policies`` scales; fewer only if every scale is 0 (then at most one uniform policy).
    """
    scales = [float(s) for s in logit_scales]
    if any(not np.isfinite(s) or s < 0 for s in scales):
        raise ValueError(f"logit_scales must be non-negative numbers; got {logit_scales!r}")
    n = int(n_policies)
    if n < 0:
        raise ValueError(f"n_policies must be a non-negative integer; got {n_policies!r}")
    nonzero = [s for s in scales if s > 0]
    out: list[float] = []
    uniform_pending = include_uniform and 0.0 in scales
    k = 0
    for s in scales:  # keep the order of logit_scales for the first pass
        if len(out) == n:
            break
        if s == 0.0:
            if uniform_pending:
                out.append(0.0)
                uniform_pending = False
        else:
            out.append(s)
            k += 1
    while len(out) < n and nonzero:
        out.append(nonzero[k % len(nonzero)])
        k += 1
    return out


def smoothness_suite(instances=None, *, n_policies: int = 3, logit_scales=(0.0, 1.0, 5.0, 10.0),
                     constants: str = "local", bound_scale: float = 1.0, rng=None,
                     rtol: float = DEFAULT_RTOL, hessian_method: str = "auto") -> CheckResult:
    r"""Lemma 3 over many MDPs and policies; reports the worst ratio :math:`\|\nabla^2 J\|_2 / L`.

    Parameters
    ----------
    instances : list of Instance or (mdp, policy) pairs, optional
        Default: :func:`~upg_theory.checks.instances.default_instances` (quick), each with its own
        policy plus ``n_policies`` more random policies.
    n_policies : int
        Extra random policies per MDP, with logit scales from :func:`policy_scales`: the uniform
        policy (scale 0) at most once per MDP, and not when the MDP's own policy is uniform.
    logit_scales : sequence of float
    constants, bound_scale, rtol, hessian_method
        As in :func:`smoothness_check`.
    rng : None, int or Generator

    Returns
    -------
    CheckResult
        ``rows``: one per (MDP, policy), with ``logit_scale`` (None for the instance's own
        policy); ``numbers``: ``worst_ratio``, ``worst_instance``, ``n_checked``.
    """
    rng = np.random.default_rng(rng)
    if instances is None:
        instances = default_instances(rng=rng)
    rows, verdicts = [], []
    for k, inst in enumerate(instances):
        if isinstance(inst, Instance):
            name, mdp, pols = inst.name, inst.mdp, [inst.policy]
        else:
            mdp, pol = inst
            name, pols = f"instance{k}", [pol]
        S, A = mdp.n_states, mdp.n_actions
        scales = [None] + policy_scales(n_policies, logit_scales, include_uniform=not _is_uniform(pols[0]))
        for scale in scales[1:]:
            pols.append(SoftmaxPolicy(scale * rng.standard_normal((S, A))))
        for j, (pol, scale) in enumerate(zip(pols, scales)):
            res = smoothness_check(mdp, pol, constants=constants, bound_scale=bound_scale, rtol=rtol,
                                   hessian_method=hessian_method)
            verdicts.append(res.verdict)
            rows.append({"instance": name, "policy": j, "logit_scale": scale, "gamma": mdp.gamma,
                         "n_states": S, "n_actions": A, **res.numbers, "verdict": res.verdict})
    worst = max(rows, key=lambda r: r["ratio"]) if rows else None
    verdict = combine_verdicts(verdicts)
    return CheckResult(
        name="smoothness_suite",
        inputs={"n_instances": len(instances), "n_policies": int(n_policies), "constants": constants,
                "logit_scales": [float(s) for s in logit_scales],
                "bound_scale": float(bound_scale), "rtol": float(rtol)},
        numbers={"n_checked": len(rows), "worst_ratio": worst["ratio"] if worst else None,
                 "worst_instance": worst["instance"] if worst else None,
                 "n_violated": sum(v == VIOLATED for v in verdicts)},
        verdict=verdict,
        detail=(f"{len(rows)} policies; worst ||hess J||/L = {worst['ratio']:.4g} on {worst['instance']}"
                if worst else "no instances"),
        rows=tuple(rows))
