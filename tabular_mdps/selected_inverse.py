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
  (``Sigma_i = D_i - L_(i-1) Sigma_(i-1)^{-1} U_(i-1)``, each ``Sigma_i`` LU-factored once with
  partial pivoting, ``g_i = Sigma_i^{-1}`` -- a diagonal block of the inverse sought) and the
  backward recursion of the selected inverse ``G_(i,i) = g_i - G_(i,i+1) L_i g_i``,
  ``G_(i+1,i) = -G_(i+1,i+1) L_i g_i``, ``G_(i,i+1) = -g_i U_i G_(i+1,i+1)`` (the recursive
  Green's function algorithm; Erisman & Tinney, *Comm. ACM* 18(3), 1975, for the selected-inverse
  idea), keeping only the requested entries of each block column as it is completed;
* :func:`triangular_inverse_entries` runs the same recursion for ``B = [[A, C], [0, D]]`` on the
  three parts of its block upper triangular blocks (:class:`_Tri`), giving entries of ``A^{-1}``,
  ``D^{-1}`` and ``-A^{-1} C D^{-1}`` in one elimination at about half the cost.

Work ``~ 7 sum_i b_i^3`` flops and memory ``8 sum_i b_i^2`` bytes (the stored ``g_i``) plus a few
blocks, for blocks of sizes ``b_i`` (:func:`block_cost`, :func:`triangular_block_cost`); never an
``n x n`` array. The ``g_i`` are inverses of Schur complements; for the nonsingular M-matrices
``I - c P`` these Schur complements are again nonsingular M-matrices (and for block triangular
matrices with such diagonal blocks the diagonal parts are), so no growth occurs.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

__all__ = ["MIN_BLOCK", "level_blocks", "block_cost", "inverse_entries",
           "triangular_block_cost", "triangular_inverse_entries"]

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


def triangular_block_cost(bounds) -> tuple[float, float]:
    """Estimated ``(flops, bytes)`` of :func:`triangular_inverse_entries` (blocks of ``A``)."""
    b = np.diff(np.asarray(bounds, dtype=np.float64))
    # per block: two LU + inverses (8/3 b^3 each), -X^-1 Y Z^-1 (4 b^3), three triangular
    # products of four b^3 matrix products each in the backward sweep (24 b^3)
    flops = 33.0 * float(np.sum(b ** 3))
    nbytes = 8.0 * float(3.0 * np.sum(b ** 2) + 12.0 * np.max(b, initial=0.0) ** 2)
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


class _Tri:
    """The 2 x 2 block upper triangular matrix ``[[X, Y], [0, Z]]`` (``Z is X`` when equal).

    Products, differences and inverses of such matrices are again of this form, so the
    recursion of :func:`inverse_entries` runs on the three parts (four dense products of size
    b instead of eight, and ``Z`` is not recomputed when it equals ``X``).
    """

    __slots__ = ("X", "Y", "Z")

    def __init__(self, X, Y, Z):
        self.X, self.Y, self.Z = X, Y, Z

    @property
    def same(self) -> bool:
        return self.Z is self.X

    def __matmul__(self, o: "_Tri") -> "_Tri":
        X = self.X @ o.X
        Z = X if self.same and o.same else self.Z @ o.Z
        return _Tri(X, self.X @ o.Y + self.Y @ o.Z, Z)

    def __sub__(self, o: "_Tri") -> "_Tri":
        X = self.X - o.X
        Z = X if self.same and o.same else self.Z - o.Z
        return _Tri(X, self.Y - o.Y, Z)

    def __neg__(self) -> "_Tri":
        X = -self.X
        return _Tri(X, -self.Y, X if self.same else -self.Z)

    def inverse(self) -> "_Tri":
        """``[[X^-1, -X^-1 Y Z^-1], [0, Z^-1]]`` (each part LU-factored once)."""
        eye = np.eye(self.X.shape[0])
        Xi = sla.lu_solve(sla.lu_factor(self.X, check_finite=False), eye, check_finite=False)
        Zi = Xi if self.same else sla.lu_solve(sla.lu_factor(self.Z, check_finite=False), eye,
                                               check_finite=False)
        return _Tri(Xi, -(Xi @ self.Y) @ Zi, Zi)


