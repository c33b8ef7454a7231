"""Exact policy evaluation by linear solves (Section 2.1-2.2, eqs. (1)-(5)).

For a policy ``pi`` write ``P_pi[s, s'] = sum_a pi(a|s) P(s'|s, a)`` and ``r_pi(s) = sum_a pi(a|s) r(s, a)``.
Then, with one factorisation of ``I - gamma P_pi`` (LU; for very large sparse kernels without a
small bandwidth, a Krylov solver to a stated residual, see :mod:`tabular_mdps.linalg`),

.. math::
    V = (I - \\gamma P_\\pi)^{-1} r_\\pi, \\quad Q = r + \\gamma P V, \\quad J = \\rho^\\top V,
    \\quad d_\\rho^\\top = (1-\\gamma)\\,\\rho^\\top (I - \\gamma P_\\pi)^{-1},

and the policy gradient is eq. (5),
``G = (1-gamma)^{-1} sum_{s,a} d_rho(s) pi(a|s) Q(s,a) grad log pi(a|s)``, evaluated in the
centred form ``sum d_rho pi (Q - V) phi`` with the mean taken relative to the most likely action
(:meth:`~tabular_mdps.policies.LogLinearPolicy.expected_score`), which keeps its relative accuracy
for near-deterministic policies (where G and the Hessian are tiny). The Hessian of J is obtained
by complex-step differentiation of this exact gradient (exact to rounding: no subtractive
cancellation, unlike finite differences).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .linalg import Resolvent, resolvent
from .model import FiniteMDP
from .policies import LogLinearPolicy

__all__ = ["Evaluation", "evaluate", "policy_gradient", "policy_hessian", "state_kernel",
           "state_action_kernel", "check_compatible"]


def check_compatible(mdp: FiniteMDP, policy: LogLinearPolicy) -> None:
    """Raise ``ValueError`` if the policy's (S, A) does not match the MDP's."""
    if (policy.n_states, policy.n_actions) != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"policy is for (S, A) = ({policy.n_states}, {policy.n_actions}) but the "
                         f"MDP has (S, A) = ({mdp.n_states}, {mdp.n_actions})")


def _policy_matrix(pi: np.ndarray, sparse: bool):
    """``Pi[s, s*A + a] = pi(a|s)``, shape (S, S*A)."""
    S, A = pi.shape
    if sparse:
        rows = np.repeat(np.arange(S), A)
        cols = np.arange(S * A)
        return sp.csr_matrix((pi.ravel(), (rows, cols)), shape=(S, S * A))
    out = np.zeros((S, S * A), dtype=pi.dtype)
    out[np.repeat(np.arange(S), A), np.arange(S * A)] = pi.ravel()
    return out


def state_kernel(mdp: FiniteMDP, pi: np.ndarray):
    """``P_pi[s, s'] = sum_a pi(a|s) P(s'|s,a)``, shape (S, S), dense or CSR like the MDP."""
    if mdp.is_sparse:
        return (_policy_matrix(pi, True) @ mdp.P_matrix).tocsr()
    return np.einsum("sa,sat->st", pi, mdp.P)


def state_action_kernel(mdp: FiniteMDP, pi: np.ndarray):
    """The state-action chain ``K[(s,a), (s',a')] = P(s'|s,a) pi(a'|s')``, shape (S*A, S*A).

    Dense or CSR like the MDP. This is the kernel of every recursion on state-action pairs used
    for the exact moments of the estimators.
    """
    if mdp.is_sparse:
        return (mdp.P_matrix @ _policy_matrix(pi, True)).tocsr()
    S, A = pi.shape
    return np.einsum("sat,tb->satb", mdp.P, pi).reshape(S * A, S * A)


@dataclass(frozen=True)
class Evaluation:
    """Exact quantities of one policy on one MDP (all from one factorisation).

    Attributes
    ----------
    V : (S,) state values, eq. (1).
    Q : (S, A) action values.
    advantage : (S, A) ``Q - V``.
    J : float, ``rho^T V``.
    state_visitation : (S,) ``d_rho``, sums to 1.
    occupancy : (S, A) ``d_rho(s) pi(a|s)``.
    """

    V: np.ndarray
    Q: np.ndarray
    advantage: np.ndarray
    J: float
    state_visitation: np.ndarray
    occupancy: np.ndarray


def _evaluate(mdp: FiniteMDP, pi: np.ndarray, res: Resolvent | None = None):
    g = mdp.gamma
    if res is None:
        res = resolvent(state_kernel(mdp, pi), g)
    r_pi = np.sum(pi * mdp.r, axis=1)
    V = res.solve(r_pi)
    Q = mdp.r + g * (mdp.P_matrix @ V).reshape(mdp.n_states, mdp.n_actions)
    d = (1.0 - g) * res.solve(mdp.rho, transpose=True)
    return V, Q, d


def evaluate(mdp: FiniteMDP, policy: LogLinearPolicy) -> Evaluation:
    """Evaluate ``policy`` on ``mdp`` exactly: V, Q, advantage, J, d_rho and the occupancy.

    Parameters
    ----------
    mdp : FiniteMDP
    policy : SoftmaxPolicy or LogLinearPolicy

    Returns
    -------
    Evaluation
    """
    check_compatible(mdp, policy)
    pi = policy.probs
    V, Q, d = _evaluate(mdp, pi)
    J = mdp.rho @ V
    return Evaluation(V=V, Q=Q, advantage=Q - V[:, None], J=J.real if np.isrealobj(J) else J,
                      state_visitation=d, occupancy=d[:, None] * pi)


def policy_gradient(mdp: FiniteMDP, policy: LogLinearPolicy) -> np.ndarray:
    """Exact policy gradient ``G(theta) = grad J(theta)`` by eq. (5), shape (d,).

    .. math:: G = \\frac{1}{1-\\gamma} \\sum_{s,a} d_\\rho(s)\\pi(a|s) Q(s,a) \\nabla\\log\\pi(a|s)

    Works for complex parameters (complex-step differentiation).
    """
    check_compatible(mdp, policy)
    pi = policy.probs
    V, Q, d = _evaluate(mdp, pi)
    # = score_sum(d pi Q) / (1-gamma), evaluated in the cancellation-free centred form
    return policy.expected_score(d, Q) / (1.0 - mdp.gamma)


def policy_hessian(mdp: FiniteMDP, policy: LogLinearPolicy, step: float = 1e-30) -> np.ndarray:
    """Exact Hessian of J, shape (d, d), by complex-step differentiation of eq. (5).

    .. math:: \\nabla^2 J(\\theta)\\, e_j = \\operatorname{Im} G(\\theta + i h e_j) / h

    Complex-step has no subtractive cancellation, so ``h = 1e-30`` gives the derivative to rounding
    error; the result is symmetrised (its asymmetry is at the level of rounding). Costs ``d``
    gradient evaluations.
    """
    check_compatible(mdp, policy)
    theta = np.asarray(policy.params, dtype=np.float64)
    d = theta.size
    H = np.empty((d, d))
    for j in range(d):
        tj = theta.astype(np.complex128)
        tj[j] += 1j * step
        H[:, j] = policy_gradient(mdp, policy.with_params(tj)).imag / step
    return 0.5 * (H + H.T)
