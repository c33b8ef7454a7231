r"""Compiled (numba) kernels of the trajectory engine and of the dense softmax statistics.

The optional ``backend="numba"`` of :class:`upg_theory.sampling.TrajectorySampler` runs these
loops instead of the numpy array passes. Each kernel reads exactly the uniforms the numpy engine
reads and performs the same floating-point operations in the same order (no fast-math, no
threads, no fused multiply-add: numba leaves contraction off), so every output is bitwise equal
to the numpy backend's. The module is imported only when the backend is used; the kernels are
compiled on first call and cached on disk (``cache=True``).

Type signatures are fixed -- C-contiguous, writable int64 / float64 (int32 aliases) arrays, Python
ints, floats and bools -- so each kernel compiles once (:func:`as_kernel_array` normalises the
inputs). The kernels are deliberately few and the forward pass is long: every separately compiled function
adds to the cold compile (measured: splitting the forward pass and a CSR builder into five helpers
cost 1.3 CPU s more, with or without numba's IR inlining, at equal speed), which a fresh install
pays once in its first run. CSR weights (S*A > DENSE_W_MAX_PAIRS) are built by numpy's sort and
``reduceat`` for both backends: a compiled per-trajectory builder measured no faster on 200 x 8
(0.30 vs 0.31 s for 3e6 transitions) and slower for long trajectories (300 x 4 at gamma = 0.99:
0.39 vs 0.30 s).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["as_kernel_array", "forward", "tail_costs", "total_costs", "q_pass", "scatter_dense",
           "add_key_base", "softmax_block_sums", "softmax_block_m2", "softmax_csr_sums",
           "initial", "ranks_by_length", "policy_alias", "softmax_batch_mean",
           "block_layout", "pg_batch_mean", "softmax_rows", "exact_value", "pg_step",
           "grandchild_states"]

#: forward-pass modes: joint table with rewards on pairs (threshold test), joint table with
#: rewards on transitions, two stages (state table, then action table)
JOINT_PAIRS, JOINT_TRANSITIONS, TWO_STAGE = 0, 1, 2


def as_kernel_array(a, dtype) -> np.ndarray:
    """``a`` as a C-contiguous, writable array of ``dtype`` (a copy only if needed): one compiled
    signature per kernel whatever the caller passes (read-only MDP arrays, views)."""
    a = np.asarray(a)
    if a.dtype == dtype and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=dtype, order="C")


@njit(cache=True)
def forward(X, Rw, M, U, seg_base, blk, local, mode, trans, K1, thr1, prob1, out1, alias1,
            direct1, extra1, K2, prob2, out2, rewards):  # pragma: no cover - compiled
    """Step every trajectory of a chunk (``TrajectorySampler._forward``, after the initial pairs).

    ``X`` (flat pairs) and ``Rw`` (rewards) are time-major, rank order within a step; rank ``i``
    reads uniform ``seg_base[t + 1, blk[i]] + local[i] (+ 1)`` for its transition out of step
    ``t`` (``+ 1``: the action's uniform of a two-stage draw; one block: ``blk = 0``,
    ``local[i] = i nu``). Alias draw as ``sampling._alias_draw``: ``v = u K``, ``j = floor(v)``,
    kept iff ``v - j < prob``; in mode ``JOINT_PAIRS`` kept iff ``v < j + prob`` (``thr1``), as
    ``_forward_joint``. The drawn value is ``out1[2 idx + kept]``, or, for a table whose kept
    value is the column itself (``direct1``), ``j`` or the int32 alias ``alias1[idx]`` chosen by a
    mask (no branch on the coin either way).
    """
    L_max = M.shape[0] - 1
    pos = 0
    for t in range(L_max):
        m = M[t]
        d = m if trans else M[t + 1]
        if not trans:
            for i in range(m):
                Rw[pos + i] = rewards[X[pos + i]]
        sb = t + 1     # no slices: a view per step costs as much as a short step's draws
        xa = pos
        xn = pos + m
        if mode == JOINT_PAIRS:
            if direct1:
                for i in range(d):
                    v = U[seg_base[sb, blk[i]] + local[i]] * K1
                    j = np.int64(v)  # truncation = floor for v >= 0
                    idx = X[xa + i] * K1 + j
                    a = np.int64(alias1[idx])
                    X[xn + i] = a ^ ((a ^ j) & -np.int64(v < thr1[idx]))
            else:
                for i in range(d):
                    v = U[seg_base[sb, blk[i]] + local[i]] * K1
                    j = np.int64(v)
                    idx = X[xa + i] * K1 + j
                    X[xn + i] = out1[2 * idx + np.int64(v < thr1[idx])]
        elif mode == JOINT_TRANSITIONS:
            for i in range(d):
                v = U[seg_base[sb, blk[i]] + local[i]] * K1
                j = np.int64(v)
                idx = X[xa + i] * K1 + j
                k = 2 * idx + np.int64(v - j < prob1[idx])
                X[xn + i] = out1[k]
                Rw[pos + i] = extra1[k]
        elif direct1 and not trans:
            for i in range(d):
                p = seg_base[sb, blk[i]] + local[i]
                v = U[p] * K1
                j = np.int64(v)
                idx = X[xa + i] * K1 + j
                a = np.int64(alias1[idx])
                y = a ^ ((a ^ j) & -np.int64(v - j < prob1[idx]))
                v = U[p + 1] * K2
                j = np.int64(v)
                idx = y * K2 + j
                X[xn + i] = out2[2 * idx + np.int64(v - j < prob2[idx])]
        else:
            for i in range(d):
                p = seg_base[sb, blk[i]] + local[i]
                v = U[p] * K1
                j = np.int64(v)
                idx = X[xa + i] * K1 + j
                k = 2 * idx + np.int64(v - j < prob1[idx])
                y = out1[k]
                if trans:
                    Rw[pos + i] = extra1[k]
                v = U[p + 1] * K2
                j = np.int64(v)
                idx = y * K2 + j
                X[xn + i] = out2[2 * idx + np.int64(v - j < prob2[idx])]
        pos += m


@njit(cache=True)
def initial(X, U, seg_base, blk, local, two_stage, cdf, total, last, K2, prob2, out2):
    # pragma: no cover - compiled
    """Initial pairs (``TrajectorySampler._initial``): inversion ``min(searchsorted(cdf, u total,
    'right'), last)`` of the pair (joint) or state (two stages; then the alias table of
    ``pi(.|s)`` with the second uniform)."""
    n = cdf.shape[0]
    sb = seg_base[0]
    for i in range(X.shape[0]):
        p = sb[blk[i]] + local[i]
        x = U[p] * total
        lo = 0
        hi = n
        while lo < hi:  # number of cdf entries <= x
            mid = (lo + hi) // 2
            if cdf[mid] <= x:
                lo = mid + 1
            else:
                hi = mid
        y = min(lo, last)
        if two_stage:
            v = U[p + 1] * K2
            j = np.int64(v)
            idx = y * K2 + j
            y = out2[2 * idx + np.int64(v - j < prob2[idx])]
        X[i] = y


@njit(cache=True)
def ranks_by_length(L, L_max):  # pragma: no cover - compiled
    """``np.argsort(-L, kind="stable")`` (lengths 1..L_max) by a counting sort."""
    cnt = np.zeros(L_max + 2, dtype=np.int64)
    for i in range(L.shape[0]):
        cnt[L_max - L[i] + 1] += 1
    for k in range(1, L_max + 2):
        cnt[k] += cnt[k - 1]
    order = np.empty(L.shape[0], dtype=np.int64)
    for i in range(L.shape[0]):
        k = L_max - L[i]
        order[cnt[k]] = i
        cnt[k] += 1
    return order


@njit(cache=True)
def n_transitions(M):  # pragma: no cover - compiled
    """``sum_{t < L_max} m_t``: the number of stored steps, where a backward pass starts."""
    pos = 0
    for t in range(M.shape[0] - 1):
        pos += M[t]
    return pos


@njit(cache=True)
def tail_costs(Rw, M, f):  # pragma: no cover - compiled
    r"""``kind="tail"`` in place: ``Rw[t] <- c_t = sum_{t' >= t} f_{t'} r_{t'}`` (``f_t = scale
    beta^t``), one backward pass as ``TrajectorySampler._tail_weights``."""
    L_max = M.shape[0] - 1
    G = np.zeros(M[0])
    pos = n_transitions(M)
    for t in range(L_max - 1, -1, -1):
        m = M[t]
        pos -= m
        ft = f[t]
        for i in range(m):
            r = Rw[pos + i]
            if ft != 1.0:
                r = r * ft
            g = G[i] + r
            G[i] = g
            Rw[pos + i] = g


@njit(cache=True)
def total_costs(Rw, M, fb, scale):  # pragma: no cover - compiled
    r"""``kind="total"`` in place: every step's ``Rw`` becomes ``scale sum_t fb_t r_t``
    (``fb_t = beta^t``), as ``TrajectorySampler._total_weights``."""
    L_max = M.shape[0] - 1
    G = np.zeros(M[0])
    pos = 0
    for t in range(L_max):
        m = M[t]
        ft = fb[t]
        for i in range(m):
            r = Rw[pos + i]
            if ft != 1.0:
                r = r * ft
                Rw[pos + i] = r
            G[i] = G[i] + r
        pos += m
    if scale != 1.0:
        for i in range(G.shape[0]):
            G[i] = G[i] * scale
    pos = 0
    for t in range(L_max):
        m = M[t]
        for i in range(m):
            Rw[pos + i] = G[i]
        pos += m


@njit(cache=True)
def q_pass(X, Rw, M, beta, tau_of_rank, Qhat, x_tau):  # pragma: no cover - compiled
    r"""``kind="q"``: :math:`Q_t = r_t + \beta Q_{t+1}` backwards, read at ``t = tau`` into
    ``Qhat`` and ``x_tau`` (the pair at ``tau``), as ``TrajectorySampler._q_weights``."""
    L_max = M.shape[0] - 1
    G = np.zeros(M[0])
    pos = n_transitions(M)
    for t in range(L_max - 1, -1, -1):
        m = M[t]
        pos -= m
        for i in range(m):
            g = G[i]
            if beta != 1.0:
                g = g * beta
            g = g + Rw[pos + i]
            G[i] = g
            if tau_of_rank[i] == t:
                Qhat[i] = g
                x_tau[i] = X[pos + i]


@njit(cache=True)
def scatter_dense(W, X, Rw, M, traj_of_rank):  # pragma: no cover - compiled
    """Dense weights ``W[traj, pair] = sum of Rw`` over each trajectory's steps, in time order:
    the additions of ``np.bincount`` on the flat keys. ``W`` (n_c, S*A) need not be zeroed.

    Rank by rank (a trajectory's row stays in cache; neighbouring ranks share the cache lines of
    ``X`` and ``Rw``)."""
    L_max = M.shape[0] - 1
    n_c = M[0]
    SA = W.shape[1]
    off = np.zeros(L_max + 1, dtype=np.int64)
    for t in range(L_max):
        off[t + 1] = off[t] + M[t]
    L = L_max
    for r in range(n_c):
        while M[L - 1] <= r:
            L -= 1
        row = W[traj_of_rank[r]]
        for k in range(SA):
            row[k] = 0.0
        for t in range(L):
            q = off[t] + r
            c = X[q]
            row[c] = row[c] + Rw[q]


@njit(cache=True)
def add_key_base(X, M, key_base):  # pragma: no cover - compiled
    """``X <- key_base[rank] + X`` (flat keys trajectory * S*A + pair) over the time-major entries."""
    L_max = M.shape[0] - 1
    pos = 0
    for t in range(L_max):
        m = M[t]
        for i in range(m):
            X[pos + i] = X[pos + i] + key_base[i]
        pos += m


@njit(cache=True, inline="always")
def _short_pairwise_sum(a, lo, n):  # pragma: no cover - compiled
    """The one-block case of :func:`_pairwise_sum` (``n <= 128``), without its recursion: a
    kernel compiled with ``cache=True`` that calls the recursive function crashed when numba
    reloaded it from its cache in a new process."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res = res + a[lo + i]
        return res
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        r0 = r0 + a[lo + i]
        r1 = r1 + a[lo + i + 1]
        r2 = r2 + a[lo + i + 2]
        r3 = r3 + a[lo + i + 3]
        r4 = r4 + a[lo + i + 4]
        r5 = r5 + a[lo + i + 5]
        r6 = r6 + a[lo + i + 6]
        r7 = r7 + a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res = res + a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise_sum(a, lo, n):  # pragma: no cover - compiled
    """numpy's pairwise summation of ``a[lo:lo+n]`` (``pairwise_sum_DOUBLE``, unroll 8, blocks 128)."""
    if n <= 128:
        return _short_pairwise_sum(a, lo, n)
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(a, lo, n2) + _pairwise_sum(a, lo + n2, n - n2)