def _requests(requests, inv: np.ndarray, bounds: np.ndarray) -> list:
    """Permuted indices, row blocks and per-column-block order of each request."""
    out = []
    for part, rows, cols in requests:
        if part not in ("A", "D", "W"):
            raise ValueError(f"part is {part!r}, expected 'A', 'D' or 'W'")
        r, c = inv[np.asarray(rows, dtype=np.int64)], inv[np.asarray(cols, dtype=np.int64)]
        rb, cb = _block_of(r, bounds), _block_of(c, bounds)
        if r.size and np.max(np.abs(rb - cb)) > 1:
            raise ValueError("a requested entry lies outside the block tridiagonal band")
        order = np.argsort(cb, kind="stable")
        out.append((part, r, c, rb, order, np.searchsorted(cb[order], np.arange(len(bounds)))))
    return out


def _tri_forward(block, nb: int):
    """``g_i = Sigma_i^{-1}`` (:class:`_Tri`) and the sparse ``L_i = B(i+1, i)``, ``U_i = B(i, i+1)``."""
    g, L, U = [None] * nb, [None] * nb, [None] * nb
    for i in range(nb):
        sigma = block(i, i, dense=True)
        if i:
            L[i - 1], U[i - 1] = block(i, i - 1), block(i - 1, i)
            sigma = sigma - (L[i - 1] @ g[i - 1]) @ U[i - 1]
        g[i] = sigma.inverse()
    return g, L, U


def triangular_inverse_entries(A, C, D, requests, perm: np.ndarray, bounds: np.ndarray) -> list:
    r"""Entries of the blocks of ``B^{-1}`` for ``B = [[A, C], [0, D]]`` by selected inversion.

    .. math:: B^{-1} = \begin{pmatrix} A^{-1} & -A^{-1} C D^{-1} \\ 0 & D^{-1} \end{pmatrix}

    The recursion of :func:`inverse_entries` on ``B`` with the two copies of each level block
    side by side, carried out on the parts of the block triangular blocks (:class:`_Tri`):
    about half the work, and a third when ``D is A``.

    Parameters
    ----------
    A, C, D : scipy.sparse matrices, shape (n, n)
        ``A``, ``D`` non-singular; all block tridiagonal in the order ``perm`` / ``bounds``.
        Pass the same object for ``D`` as for ``A`` when they are equal.
    requests : list of (part, rows, cols)
        ``part`` is ``"A"`` (entries of ``A^{-1}``), ``"D"`` (``D^{-1}``) or ``"W"``
        (``-A^{-1} C D^{-1}``); rows and cols in the same or consecutive blocks.
    perm, bounds
        From :func:`level_blocks`.

    Returns
    -------
    list of ndarray, one per request.
    """
    n = A.shape[0]
    inv = np.empty(n, dtype=np.int64)
    inv[perm] = np.arange(n)
    permute = lambda M: sp.csr_matrix(M)[perm][:, perm].tocsr()
    Ap, Cp = permute(A), permute(C)
    Dp = Ap if D is A else permute(D)

    def block(i, j, dense=False):
        sl = (slice(bounds[i], bounds[i + 1]), slice(bounds[j], bounds[j + 1]))
        X, Y = (Ap[sl].toarray(), Cp[sl].toarray()) if dense else (Ap[sl], Cp[sl])
        return _Tri(X, Y, X if D is A else (Dp[sl].toarray() if dense else Dp[sl]))

    nb = len(bounds) - 1
    g, L, U = _tri_forward(block, nb)
    reqs = _requests(requests, inv, bounds)
    out = [np.empty(r.size) for _, r, *_ in reqs]
    G_next = G_up = None                  # G_(i+1,i+1) and G_(i,i+1) from the previous step
    for i in range(nb - 1, -1, -1):                          # backward sweep
        if i + 1 < nb:
            Y = L[i] @ g[i]                                  # L_i g_i
            G_down, G_ii = -(G_next @ Y), g[i] - G_up @ Y
        else:
            G_down, G_ii = None, g[i]
        G_up_new = -((g[i - 1] @ U[i - 1]) @ G_ii) if i else None
        for o, (part, r, c, rb, order, starts) in zip(out, reqs):
            sel = order[starts[i]:starts[i + 1]]
            for G, off in ((G_up_new, -1), (G_ii, 0), (G_down, 1)):
                k = sel[rb[sel] == i + off]
                if k.size:
                    M = G.X if part == "A" else (G.Z if part == "D" else G.Y)
                    o[k] = M[r[k] - bounds[i + off], c[k] - bounds[i]]
        g[i] = L[i] = None
        G_next, G_up = G_ii, G_up_new
    return out
