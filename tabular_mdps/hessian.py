r"""Hessian-vector products of J and the spectral norm :math:`\|\nabla^2 J(\theta)\|_2` without the Hessian.

:func:`~tabular_mdps.evaluation.policy_hessian` forms the whole ``d x d`` Hessian by ``d``
complex-step gradients, each of which factors ``I - gamma P_pi`` again (``O(d)`` factorisations and
an ``O(d^3)`` eigenvalue solve). Here one real factorisation is made once and each product
:math:`\nabla^2 J(\theta) v` is the directional derivative of the exact gradient (eq. 5) along
``v``, taken in forward mode:

.. math::
    \dot\pi = \partial_v \pi,\quad
    \dot V = (I - \gamma P_\pi)^{-1} \textstyle\sum_a \dot\pi(a|s) A(s,a),\quad
    \dot Q = \gamma P \dot V,\quad
    \dot d_\rho = \gamma (I - \gamma P_\pi)^{-\top} \dot P_\pi^{\top} d_\rho,

(:math:`A = Q - V`: the same as :math:`\sum_a \dot\pi Q` because :math:`\sum_a \dot\pi(a|s) = 0`,
with less cancellation), and the derivative of eq. (5)'s centred form
``expected_score(d_rho, Q) / (1 - gamma)`` with respect to the policy *and* to its inputs
``(d_rho, Q)`` is taken by one complex step through that closed form (no solve): every product
costs two solves with the factorisation already made (one of them transposed), two products with
``P`` and ``O(S A)`` (tabular) or ``O(S A d)`` (log-linear) work. No finite differences, so the
product is exact to rounding as the complex-step Hessian is.

:func:`hessian_norm` returns the largest absolute eigenvalue of the symmetric Hessian: for
``d <= DENSE_HESSIAN_MAX_PARAMS`` from the dense complex-step Hessian and ``eigvalsh`` (LAPACK,
backward stable), above by implicitly restarted Lanczos (ARPACK ``eigsh``, ``which="LM"``) on a
:class:`scipy.sparse.linalg.LinearOperator` of these products, with the true relative residual
``||H x - lambda x|| / |lambda|`` of the returned Ritz pair reported. For a symmetric ``H`` and a
unit ``x``, some eigenvalue lies within ``||H x - lambda x||`` of ``lambda`` (Weyl), so the residual
bounds the error of the norm. This is the quantity of Lemma 3 (Assumption 3's smoothness constant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from .evaluation import PolicyEvaluation, check_compatible, policy_hessian
from .model import FiniteMDP
from .policies import LogLinearPolicy

__all__ = ["HessianOperator", "HessianNorm", "hessian_vector_product", "hessian_norm",
           "DENSE_HESSIAN_MAX_PARAMS", "LANCZOS_TOL", "LANCZOS_SEED", "HESSIAN_NORM_METHODS"]

#: ``hessian_norm(method="auto")`` forms the dense Hessian up to this many parameters and runs
#: Lanczos above. The dense path costs ``d`` factorisations (1.6 CPU s at d = 200 on a dense
#: random MDP with S = 50, 14 s at d = 400) and is the independent reference of the Lanczos path;
#: every MDP of the built-in verify suite (at most d = 196, CliffWalking) stays on it, so its
#: results are those of the dense path.
DENSE_HESSIAN_MAX_PARAMS = 256
#: Relative accuracy requested from ARPACK (its test ``||H x - lambda x|| <= tol |lambda|`` on the
#: Ritz estimate); far below the 1e-9 tolerance of the smoothness check's comparison with L, and
#: above the rounding level of the products themselves.
LANCZOS_TOL = 1e-12
#: Seed of the Lanczos start vector (fixed: the norm depends on the MDP and the policy only).
LANCZOS_SEED = 20240601
#: Accepted values of ``method``.
HESSIAN_NORM_METHODS = ("auto", "dense", "lanczos")


class HessianOperator:
    r"""Products :math:`v \mapsto \nabla^2 J(\theta)\,v` from one factorisation of :math:`I - \gamma P_\pi`.

    Parameters
    ----------
    mdp : FiniteMDP
    policy : SoftmaxPolicy or LogLinearPolicy
        Real parameters.
    step : float, default 1e-30
        Complex step of the closed-form last stage (any ``h`` far below the scale of ``theta`` and
        ``v`` gives the derivative to rounding; no subtractive cancellation).

    Attributes
    ----------
    n_params : int
    n_products : int
        Products computed so far (each: two solves with the shared factorisation).
    evaluation : PolicyEvaluation
        The real evaluation whose factorisation, V, Q and d_rho the products reuse.
    """

    def __init__(self, mdp: FiniteMDP, policy: LogLinearPolicy, step: float = 1e-30):
        check_compatible(mdp, policy)
        if np.iscomplexobj(policy.params):
            raise ValueError("policy has complex parameters; Hessian-vector products need real ones")
        self.mdp, self.policy, self.step = mdp, policy, float(step)
        self.theta = np.asarray(policy.params, dtype=np.float64)
        self.n_params = self.theta.size
        self.evaluation = ev = PolicyEvaluation(mdp, policy)
        self._Q, self._adv, self._d = ev.Q, ev.advantage, ev.state_visitation
        self.n_products = 0

    def matvec(self, v) -> np.ndarray:
        """:math:`\\nabla^2 J(\\theta)\\,v`, shape (d,), for a real direction ``v`` (d,)."""
        v = np.asarray(v, dtype=np.float64).reshape(-1)
        if v.size != self.n_params:
            raise ValueError(f"v has {v.size} entries, expected d = {self.n_params}")
        mdp, h, S, A = self.mdp, self.step, self.mdp.n_states, self.mdp.n_actions
        g, R, P = mdp.gamma, self.evaluation.resolvent, mdp.P_matrix
        pol_c = self.policy.with_params(self.theta + 1j * h * v)
        dpi = pol_c.probs.imag / h                                          # d pi / d theta . v
        dV = R.solve(np.sum(dpi * self._adv, axis=1))
        dQ = g * np.asarray(P @ dV).reshape(S, A)
        dd = g * R.solve(np.asarray(P.T @ (self._d[:, None] * dpi).ravel()).ravel(), transpose=True)
        G = pol_c.expected_score(self._d + 1j * h * dd, self._Q + 1j * h * dQ)
        self.n_products += 1
        return np.asarray(G).imag / (h * (1.0 - g))

    def linear_operator(self) -> spla.LinearOperator:
        """This operator as a real symmetric :class:`scipy.sparse.linalg.LinearOperator`."""
        d = self.n_params
        return spla.LinearOperator((d, d), matvec=self.matvec, rmatvec=self.matvec, dtype=np.float64)


def hessian_vector_product(mdp: FiniteMDP, policy: LogLinearPolicy, v) -> np.ndarray:
    r""":math:`\nabla^2 J(\theta)\,v` for one direction (for many, reuse a :class:`HessianOperator`).

    Equal to ``policy_hessian(mdp, policy) @ v`` to rounding, at the cost of one factorisation and
    two solves instead of ``d`` factorisations.
    """
    return HessianOperator(mdp, policy).matvec(v)


@dataclass(frozen=True)
class HessianNorm:
    """:math:`\\|\\nabla^2 J(\\theta)\\|_2` and how it was obtained.

    Attributes
    ----------
    norm : float
        Largest absolute eigenvalue of the (symmetric) Hessian.
    method : str
        ``"dense"`` (complex-step Hessian + ``eigvalsh``) or ``"lanczos"``.
    residual : float or None
        Lanczos: the true relative residual ``||H x - lambda x|| / |lambda|`` of the returned Ritz
        pair (``||H x||`` itself when ``lambda = 0``); ``None`` for the dense path.
    n_products : int
        Hessian-vector products used (the dense path: ``d`` complex-step gradients).
    """

    norm: float
    method: str
    residual: float | None
    n_products: int


def _dense_norm(mdp, policy) -> HessianNorm:
    H = policy_hessian(mdp, policy)
    d = H.shape[0]
    norm = float(np.max(np.abs(np.linalg.eigvalsh(H)))) if d else 0.0
    return HessianNorm(norm=norm, method="dense", residual=None, n_products=d)


def _lanczos_norm(mdp, policy, tol: float, maxiter: int | None) -> HessianNorm:
    op = HessianOperator(mdp, policy)
    d = op.n_params
    if d < 3:
        raise ValueError(f"Lanczos needs d >= 3 parameters (ARPACK needs k < d - 1); got d = {d}: "
                         "use method='dense'")
    v0 = np.random.default_rng(LANCZOS_SEED).standard_normal(d)
    Hv0 = op.matvec(v0)
    if not np.any(Hv0):
        # an exactly zero product from a generic start: check the norm of the operator on a second
        # generic vector before declaring H = 0 (ARPACK stops on an invariant subspace of size 0)
        v1 = np.random.default_rng(LANCZOS_SEED + 1).standard_normal(d)
        if not np.any(op.matvec(v1)):
            return HessianNorm(norm=0.0, method="lanczos", residual=0.0, n_products=op.n_products)
    lam, X = spla.eigsh(op.linear_operator(), k=1, which="LM", v0=v0, tol=tol, maxiter=maxiter)
    lam, x = float(lam[0]), X[:, 0] / np.linalg.norm(X[:, 0])
    r = np.linalg.norm(op.matvec(x) - lam * x)
    residual = float(r / abs(lam)) if lam != 0.0 else float(r)
    return HessianNorm(norm=abs(lam), method="lanczos", residual=residual, n_products=op.n_products)


def hessian_norm(mdp: FiniteMDP, policy: LogLinearPolicy, *, method: str = "auto",
                 dense_max: int = DENSE_HESSIAN_MAX_PARAMS, tol: float = LANCZOS_TOL,
                 maxiter: int | None = None) -> HessianNorm:
    r""":math:`\|\nabla^2 J(\theta)\|_2`, the quantity bounded by L in Lemma 3, exactly or by Lanczos.

    .. math:: \|\nabla^2 J(\theta)\|_2 = \max_i |\lambda_i(\nabla^2 J(\theta))|

    Parameters
    ----------
    mdp : FiniteMDP
    policy : SoftmaxPolicy or LogLinearPolicy
    method : {"auto", "dense", "lanczos"}
        ``"auto"``: dense for ``d <= dense_max``, Lanczos above.
    dense_max : int
        Threshold of ``"auto"`` (default :data:`DENSE_HESSIAN_MAX_PARAMS`).
    tol : float
        ARPACK's relative tolerance (default :data:`LANCZOS_TOL`).
    maxiter : int, optional
        ARPACK's restart cap (its default, ``10 d``, when None); not converging raises
        ``scipy.sparse.linalg.ArpackNoConvergence``.

    Returns
    -------
    HessianNorm
        ``norm``, ``method``, ``residual`` (Lanczos), ``n_products``.
    """
    if method not in HESSIAN_NORM_METHODS:
        raise ValueError(f"method must be one of {', '.join(HESSIAN_NORM_METHODS)}; got {method!r}")
    check_compatible(mdp, policy)
    d = int(np.asarray(policy.params).size)
    if method == "dense" or (method == "auto" and d <= int(dense_max)):
        return _dense_norm(mdp, policy)
    return _lanczos_norm(mdp, policy, float(tol), maxiter)