@njit(cache=True, inline="always")
def _row_sums(W, i, A, wsr):  # pragma: no cover - compiled
    """``wsr[s A + a] = sum_b W[i, s A + b]`` (left to right, as ``_softmax_score_sum``)."""
    d = W.shape[1]
    for k0 in range(0, d, A):
        ws = W[i, k0]
        for a in range(1, A):
            ws = ws + W[i, k0 + a]
        for a in range(A):
            wsr[k0 + a] = ws


@njit(cache=True)
def softmax_block_sums(W, pi, A, x, s1):  # pragma: no cover - compiled
    r"""First pass of the dense tabular-softmax block statistics, without storing ``g``.

    ``g_i[s, a] = W_i[s, a] - (sum_b W_i[s, b]) pi(a|s)`` (as ``estimators._softmax_score_sum``);
    ``x[i] = ||g_i||^2`` summed over the columns left to right, ``s1 = sum_i g_i`` summed over the
    rows in order (as ``estimators._block_stats``). Four rows at a time, so that the four
    sequential sums of squares run side by side.
    """
    nb, d = W.shape
    G = np.empty((4, d))
    wsr = np.empty(d)
    for i0 in range(0, nb, 4):
        nr = min(4, nb - i0)
        for r in range(nr):
            _row_sums(W, i0 + r, A, wsr)
            for k in range(d):
                G[r, k] = W[i0 + r, k] - wsr[k] * pi[k]
        if nr == 4:
            x0 = G[0, 0] * G[0, 0]
            x1 = G[1, 0] * G[1, 0]
            x2 = G[2, 0] * G[2, 0]
            x3 = G[3, 0] * G[3, 0]
            for k in range(1, d):
                x0 = x0 + G[0, k] * G[0, k]
                x1 = x1 + G[1, k] * G[1, k]
                x2 = x2 + G[2, k] * G[2, k]
                x3 = x3 + G[3, k] * G[3, k]
            x[i0] = x0
            x[i0 + 1] = x1
            x[i0 + 2] = x2
            x[i0 + 3] = x3
        else:
            for r in range(nr):
                xr = G[r, 0] * G[r, 0]
                for k in range(1, d):
                    xr = xr + G[r, k] * G[r, k]
                x[i0 + r] = xr
        for r in range(nr):
            if i0 + r == 0:
                for k in range(d):
                    s1[k] = G[0, k]
            else:
                for k in range(d):
                    s1[k] = s1[k] + G[r, k]


