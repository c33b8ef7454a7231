"""The finite MDP model of Section 2.1 and its validation.

A :class:`FiniteMDP` holds the transition kernel ``P`` (S, A, S), the reward table ``r`` (S, A), the
initial distribution ``rho`` (S,) and the discount factor ``gamma`` in [0, 1). Every field is
validated on construction; a malformed field raises :class:`MDPValidationError` (a ``ValueError``)
whose one-line message names the field and, where there is one, the offending index.

Large sparse kernels may be given as a ``scipy.sparse`` matrix of shape (S*A, S) (row ``s*A + a``
holds ``P(.|s, a)``); the solvers of :mod:`tabular_mdps.evaluation` then use sparse factorisations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["FiniteMDP", "MDPValidationError", "ROW_SUM_TOL"]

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


@dataclass(frozen=True, eq=False)
class FiniteMDP:
    """A finite discounted MDP ``{S, A, P, r, gamma, rho}`` (Section 2.1).

    Parameters
    ----------
    P : array_like, shape (S, A, S), or scipy.sparse matrix, shape (S*A, S)
        Transition kernel, ``P[s, a, s'] = P(s' | s, a)``; every row non-negative and summing to 1
        within :data:`ROW_SUM_TOL`.
    r : array_like, shape (S, A)
        Deterministic rewards ``r(s, a)``; ``r_max = max |r|``.
    rho : array_like, shape (S,)
        Initial state distribution.
    gamma : float
        Discount factor, ``0 <= gamma < 1``.

    Notes
    -----
    Instances are immutable: the stored arrays are read-only copies. ``P_matrix`` is the (S*A, S)
    view used by the solvers (dense ndarray or CSR matrix); ``P`` is the dense (S, A, S) array and is
    only available for dense MDPs (a sparse kernel with millions of states would not fit in memory).
    """

    P_matrix: np.ndarray | sp.csr_matrix
    r: np.ndarray
    rho: np.ndarray
    gamma: float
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
        r_arr = _as_float_array("r", r, 2)
        if r_arr.shape != (S, A):
            raise MDPValidationError(f"r must have shape (S, A) = ({S}, {A}), got {r_arr.shape}")
        _check_distribution_rows("rho", rho_arr, ())
        try:
            g = float(gamma)
        except (TypeError, ValueError):
            raise MDPValidationError(f"gamma is {gamma!r}, expected a number in [0, 1)") from None
        if not (0.0 <= g < 1.0):
            raise MDPValidationError(f"gamma is {g}, expected 0 <= gamma < 1")
        for arr in (r_arr, rho_arr):
            arr.setflags(write=False)
        object.__setattr__(self, "P_matrix", P_mat)
        object.__setattr__(self, "r", r_arr)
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
    def r_max(self) -> float:
        """``max_{s,a} |r(s, a)|`` (the r_max of Section 2.1)."""
        return float(np.max(np.abs(self.r)))

    @property
    def shape(self) -> tuple[int, int]:
        """``(S, A)``."""
        return self.n_states, self.n_actions

    @property
    def _P_any(self):
        """The kernel in a form the constructor accepts: CSR (S*A, S) or dense (S, A, S)."""
        return self.P_matrix if self.is_sparse else self.P

    def to_dense(self) -> "FiniteMDP":
        """This MDP with a dense kernel (a no-op for dense MDPs)."""
        if not self.is_sparse:
            return self
        P = self.P_matrix.toarray().reshape(self.n_states, self.n_actions, self.n_states)
        return FiniteMDP(P, self.r, self.rho, self.gamma)

    def to_sparse(self) -> "FiniteMDP":
        """This MDP with a CSR kernel of shape (S*A, S)."""
        if self.is_sparse:
            return self
        return FiniteMDP(sp.csr_matrix(self.P_matrix), self.r, self.rho, self.gamma)

    def with_gamma(self, gamma: float) -> "FiniteMDP":
        """The same MDP with another discount factor."""
        return FiniteMDP(self._P_any, self.r, self.rho, gamma)

    def with_rewards(self, r) -> "FiniteMDP":
        """The same MDP with another reward table."""
        return FiniteMDP(self._P_any, r, self.rho, self.gamma)

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        return (f"FiniteMDP(S={self.n_states}, A={self.n_actions}, gamma={self.gamma}, "
                f"{kind}, r_max={self.r_max:.4g})")
