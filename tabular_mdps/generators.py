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


def _garnet_rows(n_rows: int, n_states: int, branching: int, rng: np.random.Generator):
    """``n_rows`` distributions on ``n_states`` states, each with ``branching`` random successors."""
    if not 1 <= branching <= n_states:
        raise ValueError(f"branching is {branching}, expected 1 <= branching <= n_states = {n_states}")
    # distinct successors per row: the first `branching` entries of a random permutation
    keys = rng.random((n_rows, n_states)) if n_states <= 4096 else None
    if keys is not None:
        cols = np.argpartition(keys, branching - 1, axis=1)[:, :branching]
    else:  # large S: rejection-free sampling of distinct columns row by row in bulk
        cols = np.empty((n_rows, branching), dtype=np.int64)
        for i in range(n_rows):
            cols[i] = rng.choice(n_states, size=branching, replace=False)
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