@njit(cache=True)
def softmax_block_m2(W, pi, A, mean, m2):  # pragma: no cover - compiled
    """Second pass: ``m2 = sum_i (g_i - mean)^2`` per column, summed over the rows in order."""
    nb, d = W.shape
    wsr = np.empty(d)
    for i in range(nb):
        _row_sums(W, i, A, wsr)
        if i == 0:
            for k in range(d):
                dev = (W[0, k] - wsr[k] * pi[k]) - mean[k]
                m2[k] = dev * dev
        else:
            for k in range(d):
                dev = (W[i, k] - wsr[k] * pi[k]) - mean[k]
                m2[k] = m2[k] + dev * dev


@njit(cache=True)
def softmax_csr_sums(data, indices, indptr, pif, pi2, off2, A):  # pragma: no cover - compiled
    """The sums of ``estimators._softmax_csr_sums`` in one pass over the CSR entries, each added
    in the order of its ``np.bincount`` (storage order); a group's row sum ``w_s`` as
    ``np.add.reduceat`` (first entry plus the pairwise sum of the rest)."""
    nb = indptr.shape[0] - 1
    SA = pif.shape[0]
    S = SA // A
    xa = np.zeros(nb)
    xb = np.zeros(nb)
    s1a = np.zeros(SA)
    s2a = np.zeros(SA)
    s3a = np.zeros(SA)
    ws_s = np.zeros(S)
    ws2_s = np.zeros(S)
    vis = np.zeros(A, dtype=np.bool_)
    for i in range(nb):
        e = indptr[i]
        stop = indptr[i + 1]
        while e < stop:
            s = indices[e] // A
            g1 = e + 1
            while g1 < stop and indices[g1] // A == s:
                g1 += 1
            n = g1 - e
            ws = data[e]
            if n > 1:
                ws = ws + _pairwise_sum(data, e + 1, n - 1)
            wse2 = ws * ws
            for q in range(e, g1):
                p = indices[q]
                ge = data[q] - ws * pif[p]
                ge2 = ge * ge
                xa[i] = xa[i] + ge2
                s1a[p] = s1a[p] + data[q]
                s2a[p] = s2a[p] + ge2
                s3a[p] = s3a[p] + wse2
            if n == 1:
                u2 = off2[indices[e]]
            else:
                for b in range(A):
                    vis[b] = False
                for q in range(e, g1):
                    vis[indices[q] - s * A] = True
                u2 = 0.0 if vis[0] else pi2[s * A]
                for b in range(1, A):
                    u2 = u2 + (0.0 if vis[b] else pi2[s * A + b])
            xb[i] = xb[i] + wse2 * u2
            ws_s[s] = ws_s[s] + ws
            ws2_s[s] = ws2_s[s] + wse2
            e = g1
    return xa, xb, s1a, s2a, s3a, ws_s, ws2_s


