"""The finite MDP model of Section 2.1 and its validation.

A :class:`FiniteMDP` holds the transition kernel ``P`` (S, A, S), the rewards -- on state-action
pairs ``r(s, a)`` (S, A) or on transitions ``R(s, a, s')`` (S, A, S) --, the initial distribution
``rho`` (S,) and the discount factor ``gamma`` in [0, 1). Every field is validated on construction; a malformed field raises :class:`MDPValidationError` (a ``ValueError``)
whose one-line message names the field and, where there is one, the offending index.

Large sparse kernels may be given as a ``scipy.sparse`` matrix of shape (S*A, S) (row ``s*A + a``
holds ``P(.|s, a)``); the solvers of :mod:`tabular_mdps.evaluation` then use sparse factorisations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["FiniteMDP", "MDPValidationError", "ROW_SUM_TOL", "REWARD_SCALE_MAX",
           "SOLVE_ERROR_MAX", "gamma_condition"]

#: Largest accepted ``kappa(gamma) * eps`` (:func:`gamma_condition`): the relative error bound of
#: the value equations' solves. ``(I - gamma P_pi) V = r`` has infinity-norm condition number at
#: most ``kappa = (1 + gamma) / (1 - gamma)`` for every stochastic ``P_pi``, so a backward-stable
#: solve in float64 (unit roundoff ``eps = 2.2e-16``) is accurate to about ``kappa * eps``
#: relative. 1e-6 keeps six significant digits in every V, Q, d_rho, J and gradient; it admits
#: ``1 - gamma >= 4.5e-10`` (``gamma = 1 - 1e-9`` is accepted, ``1 - 1e-16`` refused).
SOLVE_ERROR_MAX = 1e-6

#: Largest accepted ``(r_max / (1 - gamma)^2)^2``. Returns are bounded by ``r_max / (1 - gamma)``,
#: second moments of the estimators by ``G^2 r_max^2 / (1 - gamma)^4`` times constants of eq. (29)
#: (below 1e8 for G^2 <= 4 and the gamma that SOLVE_ERROR_MAX admits, f1/f2 included); 1e-8 * the float64 maximum
#: (about 1.8e300) leaves that room, so whatever the arithmetic forms from the rewards stays finite.
REWARD_SCALE_MAX = 1e-8 * float(np.finfo(np.float64).max)

#: Absolute tolerance on ``|sum_s' P(s'|s,a) - 1|`` and ``|sum_s rho(s) - 1|``. Probabilities written
#: with 15-17 significant digits (JSON, npz) reproduce sums to ~1e-15; 1e-9 leaves room for
#: hand-written files while rejecting any kernel that is visibly not a distribution.
ROW_SUM_TOL = 1e-9


class MDPValidationError(ValueError):
    """A field of a finite MDP is malformed (shape, finiteness, sign, normalisation, range)."""


def _fmt_index(idx: tuple[int, ...]) -> str:
    return ", ".join(str(int(i)) for i in idx)


def _as_float_array(name: str, value, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MDPValidationError(f"{name} is not a numeric array ({exc})") from None
    if arr.ndim != ndim:
        raise MDPValidationError(f"{name} must have {ndim} dimensions, got shape {arr.shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        idx = tuple(bad[0])
        raise MDPValidationError(f"{name}[{_fmt_index(idx)}] is {arr[idx]}, expected a finite number")
    return arr


def _fmt_sum(x: float) -> str:
    """6 significant digits, or all 17 when 6 would print a sum that is off by < 5e-7 as "1"."""
    short = f"{x:.6g}"
    return short if float(short) != 1.0 else f"{x:.17g}"


def _check_distribution_rows(name: str, rows: np.ndarray, shape_prefix: tuple[int, ...]) -> None:
    neg = np.argwhere(rows < 0)
    if neg.size:
        idx = tuple(neg[0])
        raise MDPValidationError(f"{name}[{_fmt_index(idx)}] is {rows[idx]:.6g}, expected >= 0")
    sums = np.asarray(rows.sum(axis=-1))
    off = np.abs(sums - 1.0) > ROW_SUM_TOL          # 0-d for rho: np.argwhere would miss it
    if np.any(off):
        idx = np.unravel_index(int(np.argmax(off)), off.shape)
        where = f"{name}[{_fmt_index(idx)}, :]" if shape_prefix else name
        raise MDPValidationError(f"{where} sums to {_fmt_sum(float(sums[idx]))}, expected 1")


def _validate_sparse_P(P, S: int | None) -> sp.csr_matrix:
    P = sp.csr_matrix(P, dtype=np.float64)
    n_rows, n_cols = P.shape
    if S is not None and n_cols != S:
        raise MDPValidationError(f"P has {n_cols} columns, expected S = {S}")
    if n_rows % n_cols:
        raise MDPValidationError(f"sparse P must have shape (S*A, S), got {P.shape}")
    P.sum_duplicates()
    if not np.all(np.isfinite(P.data)):
        k = int(np.argmax(~np.isfinite(P.data)))
        row = int(np.searchsorted(P.indptr, k, side="right") - 1)
        A = n_rows // n_cols
        raise MDPValidationError(f"P[{row // A}, {row % A}, {P.indices[k]}] is not finite")
    if np.any(P.data < 0):
        k = int(np.argmax(P.data < 0))
        row = int(np.searchsorted(P.indptr, k, side="right") - 1)
        A = n_rows // n_cols
        raise MDPValidationError(
            f"P[{row // A}, {row % A}, {P.indices[k]}] is {P.data[k]:.6g}, expected >= 0")
    sums = np.asarray(P.sum(axis=1)).ravel()
    off = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOL)
    if off.size:
        row = int(off[0])
        A = n_rows // n_cols
        raise MDPValidationError(
            f"P[{row // A}, {row % A}, :] sums to {_fmt_sum(float(sums[row]))}, expected 1")
    return P


def _gather_on_pattern(R: sp.csr_matrix, P: sp.csr_matrix) -> np.ndarray:
    """Values of ``R`` at the nonzeros of ``P`` (canonical CSR), in ``P.data`` order; 0 elsewhere."""
    R = sp.csr_matrix(R, dtype=np.float64)
    if R.shape != P.shape:
        raise MDPValidationError(f"sparse r must have the shape of P {P.shape}, got {R.shape}")
    R.sum_duplicates()
    n_cols = P.shape[1]
    p_rows = np.repeat(np.arange(P.shape[0], dtype=np.int64), np.diff(P.indptr))
    r_rows = np.repeat(np.arange(R.shape[0], dtype=np.int64), np.diff(R.indptr))
    p_keys = p_rows * n_cols + P.indices
    r_keys = r_rows * n_cols + R.indices               # sorted: canonical CSR
    pos = np.searchsorted(r_keys, p_keys)
    pos_c = np.minimum(pos, max(r_keys.size - 1, 0))
    hit = (pos < r_keys.size) & (r_keys[pos_c] == p_keys) if r_keys.size else np.zeros(p_keys.size, bool)
    out = np.zeros(P.data.size)
    out[hit] = R.data[pos_c[hit]]
    return out


def _transition_rewards(r, P_mat, S: int, A: int):
    """Validate rewards on transitions; returns ``R`` aligned with ``P_mat`` (see FiniteMDP.R)."""
    if sp.issparse(r):
        if not sp.issparse(P_mat):
            R = _as_float_array("r", r.toarray(), 2).reshape(S, A, S)
            return np.where(P_mat.reshape(S, A, S) > 0, R, 0.0)
        data = _gather_on_pattern(r, P_mat)
        if not np.all(np.isfinite(data)):
            raise MDPValidationError("sparse r has a non-finite value on a transition of P")
        return sp.csr_matrix((data, P_mat.indices.copy(), P_mat.indptr.copy()), shape=P_mat.shape)
    R = _as_float_array("r", r, 3)
    if R.shape != (S, A, S):
        raise MDPValidationError(f"r must have shape (S, A) or (S, A, S) = ({S}, {A}, {S}), "
                                 f"got {R.shape}")
    if sp.issparse(P_mat):
        return sp.csr_matrix((_gather_on_pattern(sp.csr_matrix(R.reshape(S * A, S)), P_mat),
                              P_mat.indices.copy(), P_mat.indptr.copy()), shape=P_mat.shape)
    return np.where(P_mat.reshape(S, A, S) > 0, R, 0.0)


def _reward_moments(R, P_mat, S: int, A: int) -> tuple[np.ndarray, np.ndarray, float]:
    """``(r_bar, r2_bar, r_max)``: E[R | s, a], E[R^2 | s, a] and max |R| over P's support."""
    if sp.issparse(R):
        w1 = sp.csr_matrix((P_mat.data * R.data, R.indices, R.indptr), shape=R.shape)
        w2 = sp.csr_matrix((P_mat.data * R.data ** 2, R.indices, R.indptr), shape=R.shape)
        r_bar = np.asarray(w1.sum(axis=1)).reshape(S, A)
        r2_bar = np.asarray(w2.sum(axis=1)).reshape(S, A)
        r_max = float(np.max(np.abs(R.data))) if R.data.size else 0.0
        return r_bar, r2_bar, r_max
    P3 = P_mat.reshape(S, A, S)
    r_bar = np.einsum("sat,sat->sa", P3, R)
    r2_bar = np.einsum("sat,sat->sa", P3, R * R)
    return r_bar, r2_bar, float(np.max(np.abs(R)))


