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
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .linalg import Resolvent, resolvent
from .model import FiniteMDP
from .policies import LogLinearPolicy

__all__ = ["Evaluation", "PolicyEvaluation", "evaluate", "policy_gradient", "policy_hessian",
           "state_kernel", "state_action_kernel", "check_compatible"]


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


class PolicyEvaluation:
    """Exact quantities of one policy on one MDP, computed on first use from one factorisation.

    ``I - gamma P_pi`` is factored once (:attr:`resolvent`); V, Q, d_rho, J and the gradient of
    eq. (5) all reuse it, so asking for the value and the gradient of an iterate costs one
    factorisation and two solves (``evaluate`` followed by ``policy_gradient`` costs two
    factorisations).

    Parameters
    ----------
    mdp : FiniteMDP
    policy : SoftmaxPolicy or LogLinearPolicy
        Real or complex parameters (complex-step differentiation).

    Attributes (lazy, cached)
    -------------------------
    resolvent : Resolvent of ``I - gamma P_pi``.
    V, Q, advantage, J, state_visitation, occupancy : as in :class:`Evaluation`.
    gradient : (d,) ``grad J``, eq. (5), in the centred form.
    """

    def __init__(self, mdp: FiniteMDP, policy: LogLinearPolicy):
        check_compatible(mdp, policy)
        self.mdp = mdp
        self.policy = policy
        self.pi = policy.probs

    @cached_property
    def resolvent(self) -> Resolvent:
        return resolvent(state_kernel(self.mdp, self.pi), self.mdp.gamma)

    @cached_property
    def V(self) -> np.ndarray:
        return self.resolvent.solve(np.sum(self.pi * self.mdp.r, axis=1))

    @cached_property
    def Q(self) -> np.ndarray:
        mdp = self.mdp
        return mdp.r + mdp.gamma * (mdp.P_matrix @ self.V).reshape(mdp.n_states, mdp.n_actions)

    @cached_property
    def state_visitation(self) -> np.ndarray:
        return (1.0 - self.mdp.gamma) * self.resolvent.solve(self.mdp.rho, transpose=True)

    @property
    def advantage(self) -> np.ndarray:
        return self.Q - self.V[:, None]

    @property
    def occupancy(self) -> np.ndarray:
        return self.state_visitation[:, None] * self.pi

    @cached_property
    def J(self):
        J = self.mdp.rho @ self.V
        return J.real if np.isrealobj(J) else J

    @cached_property
    def gradient(self) -> np.ndarray:
        # = score_sum(d pi Q) / (1-gamma), evaluated in the cancellation-free centred form;
        # V and Q before d_rho, the order of the solves of evaluate
        Q = self.Q
        return self.policy.expected_score(self.state_visitation, Q) / (1.0 - self.mdp.gamma)

    def evaluation(self) -> Evaluation:
        """The frozen :class:`Evaluation` record of these quantities."""
        return Evaluation(V=self.V, Q=self.Q, advantage=self.advantage, J=self.J,
                          state_visitation=self.state_visitation, occupancy=self.occupancy)


def evaluate(mdp: FiniteMDP, policy: LogLinearPolicy) -> Evaluation:
    """Evaluate ``policy`` on ``mdp`` exactly: V, Q, advantage, J, d_rho and the occupancy.

    Parameters
    ----------
    mdp : FiniteMDP
    policy : SoftmaxPolicy or LogLinearPolicy

    Returns
    -------
    Evaluation
        (:class:`PolicyEvaluation` gives the same quantities and the gradient from one
        factorisation.)
    """
    return PolicyEvaluation(mdp, policy).evaluation()


def policy_gradient(mdp: FiniteMDP, policy: LogLinearPolicy) -> np.ndarray:
    """Exact policy gradient ``G(theta) = grad J(theta)`` by eq. (5), shape (d,).

    .. math:: G = \\frac{1}{1-\\gamma} \\sum_{s,a} d_\\rho(s)\\pi(a|s) Q(s,a) \\nabla\\log\\pi(a|s)

    Works for complex parameters (complex-step differentiation).
    """
    return PolicyEvaluation(mdp, policy).gradient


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