@njit(cache=True)
def policy_alias(q, prob, out):  # pragma: no cover - compiled
    """Alias tables of the rows of ``q`` (m, K), already scaled to sum K, written in place: the
    flat ``prob`` (m K) and ``out`` (2 m K, ``out[2 (r K + c) + kept]``) of an
    ``sampling._AliasSampler`` whose values are ``r K + c`` (the policy's pair table).

    The operations of ``sampling.alias_table`` row by row, in the same order: a stable insertion
    sort (the unique stable order, as ``np.argsort(kind="stable")``), then Vose's pairing with
    ``min``/``max`` in place of ``np.minimum``/``np.clip``: bitwise the numpy table.
    """
    m, K = q.shape
    order = np.empty(K, dtype=np.int64)
    qs = np.empty(K)
    ps = np.empty(K)
    als = np.empty(K, dtype=np.int64)
    for r in range(m):
        for c in range(K):
            order[c] = c
        for c in range(1, K):
            key = order[c]
            v = q[r, key]
            k = c - 1
            while k >= 0 and q[r, order[k]] > v:
                order[k + 1] = order[k]
                k -= 1
            order[k + 1] = key
        for c in range(K):
            qs[c] = q[r, order[c]]
            ps[c] = 1.0
            als[c] = c
        i = 0
        j = K - 1
        res = qs[K - 1]
        for _ in range(K - 1):
            left = res >= 1.0
            qi = min(qs[i], 1.0)
            if left:
                ps[i] = qi
                als[i] = j
                res = res - (1.0 - qi)
                i += 1
            else:
                ps[j] = min(max(res, 0.0), 1.0)
                als[j] = j - 1
                res = qs[max(j - 1, 0)] - (1.0 - res)
                j -= 1
        base = r * K
        for c in range(K):
            col = order[c]
            f = base + col
            prob[f] = ps[c]
            out[2 * f] = base + order[als[c]]
            out[2 * f + 1] = f


