"""The optimal value ``J* = max_pi rho^T V^pi`` of a finite MDP (the J* of Section 2.2).

Three methods, used to cross-check one another:

* ``"lp"`` — the occupancy-measure linear program (Puterman, *Markov Decision Processes*, 1994,
  Section 6.9; the normalised form of e.g. Altman, *Constrained MDPs*, 1999, Chapter 3),

  .. math::
      \\max_{\\mu \\ge 0} \\sum_{s,a} r(s,a)\\,\\mu(s,a) \\quad\\text{s.t.}\\quad
      \\sum_a \\mu(s',a) = (1-\\gamma)\\rho(s') + \\gamma \\sum_{s,a} P(s'|s,a)\\,\\mu(s,a),

  whose feasible points are exactly the normalised discounted occupancies
  ``mu(s, a) = d_rho^pi(s) pi(a|s)`` (they sum to 1), so that ``J* = sum r mu / (1 - gamma)``
  (because ``J(pi) = (1-gamma)^{-1} sum_{s,a} d_rho^pi(s) pi(a|s) r(s,a)``, cf. eq. (5));
  solved with cvxpy (HiGHS, else Clarabel);
* ``"pi"`` — Howard's policy iteration with exact policy evaluation by linear solves (works for
  sparse kernels of any size the resolvent handles);
* ``"vi"`` — value iteration to a stated sup-norm accuracy, then exact evaluation of its greedy
  policy.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .linalg import resolvent
from .model import FiniteMDP

__all__ = ["LPSolverError", "OptimalResult", "optimal_value", "policy_iteration", "value_iteration", "lp_optimal",
           "greedy_policy", "evaluate_deterministic", "LP_MAX_VARIABLES"]

#: Above this many variables (S*A) the LP is not attempted; ``optimal_value(method="lp")`` warns and
#: falls back to policy iteration.
LP_MAX_VARIABLES = 200_000


class LPSolverError(RuntimeError):
    """The LP solver could not solve the occupancy LP of a valid MDP (its status is named)."""


@dataclass(frozen=True)
class OptimalResult:
    """The solution of the control problem ``max_pi J(pi)``.

    Attributes
    ----------
    J_star : float
        ``J* = rho^T V*``.
    V_star : (S,) optimal state values.
    policy : (S,) int
        A deterministic optimal policy (action index per state).
    occupancy : (S, A)
        Normalised discounted occupancy ``mu(s,a) = d_rho(s) 1{a = policy(s)}`` of an optimal policy
        (for ``"lp"``: the LP's optimal ``mu``); non-negative, sums to 1.
    method : str
    iterations : int
        Policy-improvement steps (``"pi"``, and the completion step of ``"lp"``) or sweeps (``"vi"``).
    """

    J_star: float
    V_star: np.ndarray
    policy: np.ndarray
    occupancy: np.ndarray
    method: str
    iterations: int


# ---------------------------------------------------------------------- building blocks
def _P_of(mdp: FiniteMDP, policy: np.ndarray):
    """``P_pi`` (S, S) and ``r_pi`` (S,) of a deterministic policy, dense or CSR like the MDP."""
    S, A = mdp.shape
    rows = np.arange(S) * A + policy
    return mdp.P_matrix[rows], mdp.r[np.arange(S), policy]


def evaluate_deterministic(mdp: FiniteMDP, policy: np.ndarray):
    """Exact ``V`` and ``d_rho`` of a deterministic policy (one factorisation, two solves).

    Returns
    -------
    V : (S,), d_rho : (S,)
    """
    policy = np.asarray(policy, dtype=np.int64)
    K, r_pi = _P_of(mdp, policy)
    res = resolvent(K, mdp.gamma)
    V = res.solve(r_pi)
    d = (1.0 - mdp.gamma) * res.solve(mdp.rho, transpose=True)
    return V, d


def _q_values(mdp: FiniteMDP, V: np.ndarray) -> np.ndarray:
    return mdp.r + mdp.gamma * np.asarray(mdp.P_matrix @ V).reshape(mdp.shape)


def greedy_policy(mdp: FiniteMDP, V: np.ndarray, current: np.ndarray | None = None,
                  tol: float = 0.0) -> np.ndarray:
    """``argmax_a Q(s, a)`` with ``Q = r + gamma P V``; keeps ``current[s]`` unless beaten by > ``tol``.

    Keeping the incumbent on (near-)ties is what makes policy iteration terminate under rounding.
    """
    Q = _q_values(mdp, V)
    best = np.argmax(Q, axis=1)
    if current is None:
        return best
    S = mdp.n_states
    improve = Q[np.arange(S), best] > Q[np.arange(S), current] + tol
    return np.where(improve, best, current)


def _occupancy(mdp: FiniteMDP, policy: np.ndarray, d: np.ndarray) -> np.ndarray:
    mu = np.zeros(mdp.shape)
    mu[np.arange(mdp.n_states), policy] = d
    return mu


def _improvement_tol(mdp: FiniteMDP) -> float:
    # values are O(r_max / (1 - gamma)); differences below ~100 ulps of that scale are rounding
    return 100.0 * np.finfo(float).eps * max(mdp.r_max, 1e-300) / (1.0 - mdp.gamma)


def policy_iteration(mdp: FiniteMDP, policy0=None, max_iter: int = 10_000) -> OptimalResult:
    """Howard's policy iteration with exact evaluation (Puterman 1994, Section 6.4).

    Parameters
    ----------
    mdp : FiniteMDP (dense or sparse)
    policy0 : (S,) int, optional
        Starting deterministic policy (default: greedy for the immediate reward).
    max_iter : int
        Cap on improvement steps (PI terminates in finitely many; the cap guards against misuse).
    """
    S, A = mdp.shape
    pol = np.argmax(mdp.r, axis=1) if policy0 is None else np.asarray(policy0, dtype=np.int64)
    if pol.shape != (S,) or np.any((pol < 0) | (pol >= A)):
        raise ValueError(f"policy0 must be {S} action indices in [0, {A}), got {policy0!r}")
    tol = _improvement_tol(mdp)
    for it in range(1, max_iter + 1):
        V, d = evaluate_deterministic(mdp, pol)
        new = greedy_policy(mdp, V, current=pol, tol=tol)
        if np.array_equal(new, pol):
            return OptimalResult(J_star=float(mdp.rho @ V), V_star=V, policy=pol,
                                 occupancy=_occupancy(mdp, pol, d), method="pi", iterations=it)
        pol = new
    raise RuntimeError(f"policy iteration did not stop within max_iter = {max_iter} steps")


def value_iteration(mdp: FiniteMDP, tol: float = 1e-10, max_iter: int = 1_000_000) -> OptimalResult:
    """Value iteration until ``||V_{k+1} - V_k||_inf <= tol (1-gamma) / (2 gamma)``.

    The greedy policy of the last iterate is then ``tol``-optimal in sup norm (Puterman 1994,
    Theorem 6.3.1); it is evaluated exactly, so ``V_star`` is that policy's exact value and
    ``V* - tol <= V_star <= V*``.
    """
    g = mdp.gamma
    V = np.zeros(mdp.n_states)
    stop = tol * (1.0 - g) / (2.0 * g) if g > 0 else np.inf
    for it in range(1, max_iter + 1):
        V_new = np.max(_q_values(mdp, V), axis=1)
        delta = np.max(np.abs(V_new - V))
        V = V_new
        if delta <= stop:
            break
    else:
        raise RuntimeError(f"value iteration did not reach tol = {tol} within {max_iter} sweeps")
    pol = greedy_policy(mdp, V)
    Vp, d = evaluate_deterministic(mdp, pol)
    return OptimalResult(J_star=float(mdp.rho @ Vp), V_star=Vp, policy=pol,
                         occupancy=_occupancy(mdp, pol, d), method="vi", iterations=it)


@contextlib.contextmanager
def _quiet_stdout():
    """Silence file descriptor 1 (HiGHS prints a banner from C++ on first use, which would corrupt
    machine-read standard output); Python-level ``sys.stdout`` is flushed first and restored."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):  # no real fd 1 (e.g. embedded interpreter)
        yield
        return
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _default_solver(cp) -> str:
    installed = cp.installed_solvers()
    for name in ("HIGHS", "CLARABEL"):
        if name in installed:
            return name
    raise RuntimeError(f"no LP solver among HIGHS, CLARABEL is installed (have {installed})")


def _solve_lp(cp, problem, solver: str, gamma: float) -> None:
    """``problem.solve`` with every solver failure as one :class:`LPSolverError`."""
    hint = (f"at gamma = {gamma!r} the LP's constraints are nearly singular (condition up to "
            f"{(1 + gamma) / (1 - gamma):.2g}); " if gamma > 1 - 1e-6 else "")
    try:
        with _quiet_stdout():
            problem.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise LPSolverError(f"LP solver {solver} failed ({str(exc).splitlines()[0]}); {hint}"
                            "policy iteration (method='pi') computes J* by linear solves") from None
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or problem.variables()[0].value is None:
        raise LPSolverError(f"LP solver {solver} returned status {problem.status!r}; {hint}"
                            "policy iteration (method='pi') computes J* by linear solves")


def lp_optimal(mdp: FiniteMDP, solver: str | None = None) -> OptimalResult:
    """Solve the occupancy-measure LP (module docstring) with cvxpy.

    ``J_star`` and ``occupancy`` are the LP's. The deterministic policy takes ``argmax_a mu(s, a)``
    where ``sum_a mu(s, a) > 0``; on states an optimal policy never visits from ``rho`` the LP is
    silent, so the policy there (and ``V_star`` everywhere) is completed by exact policy iteration
    started from the LP's policy (typically zero or one improvement step; ``iterations`` counts them).
    """
    import cvxpy as cp

    S, A = mdp.shape
    g = mdp.gamma
    if S * A > LP_MAX_VARIABLES:
        raise ValueError(f"LP has S*A = {S * A} variables > LP_MAX_VARIABLES = {LP_MAX_VARIABLES}")
    Pm = sp.csr_matrix(mdp.P_matrix)                      # (S*A, S)
    E = sp.kron(sp.identity(S), np.ones((1, A)), format="csr")  # E[s', (s,a)] = 1{s = s'}
    Aeq = (E - g * Pm.T).tocsr()
    # J* is positively homogeneous in r: the LP sees rewards scaled into [-1, 1], so that the
    # solver's absolute tolerances mean the same for rewards of 1e-3 and of 1e140
    scale = mdp.r_max if mdp.r_max > 0 else 1.0
    c = mdp.r.ravel() / scale
    mu = cp.Variable(S * A, nonneg=True)
    problem = cp.Problem(cp.Maximize(c @ mu), [Aeq @ mu == (1.0 - g) * mdp.rho])
    solver = _default_solver(cp) if solver is None else solver
    _solve_lp(cp, problem, solver, g)
    if problem.status == cp.OPTIMAL_INACCURATE:
        warnings.warn(f"LP solver {solver} reports an inaccurate optimum", RuntimeWarning, stacklevel=2)
    occ = np.clip(np.asarray(mu.value, dtype=float).reshape(S, A), 0.0, None)
    J_star = float(mdp.r.ravel() @ occ.ravel()) / (1.0 - g)
    pol0 = np.argmax(occ, axis=1)
    unvisited = occ.sum(axis=1) <= 1e-12
    if np.any(unvisited):
        pol0[unvisited] = np.argmax(mdp.r, axis=1)[unvisited]
    pi_res = policy_iteration(mdp, policy0=pol0)
    return OptimalResult(J_star=J_star, V_star=pi_res.V_star, policy=pi_res.policy,
                         occupancy=occ, method="lp", iterations=pi_res.iterations - 1)


def optimal_value(mdp: FiniteMDP, method: str = "lp", **kwargs) -> OptimalResult:
    """``J* = max_pi rho^T V^pi`` with an optimal deterministic policy, V* and the occupancy.

    Parameters
    ----------
    mdp : FiniteMDP
    method : {"lp", "pi", "vi"}
        ``"lp"``: occupancy-measure LP (:func:`lp_optimal`); for more than :data:`LP_MAX_VARIABLES`
        variables it warns and falls back to ``"pi"``. ``"pi"``: :func:`policy_iteration`.
        ``"vi"``: :func:`value_iteration`.
    **kwargs
        Passed to the method (``solver=`` for LP, ``policy0=`` for PI, ``tol=`` for VI).

    Returns
    -------
    OptimalResult
    """
    if method == "lp":
        S, A = mdp.shape
        if S * A > LP_MAX_VARIABLES:
            warnings.warn(f"optimal_value: LP with S*A = {S * A} variables exceeds LP_MAX_VARIABLES = "
                          f"{LP_MAX_VARIABLES}; using policy iteration instead", UserWarning,
                          stacklevel=2)
            return policy_iteration(mdp)
        return lp_optimal(mdp, **kwargs)
    if method == "pi":
        return policy_iteration(mdp, **kwargs)
    if method == "vi":
        return value_iteration(mdp, **kwargs)
    raise ValueError(f"method is {method!r}, expected 'lp', 'pi' or 'vi'")
