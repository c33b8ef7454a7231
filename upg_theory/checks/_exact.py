"""Exact moments of an estimator configuration by name (dispatch to :mod:`upg_theory.exact_moments`).

The checks that need only exact values call the exact-moment functions directly, so they do not
depend on the sampler; Monte Carlo comparisons go through :func:`upg_theory.estimators.make`.
"""

from __future__ import annotations

__all__ = ["exact_moments", "moments_function", "softmax_scores", "second_moment_dense"]

import numpy as np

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


# ----------------------------------------------------------------------------- small dense instances
def softmax_scores(theta) -> tuple:
    r"""``(pi, Psi)`` of a tabular softmax policy, complex-step safe (no conjugation, no ``abs``).

    ``pi`` is (..., S, A); ``Psi[..., x, y] = psi_x . psi_y`` (..., SA, SA) is the Gram matrix of the
    scores :math:`\psi_{(s,a)} = e_{(s,a)} - \sum_b \pi(b|s) e_{(s,b)}`: nonzero only within a
    state, where it is :math:`\delta_{ab} - \pi_a - \pi_b + \|\pi_s\|^2`. Leading axes of
    ``theta`` are a batch (each slice is computed with exactly the operations of one instance).
    """
    theta = np.asarray(theta)
    *lead, S, A = theta.shape
    z = theta - np.max(theta.real, axis=-1, keepdims=True)
    e = np.exp(z)
    pi = e / e.sum(axis=-1, keepdims=True)
    sq = np.sum(pi * pi, axis=-1)
    blocks = np.eye(A) - pi[..., :, :, None] - pi[..., :, None, :] + sq[..., None, None]
    Psi = np.zeros((*lead, S * A, S * A), dtype=blocks.dtype)
    for s in range(S):
        Psi[..., s * A:(s + 1) * A, s * A:(s + 1) * A] = blocks[..., s, :, :]
    return pi, Psi


def _solve(M, b):
    """``M^{-1} b`` for stacked matrices ``M`` (..., n, n) and vectors ``b`` (..., n)."""
    return np.linalg.solve(M, b[..., None])[..., 0]


def _mT(M):
    return np.swapaxes(M, -1, -2)


def _diag(M):
    return np.diagonal(M, axis1=-2, axis2=-1)


def _return_moments_dense(K, r, beta, p):
    r"""``m1, M2``: mean and second moment of :math:`\sum_{u<H}\beta^u r(x_u)` from each pair,
    :math:`P(H > u) = p^u` (``m1 = r + beta p K m1``, ``M2 = r^2 + 2 beta p r K m1 + beta^2 p K M2``)."""
    eye = np.eye(K.shape[-1])
    m1 = _solve(eye - beta * p * K, r)
    M2 = _solve(eye - beta * beta * p * K, r * r + 2.0 * beta * p * r * (K @ m1[..., None])[..., 0])
    return m1, M2


def second_moment_dense(P, r, rho, theta, gamma: float, name: str, alpha=None):
    r""":math:`\mathbb{E}\|g\|^2` of a geometric-horizon estimator on a small dense instance, in
    closed form and complex-step safe (for exact gradients of the tightness objective).

    Pair rewards ``r`` (S, A), kernel ``P`` (S, A, S), initial ``rho``, softmax logits ``theta``;
    dense solves of size S*A. Leading axes of the arguments (the same on all four) are a batch of
    instances, e.g. the complex-step directions of one gradient. With :math:`p` the continuation
    probability, :math:`\beta` the reward discount, :math:`K` the state-action chain,
    :math:`\mu_0 = \rho\otimes\pi`, :math:`R_c = (I - cK)^{-1}` (applied by solves) and
    ``m1, M2`` of :func:`_return_moments_dense`:

    * ``qpgt`` family, eq. (13): :math:`\mathbb{E}\|g\|^2 = (1-\gamma)^{-2}\sum_x o(x)\Psi_{xx}M_2(x)`
      with the occupancy :math:`o = (1-\gamma)\mu_0 R_\gamma` (``p = gamma^(1-alpha)`` for ``H_2``);
    * ``ugpomdp`` family, eq. (12), in the PGT form :math:`g=\sum_{i<H}\beta^i Z_i\psi_i`:
      :math:`\sum_x D(x)\Psi_{xx}M_2(x) + 2\sum_y D(y)\,[A(y) + B(y)]`, where
      :math:`D = \mu_0 R_{\beta^2 p}`, :math:`B(y) = [R_{\beta^2p}C_2^\top]_{yy} - C_2[y,y]`
      with :math:`C_2 = \Psi\,\mathrm{diag}(M_2)`, and :math:`A(y) = [R_{\beta^2p}\,
      (r\odot(R_{\beta p} - I)C_1^\top)]_{yy}` with :math:`C_1 = \Psi\,\mathrm{diag}(m_1)` (the
      pairs :math:`i < j` of the double sum, split at :math:`j` by the Markov property).

    Checked against :mod:`upg_theory.exact_moments` in ``tests/test_checks.py``.
    """
    from ..exact_moments import check_alpha
    from ..sampling import continuation

    P = np.asarray(P)
    *lead, S, A, _ = P.shape
    a = 0.5 if name == "rpg" else (check_alpha(alpha) if name.startswith("alpha_") else 0.0)
    g = float(gamma)
    p, _ = continuation(g, a)
    beta = 1.0 if a == 0.0 else (0.0 if g == 0.0 else float(np.exp(a * np.log(g))))
    pi, Psi = softmax_scores(theta)
    K = np.einsum("...sat,...tb->...satb", P, pi).reshape(*lead, S * A, S * A)
    mu0 = (np.asarray(rho)[..., :, None] * pi).reshape(*lead, S * A)
    rv = np.asarray(r).reshape(*lead, S * A)
    m1, M2 = _return_moments_dense(K, rv, beta, p)
    eye = np.eye(S * A)
    dPsi = _diag(Psi)
    if name in ("qpgt", "alpha_qpgt", "rpg"):
        occ = (1.0 - g) * _solve(_mT(eye - g * K), mu0)
        return np.sum(occ * dPsi * M2, axis=-1) / (1.0 - g) ** 2
    if name not in ("ugpomdp", "alpha_ugpomdp"):
        raise ValueError(f"estimator must be a geometric-horizon one; got {name!r}")
    M_2 = eye - beta * beta * p * K
    D = _solve(_mT(M_2), mu0)
    C2 = Psi * M2[..., None, :]
    B = _diag(np.linalg.solve(M_2, _mT(C2))) - _diag(C2)
    C1 = Psi * m1[..., None, :]
    Q = np.linalg.solve(eye - beta * p * K, _mT(C1)) - _mT(C1)
    Adiag = _diag(np.linalg.solve(M_2, rv[..., :, None] * Q))
    return np.sum(D * dPsi * M2, axis=-1) + 2.0 * np.sum(D * (Adiag + B), axis=-1)
