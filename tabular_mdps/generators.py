"""Random finite MDPs: dense Dirichlet kernels and Garnet-style sparse kernels.

All generators take ``rng=None`` and draw from ``np.random.default_rng(rng)`` (SPEC 7).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .model import FiniteMDP

__all__ = ["random_mdp", "random_policy_logits"]

#: Above this many states a Garnet kernel is stored sparse by default.
SPARSE_STATES_THRESHOLD = 2000


#: Up to this many (row, state) pairs, distinct successors are drawn as the first ``branching``
#: entries of a random permutation per row (one uniform key per pair); above it, by Floyd's algorithm.
_KEYS_BUDGET = 2**22


def _floyd_distinct_columns(n_rows: int, n_states: int, k: int, rng: np.random.Generator):
    """A uniformly random ``k``-subset of ``{0, ..., n_states-1}`` per row, vectorised over rows.

    Floyd's algorithm (Bentley & Floyd, "Programming pearls: a sample of brilliance", CACM 30(9),
    1987): for ``j = n-k, ..., n-1`` draw ``t`` uniform on ``{0, ..., j}`` and take ``t`` unless it is
    already taken, else ``j``. Every k-subset is equally likely; cost O(n_rows k^2), no rejection.
    """
    cols = np.empty((n_rows, k), dtype=np.int64)
    for i, j in enumerate(range(n_states - k, n_states)):
        t = rng.integers(0, j + 1, size=n_rows)
        taken = (cols[:, :i] == t[:, None]).any(axis=1)
        cols[:, i] = np.where(taken, j, t)
    return cols


def _garnet_rows(n_rows: int, n_states: int, branching: int, rng: np.random.Generator):
    """``n_rows`` distributions on ``n_states`` states, each with ``branching`` random successors."""
    if not 1 <= branching <= n_states:
        raise ValueError(f"branching is {branching}, expected 1 <= branching <= n_states = {n_states}")
    if n_rows * n_states <= _KEYS_BUDGET:
        # distinct successors per row: the first `branching` entries of a random permutation
        keys = rng.random((n_rows, n_states))
        cols = np.argpartition(keys, branching - 1, axis=1)[:, :branching]
    else:
        cols = _floyd_distinct_columns(n_rows, n_states, branching, rng)
    weights = rng.dirichlet(np.ones(branching), size=n_rows)
    return cols, weights


def random_mdp(n_states: int, n_actions: int, gamma: float = 0.9, branching: int | None = None,
               reward_range: tuple[float, float] = (-1.0, 1.0), rho=None, rng=None,
               sparse: bool | None = None) -> FiniteMDP:
    """A random finite MDP.

    Parameters
    ----------
    n_states, n_actions : int
    gamma : float
        Discount factor in [0, 1).
    branching : int, optional
        ``None``: each row ``P(.|s,a)`` is Dirichlet(1, ..., 1) on all states (dense).
        ``k``: Garnet-style rows with ``k`` distinct random successors and Dirichlet(1) weights.
    reward_range : (low, high)
        Rewards are uniform on ``[low, high)``.
    rho : array_like or None
        Initial distribution; ``None`` draws it from Dirichlet(1, ..., 1).
    rng : None, int, or numpy Generator
    sparse : bool, optional
        Store the kernel as CSR (default: only for Garnet kernels with more than 2000 states).

    Returns
    -------
    FiniteMDP
    """
    if n_states < 1 or n_actions < 1:
        raise ValueError(f"need n_states >= 1 and n_actions >= 1, got ({n_states}, {n_actions})")
    lo, hi = reward_range
    if not lo <= hi:
        raise ValueError(f"reward_range is {reward_range}, expected low <= high")
    rng = np.random.default_rng(rng)
    S, A = n_states, n_actions
    if branching is None:
        P = rng.dirichlet(np.ones(S), size=(S, A))
        P_out = P
        if sparse:
            P_out = sp.csr_matrix(P.reshape(S * A, S))
    else:
        cols, w = _garnet_rows(S * A, S, branching, rng)
        rows = np.repeat(np.arange(S * A), branching)
        P_csr = sp.csr_matrix((w.ravel(), (rows, cols.ravel())), shape=(S * A, S))
        use_sparse = sparse if sparse is not None else S > SPARSE_STATES_THRESHOLD
        P_out = P_csr if use_sparse else P_csr.toarray().reshape(S, A, S)
    r = rng.uniform(lo, hi, size=(S, A))
    rho_arr = rng.dirichlet(np.ones(S)) if rho is None else rho
    return FiniteMDP(P_out, r, rho_arr, gamma)


def random_policy_logits(n_states: int, n_actions: int, scale: float = 1.0, rng=None) -> np.ndarray:
    """Gaussian logits ``scale * N(0, 1)`` of shape (S, A); large ``scale`` -> near-deterministic."""
    rng = np.random.default_rng(rng)
    return scale * rng.standard_normal((n_states, n_actions))
