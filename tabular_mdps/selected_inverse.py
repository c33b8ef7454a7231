r"""Selected entries of the inverse of a sparse matrix with a narrow level structure.

Some exact quantities need, for every state ``s``, entries ``(M^{-1})(t, s)`` at the neighbours
``t`` of ``s`` only -- S columns of a dense inverse if obtained by solves, ``O(S nnz(LU))`` work
and an ``S x S`` result. When the graph of ``M`` has a narrow breadth-first level structure
(chains, grids, corridors: the sparse kernels whose LU fill is affordable), the entries on and next
to the block diagonal come from block-tridiagonal selected inversion instead:

* :func:`level_blocks` orders the nodes by breadth-first levels from a pseudo-peripheral node of
  each connected component (edges only join equal or consecutive levels) and merges consecutive
  levels into blocks of at least :data:`MIN_BLOCK` nodes, so ``M`` is block tridiagonal;
* :func:`inverse_entries` runs the forward elimination of the block LU
  (``Sigma_i = D_i - L_(i-1) Sigma_(i-1)^{-1} U_(i-1)``, each ``Sigma_i`` LU-factored once, with
  partial pivoting, and ``g_i = Sigma_i^{-1}`` -- a diagonal block of the inverse sought) and the backward recursion of the selected inverse
  ``G_(i,i) = g_i - G_(i,i+1) L_i g_i``, ``G_(i+1,i) = -G_(i+1,i+1) L_i g_i``,
  ``G_(i,i+1) = -g_i U_i G_(i+1,i+1)`` with ``g_i = Sigma_i^{-1}`` (the recursive Green's function
  algorithm; Erisman & Tinney, *Comm. ACM* 18(3), 1975, for the selected-inverse idea), keeping
  only the requested entries of each block column as it is completed.

Work ``~ 7 sum_i b_i^3`` flops and memory ``8 sum_i b_i^2`` bytes (the stored ``g_i``) plus a few
blocks for blocks of sizes ``b_i`` (:func:`block_cost`); never an ``n x n`` array. The blocks ``g_i`` are diagonal
blocks of inverses of Schur complements; for the nonsingular M-matrices ``I - c P`` (and block
triangular matrices with such diagonal blocks) these Schur complements are again nonsingular
M-matrices, so no growth occurs.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

__all__ = ["MIN_BLOCK", "level_blocks", "block_cost", "inverse_entries"]

#: Consecutive breadth-first levels are merged into blocks of at least this many nodes (a chain
#: has levels of one node; per-block overhead of the recursion is then amortised).
MIN_BLOCK = 48


def _bfs_levels(G: sp.csr_matrix, root: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes reached from ``root`` in breadth-first order and their levels (distances)."""
    order, pred = breadth_first_order(G, root, directed=False, return_predecessors=True)
    lv = [0] * G.shape[0]
    pr = pred.tolist()
    for v in order[1:].tolist():      # a predecessor precedes its successors in BFS order
        lv[v] = lv[pr[v]] + 1
    return order, np.asarray(lv, dtype=np.int64)[order]