def gamma_condition(gamma: float) -> float:
    r"""Worst-case condition number :math:`(1+\gamma)/(1-\gamma)` of :math:`I - \gamma P_\pi`.

    :math:`\|I - \gamma P_\pi\|_\infty \le 1 + \gamma` and :math:`\|(I - \gamma P_\pi)^{-1}
    \|_\infty = 1/(1-\gamma)` for every row-stochastic :math:`P_\pi` (Neumann series), so this bounds
    the sensitivity of every linear solve of :mod:`tabular_mdps.evaluation`.
    """
    g = float(gamma)
    return (1.0 + g) / (1.0 - g) if g < 1.0 else math.inf


def _check_gamma(gamma) -> float:
    try:
        g = float(gamma)
    except (TypeError, ValueError):
        raise MDPValidationError(f"gamma is {gamma!r}, expected a number in [0, 1)") from None
    if not (0.0 <= g < 1.0):
        raise MDPValidationError(f"gamma is {g}, expected 0 <= gamma < 1")
    eps = float(np.finfo(np.float64).eps)
    if gamma_condition(g) * eps > SOLVE_ERROR_MAX:
        least = 2.0 * eps / SOLVE_ERROR_MAX
        raise MDPValidationError(
            f"gamma is {g!r}, too close to 1 for float64: the value equations (I - gamma P) V = r "
            f"have condition number up to (1 + gamma)/(1 - gamma) = {gamma_condition(g):.3g}, "
            f"so solves would keep fewer than 6 significant digits; use 1 - gamma >= {least:.2g}")
    return g