@njit(cache=True)
def softmax_batch_mean(W, pi, A, out):  # pragma: no cover - compiled
    """``out[p] = mean_i g_i[p]``, ``g_i = score_sum(W_i)`` of a tabular softmax policy, for dense
    weights ``W`` (nb, S A): the operations of ``np.mean(estimators._softmax_score_sum(W, pi),
    axis=0)`` in their order -- ``w_s`` as ``A - 1`` additions left to right, ``g = W - w_s pi``,
    the rows added in order (numpy's axis-0 reduction), then one division by ``nb``."""
    nb, SA = W.shape
    for p in range(SA):
        out[p] = 0.0
    for i in range(nb):
        for k0 in range(0, SA, A):
            ws = W[i, k0]
            for a in range(1, A):
                ws = ws + W[i, k0 + a]
            for a in range(A):
                g = W[i, k0 + a] - ws * pi[k0 + a]
                out[k0 + a] = g if i == 0 else out[k0 + a] + g
    for p in range(SA):
        out[p] = out[p] / nb


@njit(cache=True)
def block_layout(L, tau):  # pragma: no cover - compiled
    """``(status, order, alive, T)`` of one block (``TrajectorySampler._draw_horizons``): status
    1 if a length is below 1, 2 if a reward start lies outside its trajectory (checked in that
    order, as the numpy path), else 0 with ``order = np.argsort(-L, kind="stable")`` (the
    counting sort of :func:`ranks_by_length`), ``alive[t] = #{L > t}`` for ``t = 0..max L`` and
    ``T = sum(alive)``."""
    n = L.shape[0]
    L_max = 0
    status = 0
    for i in range(n):
        if L[i] < 1:
            status = 1
        L_max = max(L_max, L[i])
    if status == 0:
        for i in range(n):
            if tau[i] < 0 or tau[i] >= L[i]:
                status = 2
    if status != 0:
        return status, np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64), 0
    order = ranks_by_length(L, L_max)
    alive = np.zeros(L_max + 1, dtype=np.int64)
    for i in range(n):
        alive[L[i] - 1] += 1
    T = 0
    for t in range(L_max - 1, -1, -1):   # alive[t] = #{L >= t + 1}: a suffix sum
        if t < L_max - 1:
            alive[t] += alive[t + 1]
        T += alive[t]
    return 0, order, alive, T


