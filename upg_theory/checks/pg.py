r"""Policy gradient, eq. (10), with a batch of ``m`` sampled trajectories per step and exact diagnostics.

.. math::
    \theta^{(k+1)} = \theta^{(k)} + \eta\,\widehat G^{(k)}, \qquad
    \widehat G^{(k)} = \frac1m\sum_{i=1}^m g(\tau_i \mid \theta^{(k)})

At every iterate the exact :math:`J(\theta^{(k)})` and :math:`\|\nabla J(\theta^{(k)})\|^2` are
recorded (linear solves, eq. 5), so that the quantity bounded by Corollary 2,
:math:`\mathbb{E}\|\nabla J(\theta_U)\|^2 = \frac1K\sum_{k<K}\mathbb{E}\|\nabla J(\theta^{(k)})\|^2`,
is estimated without any evaluation noise: the only randomness is that of the iterates.
Independent runs draw from ``SeedSequence.spawn`` children of one seed, so results do not
depend on how runs are distributed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tabular_mdps import PolicyEvaluation, SoftmaxPolicy

__all__ = ["PGRun", "run_pg", "run_pg_many", "resolve_estimator", "exact_point"]


@dataclass(frozen=True)
class PGRun:
    """Trace of one PG run.

    Attributes
    ----------
    J : ndarray, shape (K + 1,)
        Exact :math:`J(\\theta^{(k)})`, ``k = 0..K``.
    grad_norm_sq : ndarray, shape (K + 1,)
        Exact :math:`\\|\\nabla J(\\theta^{(k)})\\|^2`.
    theta_final : ndarray, shape (S, A)
        :math:`\\theta^{(K)}`.
    n_transitions : int
        Total number of state-action pairs sampled (sum of trajectory lengths).
    eta, K, m : float, int, int
    estimator : str
        Registry name of the estimator.
    params : dict
        Estimator parameters.
    """

    J: np.ndarray
    grad_norm_sq: np.ndarray
    theta_final: np.ndarray
    n_transitions: int
    eta: float
    K: int
    m: int
    estimator: str
    params: dict

    @property
    def mean_grad_norm_sq(self) -> float:
        r""":math:`\frac1K\sum_{k=0}^{K-1}\|\nabla J(\theta^{(k)})\|^2` (the :math:`\theta_U` average of eq. 16/20)."""
        return float(np.mean(self.grad_norm_sq[:-1]))


def resolve_estimator(estimator, **params):
    """An estimator object from a registry name (with ``params``) or an estimator object itself."""
    if isinstance(estimator, str):
        from .. import estimators

        return estimators.make(estimator, **params)
    if params:
        raise ValueError("params can only be given together with an estimator name")
    if not hasattr(estimator, "sample"):
        raise ValueError(f"estimator must be a registry name or an estimator object; got {estimator!r}")
    return estimator


def _check_int(value, name, low):
    if isinstance(value, bool) or int(value) != value or value < low:
        raise ValueError(f"{name} must be an integer >= {low}; got {value!r}")
    return int(value)


def exact_point(mdp, pol) -> tuple[float, float]:
    r"""Exact ``(J, ||grad J||^2)`` of one iterate, from one :class:`~tabular_mdps.PolicyEvaluation`.

    Parameters
    ----------
    mdp : tabular_mdps.FiniteMDP
    pol : tabular_mdps.SoftmaxPolicy

    Returns
    -------
    tuple of float
        ``J`` and the squared norm of eq. (5)'s gradient, both from one factorisation of
        :math:`I - \gamma P_\pi`.
    """
    ev = PolicyEvaluation(mdp, pol)
    G = ev.gradient
    return float(ev.J), float(G @ G)


def run_pg(mdp, theta0, estimator, eta: float, K: int, m: int = 1, rng=None, *, start=None,
           **params) -> PGRun:
    r"""Run PG (eq. 10) for ``K`` steps with a batch of ``m`` trajectories per step.

    Parameters
    ----------
    mdp : tabular_mdps.FiniteMDP
    theta0 : array_like, shape (S, A)
        Initial tabular softmax logits :math:`\theta^{(0)}`.
    estimator : str or estimator object
        Registry name (``params`` are passed to :func:`upg_theory.estimators.make`) or an object
        with ``.sample(mdp, policy, n, rng)``.
    eta : float
        Step size (positive).
    K : int
        Number of updates (iterates :math:`\theta^{(0)}, \dots, \theta^{(K)}` are recorded).
    m : int, default 1
        Batch size.
    rng : None, int or Generator
    start : tuple of float, optional
        ``(J, ||grad J||^2)`` of ``theta0`` (:func:`exact_point`), when the caller has it: runs
        from one start share its evaluation instead of factorising again (same numbers).
    **params
        Estimator parameters (``alpha``, ``horizon``).

    Returns
    -------
    PGRun

    Notes
    -----
    Work per iterate: one :class:`~tabular_mdps.PolicyEvaluation` (``J`` and the gradient from
    one factorisation) and one batch of ``m`` trajectories, whose sampler reuses the MDP's
    kernel tables (:func:`upg_theory.sampling.kernel_tables`) and builds only the policy's.
    """
    est = resolve_estimator(estimator, **params)
    if not (np.isfinite(eta) and eta > 0):
        raise ValueError(f"eta must be a positive number; got {eta!r}")
    K = _check_int(K, "K", 1)
    m = _check_int(m, "m", 1)
    theta = np.array(theta0, dtype=np.float64)
    if theta.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"theta0 must have shape ({mdp.n_states}, {mdp.n_actions}); got {theta.shape}")
    rng = np.random.default_rng(rng)
    J = np.empty(K + 1)
    g2 = np.empty(K + 1)
    n_transitions = 0
    for k in range(K + 1):
        pol = SoftmaxPolicy(theta)
        J[k], g2[k] = start if (k == 0 and start is not None) else exact_point(mdp, pol)
        if k == K:
            break
        s = est.sample(mdp, pol, m, rng=rng)
        n_transitions += int(np.sum(s.lengths))
        theta = theta + eta * np.mean(s.grads, axis=0).reshape(theta.shape)
    return PGRun(J=J, grad_norm_sq=g2, theta_final=theta, n_transitions=n_transitions, eta=float(eta),
                 K=K, m=m, estimator=getattr(est, "name", str(estimator)),
                 params=dict(getattr(est, "params", {})))


def run_pg_many(mdp, theta0, estimator, eta: float, K: int, m: int = 1, R: int = 10, rng=None,
                *, start=None, **params) -> list[PGRun]:
    """``R`` independent runs of :func:`run_pg`, seeded by ``default_rng(rng).spawn(R)``.

    The exact point of ``theta0`` is computed once (or taken from ``start``) and shared by the
    runs.

    Returns
    -------
    list of PGRun
    """
    R = _check_int(R, "R", 1)
    est = resolve_estimator(estimator, **params)
    children = np.random.default_rng(rng).spawn(R)
    if start is None:
        theta = np.asarray(theta0, dtype=np.float64)
        if theta.shape == (mdp.n_states, mdp.n_actions):   # else run_pg names the shape
            start = exact_point(mdp, SoftmaxPolicy(theta))
    return [run_pg(mdp, theta0, est, eta, K, m, rng=child, start=start) for child in children]