def level_blocks(G, min_block: int = MIN_BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """A node order and block boundaries in which the (symmetrised) pattern of ``G`` is block tridiagonal.

    Parameters
    ----------
    G : scipy.sparse matrix, shape (n, n)
        Only the pattern is used, as an undirected graph.
    min_block : int
        Consecutive levels are merged until a block has at least this many nodes.

    Returns
    -------
    perm : ndarray of int, shape (n,)
        New position -> original node.
    bounds : ndarray of int, shape (n_blocks + 1,)
        Block ``i`` holds the new positions ``bounds[i]:bounds[i+1]``. Every edge of ``G`` joins
        nodes of the same or of consecutive blocks.
    """
    G = sp.csr_matrix(G)
    n = G.shape[0]
    n_comp, labels = connected_components(G, directed=False)
    first = np.full(n_comp, n, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(n))             # smallest node of each component
    comp_size = np.bincount(labels, minlength=n_comp)
    perm_parts, sizes = [], []
    for c in range(n_comp):
        root = int(first[c])
        if comp_size[c] == 1:
            perm_parts.append(np.array([root]))
            sizes.append(1)
            continue
        order, _ = _bfs_levels(G, root)
        order, level = _bfs_levels(G, int(order[-1]))       # from a pseudo-peripheral node
        perm_parts.append(order)
        sizes.extend(np.bincount(level).tolist())
    perm = np.concatenate(perm_parts) if perm_parts else np.zeros(0, dtype=np.int64)
    bounds, acc = [0], 0
    for size in sizes:                                      # merge consecutive levels
        acc += size
        if acc >= min_block:
            bounds.append(bounds[-1] + acc)
            acc = 0
    if acc:
        bounds.append(bounds[-1] + acc)
    return perm.astype(np.int64), np.asarray(bounds, dtype=np.int64)


def block_cost(bounds) -> tuple[float, float]:
    """Estimated ``(flops, bytes)`` of :func:`inverse_entries` for these block boundaries."""
    b = np.diff(np.asarray(bounds, dtype=np.float64))
    # per block: LU (2/3 b^3), g = Sigma^{-1} (2 b^3), three b^3 products in the backward sweep
    flops = 7.0 * float(np.sum(b ** 3))
    nbytes = 8.0 * float(np.sum(b ** 2) + 4.0 * np.max(b, initial=0.0) ** 2)
    return flops, nbytes


def _block_of(idx: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    return np.searchsorted(bounds, idx, side="right") - 1


def _forward(Mp: sp.csr_matrix, bounds: np.ndarray) -> list:
    """Block LU elimination: ``g_i = Sigma_i^{-1}``, ``Sigma_i = D_i - (L_(i-1) g_(i-1)) U_(i-1)``.

    Only the ``g_i`` are stored; products with the sparse ``L_i``, ``U_i`` cost ``O(nnz b)``.
    """
    nb = len(bounds) - 1
    g = [None] * nb
    for i in range(nb):
        b0, b1 = bounds[i], bounds[i + 1]
        sigma = Mp[b0:b1, b0:b1].toarray()
        if i:
            a = bounds[i - 1]
            sigma -= (Mp[b0:b1, a:b0] @ g[i - 1]) @ Mp[a:b0, b0:b1]
        lu = sla.lu_factor(sigma, check_finite=False)
        g[i] = sla.lu_solve(lu, np.eye(b1 - b0), check_finite=False)
    return g


def inverse_entries(M, rows, cols, perm: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """``(M^{-1})[rows[k], cols[k]]`` for every k, by block-tridiagonal selected inversion.

    Parameters
    ----------
    M : scipy.sparse matrix, shape (n, n)
        Non-singular, block tridiagonal in the order ``perm`` with blocks ``bounds``
        (from :func:`level_blocks` of a pattern containing that of ``M``).
    rows, cols : array_like of int, shape (k,)
        Requested entries, original indices; each pair must lie in the same or consecutive blocks.
    perm, bounds
        From :func:`level_blocks`.

    Returns
    -------
    ndarray, shape (k,)
    """
    n = M.shape[0]
    inv = np.empty(n, dtype=np.int64)
    inv[perm] = np.arange(n)
    Mp = sp.csr_matrix(M)[perm][:, perm].tocsr()
    coo = Mp.tocoo()
    if coo.nnz and np.max(np.abs(_block_of(coo.row, bounds) - _block_of(coo.col, bounds))) > 1:
        raise ValueError("M is not block tridiagonal in the given level blocks")
    r = inv[np.asarray(rows, dtype=np.int64)]
    c = inv[np.asarray(cols, dtype=np.int64)]
    rb, cb = _block_of(r, bounds), _block_of(c, bounds)
    if r.size and np.max(np.abs(rb - cb)) > 1:
        raise ValueError("a requested entry lies outside the block tridiagonal band")
    order = np.argsort(cb, kind="stable")
    starts = np.searchsorted(cb[order], np.arange(len(bounds)))
    out = np.empty(r.size)
    g = _forward(Mp, bounds)
    nb = len(bounds) - 1
    G_next = G_up = None              # G_(i+1,i+1) and G_(i,i+1) from the previous step
    for i in range(nb - 1, -1, -1):
        b0, b1 = bounds[i], bounds[i + 1]
        if i + 1 < nb:
            Y = Mp[b1:bounds[i + 2], b0:b1] @ g[i]                     # L_i g_i
            G_down = -(G_next @ Y)                                       # G_(i+1,i)
            G_ii = g[i] - G_up @ Y
        else:
            G_down, G_ii = None, g[i]
        if i:                                                            # G_(i-1,i)
            G_up_new = -((g[i - 1] @ Mp[bounds[i - 1]:b0, b0:b1]) @ G_ii)
        else:
            G_up_new = None
        sel = order[starts[i]:starts[i + 1]]
        for blk, off in ((G_up_new, -1), (G_ii, 0), (G_down, 1)):
            k = sel[rb[sel] == i + off]
            if k.size:
                out[k] = blk[r[k] - bounds[i + off], c[k] - b0]
        g[i] = None
        G_next, G_up = G_ii, G_up_new
    return out