@njit(cache=True)
def pg_batch_mean(order, alive, tau, U, nu, kind, f, beta, scale, init, table, pi, A,
                  X, Rw, W, out, q, rewrite):  # pragma: no cover - compiled
    """One PG batch of one block, from its layout (:func:`block_layout`) and uniforms ``U`` to
    the mean estimate ``out`` (S A,): the single-block path of ``TrajectorySampler.run`` --
    :func:`initial`, :func:`forward`, the accumulator of ``kind`` (0 tail, 1 total, 2 q) and the
    dense ``W`` -- followed by :func:`softmax_batch_mean`, the same kernels in the same order, so
    ``out`` is bitwise the mean of ``estimator.sample``. ``init`` and ``table`` are the
    sampler's ``_initial_args`` and ``_kernel_args``; ``f`` the step factors of ``kind`` (tail:
    ``scale beta^t``, total: ``beta^t``); ``X``, ``Rw`` (T + n) and ``W`` (n, S A) are scratch.
    ``rewrite``: first rewrite the two-stage action table (``table[10]``, ``table[11]``, the
    arrays ``init`` shares) from ``q`` by :func:`policy_alias`, as ``update_policy`` does."""
    if rewrite:
        policy_alias(q, table[10], table[11])
    n = order.shape[0]
    L_max = alive.shape[0] - 1
    trans = table[1]
    seg_base = np.empty((L_max + 1, 1), dtype=np.int64)
    seg_base[0, 0] = 0
    acc = n
    for t in range(L_max):
        seg_base[t + 1, 0] = acc * nu
        acc += alive[t] if trans else alive[t + 1]
    blk = np.zeros(n, dtype=np.int64)
    local = np.empty(n, dtype=np.int64)
    for i in range(n):
        local[i] = i * nu
    initial(X[:n], U, seg_base, blk, local, init[0], init[1], init[2], init[3], init[4],
            init[5], init[6])
    forward(X, Rw, alive, U, seg_base, blk, local, table[0], table[1], table[2], table[3],
            table[4], table[5], table[6], table[7], table[8], table[9], table[10], table[11],
            table[12])
    SA = W.shape[1]
    if kind == 2:
        Qhat = np.empty(n)
        x_tau = np.empty(n, dtype=np.int64)
        tau_of_rank = np.empty(n, dtype=np.int64)
        for i in range(n):
            tau_of_rank[i] = tau[order[i]]
        q_pass(X, Rw, alive, beta, tau_of_rank, Qhat, x_tau)
        for i in range(n):      # np.bincount of the keys traj * SA + x_tau: from zeros, in order
            for k in range(SA):
                W[i, k] = 0.0
        for i in range(n):
            r = order[i]
            W[r, x_tau[i]] = W[r, x_tau[i]] + Qhat[i] * scale
    else:
        if kind == 0:
            tail_costs(Rw, alive, f)
        else:
            total_costs(Rw, alive, f, scale)
        scatter_dense(W, X, Rw, alive, order)
    softmax_batch_mean(W, pi, A, out)


