"""Exact moments of an estimator configuration by name (dispatch to :mod:`upg_theory.exact_moments`).

The checks that need only exact values call the exact-moment functions directly, so they do not
depend on the sampler; Monte Carlo comparisons go through :func:`upg_theory.estimators.make`.
"""

from __future__ import annotations

__all__ = ["exact_moments", "moments_function"]

_GEOMETRIC = ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg")
_FIXED = ("gpomdp", "pgt", "reinforce")


def moments_function(name: str, alpha=None, horizon=None):
    """A function ``(mdp, policy) -> Moments`` for one estimator configuration.

    Parameters
    ----------
    name : str
        ``ugpomdp``, ``alpha_ugpomdp``, ``qpgt``, ``alpha_qpgt``, ``rpg``, ``gpomdp``, ``pgt`` or
        ``reinforce``.
    alpha : float, optional
        Required for ``alpha_*`` (ignored by the others only when None).
    horizon : int, optional
        For the fixed-horizon estimators (default ``round(1/(1-gamma))``).

    Raises
    ------
    ValueError
        Unknown name, or alpha / horizon given where it is not a parameter.
    """
    from .. import exact_moments as em

    if name not in _GEOMETRIC + _FIXED:
        raise ValueError(f"estimator must be one of {', '.join(_GEOMETRIC + _FIXED)}; got {name!r}")
    if name in _FIXED:
        if alpha is not None:
            raise ValueError(f"alpha is not a parameter of {name!r}")
        fn = em.reinforce_moments if name == "reinforce" else em.gpomdp_moments
        return lambda mdp, policy: fn(mdp, policy, horizon)
    if horizon is not None:
        raise ValueError(f"horizon is not a parameter of {name!r} (its horizon is random)")
    if name.startswith("alpha_"):
        if alpha is None:
            raise ValueError(f"alpha is required for {name!r}")
        a = float(alpha)
    else:
        if alpha is not None and float(alpha) != (0.5 if name == "rpg" else 0.0):
            raise ValueError(f"alpha is not a parameter of {name!r}")
        a = 0.5 if name == "rpg" else 0.0
    fn = em.alpha_ugpomdp_moments if name in ("ugpomdp", "alpha_ugpomdp") else em.alpha_qpgt_moments
    return lambda mdp, policy: fn(mdp, policy, a)


def exact_moments(name: str, mdp, policy, alpha=None, horizon=None):
    """Exact :class:`~upg_theory.exact_moments.Moments` of one configuration (see :func:`moments_function`)."""
    return moments_function(name, alpha, horizon)(mdp, policy)