def _check_reward_scale(r_max: float, gamma: float) -> None:
    """Refuse rewards whose returns' second moments the float64 arithmetic cannot carry.

    Values, gradients (eq. 5) and the bounds of eq. (29) scale as ``r_max / (1 - gamma)`` and its
    square over ``(1 - gamma)^2``; the check requires ``(r_max / (1 - gamma)^2)^2`` to stay below
    :data:`REWARD_SCALE_MAX`, so rewards of +-1e308 (whose squares overflow) are refused here
    rather than failing deep inside a solver.
    """
    with np.errstate(over="ignore"):
        scale = np.float64(r_max) / np.float64(1.0 - gamma) ** 2
        square = scale * scale
    if not (np.isfinite(square) and square <= REWARD_SCALE_MAX):
        raise MDPValidationError(
            f"rewards up to |r| = {r_max:.6g} with gamma = {gamma!r} are too large for float64: "
            f"(r_max / (1 - gamma)^2)^2 = {float(square):.3g} exceeds {REWARD_SCALE_MAX:.3g}; "
            "rescale the rewards")


@dataclass(frozen=True, eq=False)
class FiniteMDP:
    """A finite discounted MDP ``{S, A, P, r, gamma, rho}`` (Section 2.1).

    Parameters
    ----------
    P : array_like, shape (S, A, S), or scipy.sparse matrix, shape (S*A, S)
        Transition kernel, ``P[s, a, s'] = P(s' | s, a)``; every row non-negative and summing to 1
        within :data:`ROW_SUM_TOL`.
    r : array_like, shape (S, A) or (S, A, S), or scipy.sparse matrix, shape (S*A, S)
        Rewards on state-action pairs ``r(s, a)`` (S, A), or on transitions ``R(s, a, s')``
        (S, A, S; for a sparse ``P`` also a sparse (S*A, S) matrix read on ``P``'s nonzeros).
        A reward on a transition of probability zero is never observed and is stored as 0.
    rho : array_like, shape (S,)
        Initial state distribution.
    gamma : float
        Discount factor, ``0 <= gamma < 1`` and far enough from 1 that the value equations' solves
        keep six significant digits (:data:`SOLVE_ERROR_MAX`: ``1 - gamma >= 4.5e-10``).

    Notes
    -----
    Instances are immutable: the stored arrays are read-only copies. ``P_matrix`` is the (S*A, S)
    view used by the solvers (dense ndarray or CSR matrix); ``P`` is the dense (S, A, S) array and is
    only available for dense MDPs (a sparse kernel with millions of states would not fit in memory).

    ``r`` is always the (S, A) table of expected rewards ``r(s, a) = sum_s' P(s'|s,a) R(s,a,s')``,
    which is all that V, Q, J and the policy gradient depend on. With rewards on transitions, ``R``
    holds them (dense (S, A, S), or CSR (S*A, S) with exactly ``P_matrix``'s pattern, ``R.data``
    aligned with ``P_matrix.data``), and ``r2`` holds ``E[R^2 | s, a]``, which second moments of the
    estimators need; with rewards on pairs ``R`` is None and ``r2 = r**2``.
    """

    P_matrix: np.ndarray | sp.csr_matrix
    r: np.ndarray
    rho: np.ndarray
    gamma: float
    R: np.ndarray | sp.csr_matrix | None = field(init=False)
    r2: np.ndarray = field(init=False)
    n_states: int = field(init=False)
    n_actions: int = field(init=False)

    def __init__(self, P, r, rho, gamma):
        rho_arr = _as_float_array("rho", rho, 1)
        S = rho_arr.shape[0]
        if S == 0:
            raise MDPValidationError("rho is empty, expected at least one state")
        if sp.issparse(P):
            P_mat = _validate_sparse_P(P, S)
            A = P_mat.shape[0] // S
        else:
            P_arr = _as_float_array("P", P, 3)
            S_, A, S2 = P_arr.shape
            if S_ != S2:
                raise MDPValidationError(f"P must have shape (S, A, S), got {P_arr.shape}")
            if S_ != S:
                raise MDPValidationError(f"P has {S_} states but rho has {S}")
            if A == 0:
                raise MDPValidationError("P has no actions, expected A >= 1")
            _check_distribution_rows("P", P_arr, (S, A))
            P_mat = P_arr.reshape(S * A, S)
            P_mat.setflags(write=False)
        self._set_rewards_and_gamma(P_mat, rho_arr, r, gamma, S, A)

    def _set_rewards_and_gamma(self, P_mat, rho_arr, r, gamma, S: int, A: int) -> None:
        """Validate and store ``r`` and ``gamma`` on the validated, read-only ``P_mat`` and ``rho_arr``."""
        R = None
        if sp.issparse(r) or np.ndim(r) == 3:
            R = _transition_rewards(r, P_mat, S, A)
            with np.errstate(over="ignore"):   # huge rewards: refused by _check_reward_scale
                r_arr, r2_arr, r_max = _reward_moments(R, P_mat, S, A)
            if sp.issparse(R):
                R.data.setflags(write=False)
            else:
                R.setflags(write=False)
        else:
            r_arr = _as_float_array("r", r, 2)
            if r_arr.shape != (S, A):
                raise MDPValidationError(
                    f"r must have shape (S, A) = ({S}, {A}) or (S, A, S), got {r_arr.shape}")
            with np.errstate(over="ignore"):   # huge rewards: refused by _check_reward_scale
                r2_arr, r_max = r_arr * r_arr, float(np.max(np.abs(r_arr)))
        _check_distribution_rows("rho", rho_arr, ())
        g = _check_gamma(gamma)
        _check_reward_scale(r_max, g)
        for arr in (r_arr, r2_arr, rho_arr):
            arr.setflags(write=False)
        object.__setattr__(self, "P_matrix", P_mat)
        object.__setattr__(self, "r", r_arr)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "r2", r2_arr)
        object.__setattr__(self, "_r_max", r_max)
        object.__setattr__(self, "rho", rho_arr)
        object.__setattr__(self, "gamma", g)
        object.__setattr__(self, "n_states", S)
        object.__setattr__(self, "n_actions", A)

    # ------------------------------------------------------------------ views
    @property
    def is_sparse(self) -> bool:
        """Whether the transition kernel is stored as a scipy.sparse matrix."""
        return sp.issparse(self.P_matrix)

    @property
    def P(self) -> np.ndarray:
        """Dense transition kernel, shape (S, A, S) (dense MDPs only)."""
        if self.is_sparse:
            raise MDPValidationError(
                "P is stored sparse; use P_matrix (S*A, S) or to_dense() for a small MDP")
        return self.P_matrix.reshape(self.n_states, self.n_actions, self.n_states)

    @property
    def has_transition_rewards(self) -> bool:
        """Whether rewards were given on transitions ``R(s, a, s')`` (then ``R`` is not None)."""
        return self.R is not None

    @property
    def r_max(self) -> float:
        """``max |r(s, a)|``, or ``max |R(s, a, s')|`` over the transitions of P (Section 2.1)."""
        return self._r_max

    @property
    def shape(self) -> tuple[int, int]:
        """``(S, A)``."""
        return self.n_states, self.n_actions

    @property
    def _P_any(self):
        """The kernel in a form the constructor accepts: CSR (S*A, S) or dense (S, A, S)."""
        return self.P_matrix if self.is_sparse else self.P

    @property
    def _r_any(self):
        """The rewards in a form the constructor accepts (R when on transitions, else r)."""
        return self.r if self.R is None else self.R

    def to_dense(self) -> "FiniteMDP":
        """This MDP with a dense kernel (a no-op for dense MDPs)."""
        if not self.is_sparse:
            return self
        shape3 = (self.n_states, self.n_actions, self.n_states)
        P = self.P_matrix.toarray().reshape(shape3)
        r = self.r if self.R is None else self.R.toarray().reshape(shape3)
        return FiniteMDP(P, r, self.rho, self.gamma)

    def to_sparse(self) -> "FiniteMDP":
        """This MDP with a CSR kernel of shape (S*A, S)."""
        if self.is_sparse:
            return self
        return FiniteMDP(sp.csr_matrix(self.P_matrix), self._r_any, self.rho, self.gamma)

    def _replace(self, r, gamma) -> "FiniteMDP":
        """This kernel and rho (validated and read-only: not checked again) with ``r`` and ``gamma``."""
        out = object.__new__(FiniteMDP)
        out._set_rewards_and_gamma(self.P_matrix, self.rho, r, gamma, self.n_states, self.n_actions)
        return out

    def with_gamma(self, gamma: float) -> "FiniteMDP":
        """The same MDP with another discount factor (validated as the constructor does)."""
        return self._replace(self._r_any, gamma)

    def with_rewards(self, r) -> "FiniteMDP":
        """The same MDP with other rewards, (S, A) or (S, A, S) (validated as the constructor does)."""
        return self._replace(r, self.gamma)

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        return (f"FiniteMDP(S={self.n_states}, A={self.n_actions}, gamma={self.gamma}, "
                f"{kind}, r_max={self.r_max:.4g}"
                f"{', rewards on transitions' if self.R is not None else ''})")