@njit(cache=True)
def softmax_rows(theta, pi):  # pragma: no cover - compiled
    """``pi <- softmax(theta)`` row by row (S, A), the operations of
    ``experiments.training.softmax_probs`` in their order -- the row's maximum,
    ``exp(theta - max)``, numpy's pairwise row sum (:func:`_short_pairwise_sum`: at most 128
    actions), one division -- so bitwise ``SoftmaxPolicy(theta).probs`` wherever numpy's ``exp``
    is the C library's (checked before use, ``training._compiled_softmax_agrees``). False, ``pi``
    untouched, if ``theta`` has a NaN or an infinity."""
    S, A = theta.shape
    for s in range(S):
        for a in range(A):
            if not np.isfinite(theta[s, a]):
                return False
    z = np.empty(A)
    for s in range(S):
        mx = theta[s, 0]
        for a in range(1, A):
            mx = max(mx, theta[s, a])
        for a in range(A):
            z[a] = math.exp(theta[s, a] - mx)
        tot = _short_pairwise_sum(z, 0, A)
        for a in range(A):
            pi[s, a] = z[a] / tot
    return True


@njit(cache=True)
def exact_value(pi, P, gamma, r, rho, M, r_pi):  # pragma: no cover - compiled
    r""":math:`J = \rho^\top V`, :math:`(I - \gamma P_\pi) V = r_\pi`, for a dense kernel ``P``
    (S, A, S): the operations of ``experiments.training.exact_J`` -- ``P_pi`` summed over the
    actions in order (``np.einsum``), ``I - gamma P_pi``, ``r_pi`` by numpy's pairwise row sum,
    LAPACK's ``gesv`` (``getrf`` then ``getrs``), ``rho @ V`` by BLAS -- so bitwise its value
    on the same LAPACK (tested). ``M`` (S, S) and ``r_pi`` (S,) are scratch."""
    S, A = pi.shape
    for s in range(S):
        for t in range(S):
            acc = 0.0
            for a in range(A):
                acc += pi[s, a] * P[s, a, t]
            M[s, t] = (1.0 if s == t else 0.0) - gamma * acc
    tmp = np.empty(A)
    for s in range(S):
        for a in range(A):
            tmp[a] = pi[s, a] * r[s, a]
        r_pi[s] = _short_pairwise_sum(tmp, 0, A)
    V = np.linalg.solve(M, r_pi)
    return np.dot(rho, V)


@njit(cache=True)
def pg_step(theta, pi, q, rewrite, value, P, gamma, r, rho, M, r_pi, order, alive, tau, U, nu,
            kind, f, beta, scale, init, table, A, X, Rw, W, out):  # pragma: no cover - compiled
    """One iterate of a fused PG run: ``pi = softmax(theta)`` (:func:`softmax_rows`), its exact
    ``J`` (:func:`exact_value`, when ``value``), the two-stage action table rewritten from ``pi``
    (``rewrite``: ``q = pi (A / row sums)`` as ``update_policy``, then :func:`policy_alias`) and
    the batch mean ``out`` (:func:`pg_batch_mean`). ``(ok, J)``: ``ok`` False (nothing else
    done) when ``theta`` is not finite; ``J`` is NaN when not ``value``."""
    if not softmax_rows(theta, pi):
        return False, np.nan
    J = exact_value(pi, P, gamma, r, rho, M, r_pi) if value else np.nan
    S = pi.shape[0]
    if rewrite:
        for s in range(S):
            c = A / _short_pairwise_sum(pi[s], 0, A)
            for a in range(A):
                q[s, a] = pi[s, a] * c
    pg_batch_mean(order, alive, tau, U, nu, kind, f, beta, scale, init, table,
                  pi.reshape(S * A), A, X, Rw, W, out, q, rewrite)
    return True, J


# SeedSequence's hash constants (numpy.random.bit_generator, after M. E. O'Neill's seed_seq_fe)
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_M32 = 0xFFFFFFFF


@njit(cache=True)
def _seed_pool(entropy, pool_size):  # pragma: no cover - compiled
    """``SeedSequence(...).pool`` from its assembled entropy words (uint32 arithmetic in uint64,
    masked): numpy's ``mix_entropy``, word for word."""
    h = np.uint64(_INIT_A)
    mixer = np.zeros(pool_size, dtype=np.uint64)
    n = entropy.shape[0]
    for i in range(pool_size):
        v = np.uint64(entropy[i]) if i < n else np.uint64(0)
        v ^= h
        h = (h * np.uint64(_MULT_A)) & np.uint64(_M32)
        v = (v * h) & np.uint64(_M32)
        mixer[i] = v ^ (v >> np.uint64(16))
    for s in range(pool_size + max(n - pool_size, 0)):
        for d in range(pool_size):
            if s < pool_size and s == d:
                continue
            v = mixer[s] if s < pool_size else np.uint64(entropy[s])
            v ^= h
            h = (h * np.uint64(_MULT_A)) & np.uint64(_M32)
            v = (v * h) & np.uint64(_M32)
            v ^= v >> np.uint64(16)
            r = (np.uint64(_MIX_L) * mixer[d] - np.uint64(_MIX_R) * v) & np.uint64(_M32)
            mixer[d] = r ^ (r >> np.uint64(16))
    return mixer


@njit(cache=True)
def grandchild_states(base, first, K, pool_size):  # pragma: no cover - compiled
    """``generate_state(4, np.uint64)`` (K, 4) of the ``SeedSequence`` s
    ``SeedSequence(entropy, spawn_key=key + (first + k, 0), pool_size)`` for ``k < K``: the
    seed of ``np.random.default_rng(ss.spawn(1)[0].spawn(1)[0])`` for K successive spawns from
    ``ss``. ``base``: the words of ``entropy`` (padded to ``pool_size``) then of ``key`` (numpy's
    assembled entropy without the last two key entries); ``first + K < 2**32``."""
    nb = base.shape[0]
    words = np.zeros(nb + 2, dtype=np.uint64)
    words[:nb] = base
    out = np.empty((K, 4), dtype=np.uint64)
    for k in range(K):
        words[nb] = np.uint64(first + k)
        pool = _seed_pool(words, pool_size)
        h = np.uint64(_INIT_B)
        half = np.empty(8, dtype=np.uint64)
        for i in range(8):
            v = pool[i % pool_size] ^ h
            h = (h * np.uint64(_MULT_B)) & np.uint64(_M32)
            v = (v * h) & np.uint64(_M32)
            half[i] = v ^ (v >> np.uint64(16))
        for j in range(4):
            out[k, j] = half[2 * j] | (half[2 * j + 1] << np.uint64(32))
    return out
