r"""The paper's policy-gradient estimators as objects: sampling, streaming Monte Carlo, exact moments.

Registry names (:func:`make`):

============== ======================================================== ===========================
name           estimator                                                horizon(s)
============== ======================================================== ===========================
reinforce      eq. (6)                                                  fixed ``horizon`` H
gpomdp         eq. (7)                                                  fixed ``horizon`` H
pgt            eq. (8) (identical to (7) trajectory by trajectory)      fixed ``horizon`` H
ugpomdp        eq. (11), Algorithms 2/3                                 H-1 ~ Geom(1-gamma)
alpha_ugpomdp  eq. (12), Algorithm 6, rewards weighted gamma^(alpha t)  H-1 ~ Geom(1-gamma^(1-alpha))
qpgt           eq. (9), Algorithm 4                                     H1-1, H2-1 ~ Geom(1-gamma)
alpha_qpgt     eq. (13), Algorithm 7                                    H1-1 ~ Geom(1-gamma),
                                                                        H2-1 ~ Geom(1-gamma^(1-alpha))
rpg            alpha_qpgt with alpha = 1/2 (RPG)                        as alpha_qpgt
============== ======================================================== ===========================

The fixed horizon defaults to ``round(1 / (1 - gamma))`` (the paper's effective horizon, Appendix
H.1), resolved when the MDP is known; ``alpha`` defaults to 1/2 for the ``alpha_*`` names and must
lie in [0, 1) (``alpha = 0`` reproduces ugpomdp / qpgt exactly).

Every estimator has ``.sample`` (all estimates, ``(n, d)``), ``.monte_carlo`` (streaming mean and
second moment with standard errors, memory independent of ``n``), ``.moments`` (exact, from
:mod:`upg_theory.exact_moments`) and ``.batch(m)`` (the average of ``m`` trajectories, eq. 32).
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
import scipy.sparse as sp

from tabular_mdps import SoftmaxPolicy
from .exact_moments import check_alpha

from .sampling import (BLOCK_SIZE, DENSE_W_MAX_PAIRS, FixedHorizon, GeometricHorizon, Path, TrajectoryRule,
                       TrajectorySampler, TwoPhaseGeometricHorizon, _check_count, check_backend,
                       continuation)

__all__ = [
    "Sample", "MonteCarlo", "Simulation", "Estimator", "TrajectoryEstimator", "BatchEstimator",
    "make", "register", "available", "batch", "default_horizon", "grads_from_weights",
]


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class Sample:
    """``n`` independent estimates: ``grads`` (n, d) and ``lengths`` (n,) (state-action pairs visited)."""

    grads: np.ndarray
    lengths: np.ndarray

    @property
    def n(self) -> int:
        return int(self.grads.shape[0])


@dataclass(frozen=True, eq=False)
class MonteCarlo:
    """Streaming Monte Carlo summary of ``n`` independent estimates ``g_i``.

    Attributes
    ----------
    mean, mean_se : ndarray (d,)
        Sample mean of ``g`` and its standard error ``sqrt(s^2 / n)`` per coordinate.
    second_moment, second_moment_se : float
        Sample mean of ``||g_i||^2`` (estimates ``E||g||^2``) and its standard error.
    mean_length, mean_length_se : float
        Sample mean of the trajectory length and its standard error.
    n : int
    variance : float
        Unbiased estimate of ``E||g - E g||^2`` (trace of the sample covariance).
    second_moment_skewness : float
        Sample skewness of ``||g_i||^2``; large values warn that the normal approximation of
        ``second_moment`` needs a large ``n`` (see :mod:`upg_theory.statistics`).
    """

    mean: np.ndarray
    mean_se: np.ndarray
    second_moment: float
    second_moment_se: float
    mean_length: float
    mean_length_se: float
    n: int
    variance: float = math.nan
    second_moment_skewness: float = math.nan

    @classmethod
    def from_sample(cls, sample: Sample, block_size: int = BLOCK_SIZE) -> "MonteCarlo":
        """The summary of a :class:`Sample`, accumulated in blocks of ``block_size`` rows.

        With the default block size this is bitwise equal to ``monte_carlo`` on the same seed when
        the weight tables are dense (S*A <= ``DENSE_W_MAX_PAIRS``); above that, ``monte_carlo`` of a
        tabular softmax policy sums the same terms in another order (equal to rounding).
        """
        acc = _Merger()
        g = np.asarray(sample.grads, dtype=np.float64)
        L = np.asarray(sample.lengths)
        for b0 in range(0, g.shape[0], block_size):
            acc.push(_block_stats(g[b0:b0 + block_size], L[b0:b0 + block_size]))
        return acc.result()


@dataclass(frozen=True, eq=False)
class Simulation:
    """A sample with its horizons and (optionally) recorded paths, for checking the engine."""

    sample: Sample
    horizons: np.ndarray
    paths: list[Path] | None = None


# ----------------------------------------------------------------------------- streaming moments
@dataclass
class _Stats:
    """Count, means and central moment sums (M2, M3) of one group of estimates."""

    n: int
    mean_g: np.ndarray
    m2_g: np.ndarray
    mean_x: float
    m2_x: float
    m3_x: float
    mean_l: float
    m2_l: float


def _block_stats(g, lengths) -> _Stats:
    """Two-pass moments of one block (dense (nb, d) array or CSR matrix)."""
    nb = g.shape[0]
    if sp.issparse(g):
        g = sp.csr_matrix(g)
        d = g.shape[1]
        sq = g.data * g.data
        rows = np.repeat(np.arange(nb), np.diff(g.indptr))
        # sums by bincount over the stored entries, in storage order (deterministic rounding)
        x = np.bincount(rows, weights=sq, minlength=nb)
        s1 = np.bincount(g.indices, weights=g.data, minlength=d)
        s2 = np.bincount(g.indices, weights=sq, minlength=d)
        return _stats_from_sums(nb, x, s1, s2, lengths)
    g = np.ascontiguousarray(g, dtype=np.float64)
    mean_g = _sum_rows(g) / nb
    dev = g - mean_g
    dev *= dev
    return _stats_from(nb, _sum_columns_sq(g), mean_g, _sum_rows(dev), lengths)


def _sum_rows(a: np.ndarray) -> np.ndarray:
    """Column sums of a C-contiguous (nb, d) array, adding the rows in order (numpy's axis-0
    reduction does exactly that for d > 1; a single column would be summed pairwise)."""
    if a.shape[1] > 1:
        return a.sum(axis=0)
    return np.add.accumulate(a, axis=0)[-1]


def _sum_columns_sq(g: np.ndarray) -> np.ndarray:
    """``||g_i||^2`` per row, adding the squares column by column, left to right."""
    x = g[:, 0] * g[:, 0]
    sq = np.empty_like(x)
    for j in range(1, g.shape[1]):
        np.multiply(g[:, j], g[:, j], out=sq)
        x += sq
    return x


def _softmax_dense_stats(W: np.ndarray, pi: np.ndarray, lengths) -> _Stats:
    r"""Block moments of the tabular-softmax estimates ``g_i = score_sum(W_i)`` from dense weights
    by the compiled kernels, in two passes without forming ``g``: bitwise equal to
    ``_block_stats(_softmax_score_sum(W, pi), lengths)`` (same operations, same order)."""
    from ._engine_numba import as_kernel_array, softmax_block_m2, softmax_block_sums

    nb, S, A = W.shape
    Wf = as_kernel_array(W.reshape(nb, S * A), np.float64)
    pif = as_kernel_array(pi.reshape(S * A), np.float64)
    x = np.empty(nb)
    s1 = np.empty(S * A)
    softmax_block_sums(Wf, pif, A, x, s1)
    mean_g = s1 / nb
    m2_g = np.empty(S * A)
    softmax_block_m2(Wf, pif, A, mean_g, m2_g)
    return _stats_from(nb, x, mean_g, m2_g, lengths)


def _stats_from_sums(nb, x, s1, s2, lengths) -> _Stats:
    """Block moments from per-estimate ``||g_i||^2`` and the column sums of ``g`` and ``g^2``."""
    mean_g = s1 / nb
    # one pass for sparse rows (most coordinates are 0 in most rows): clip rounding below 0
    return _stats_from(nb, x, mean_g, np.maximum(s2 - s1 * mean_g, 0.0), lengths)


def _stats_from(nb, x, mean_g, m2_g, lengths) -> _Stats:
    L = np.asarray(lengths, dtype=np.float64)
    mean_x = float(x.mean())
    dx = x - mean_x
    dx2 = dx * dx
    mean_l = float(L.mean())
    dl = L - mean_l
    # numpy reductions and einsum, not BLAS dot products: their rounding does not depend on the
    # alignment of the block in memory, so results are bitwise reproducible across chunkings
    return _Stats(n=nb, mean_g=mean_g, m2_g=m2_g, mean_x=mean_x, m2_x=float(dx2.sum()),
                  m3_x=float(np.sum(dx2 * dx)), mean_l=mean_l, m2_l=float(np.sum(dl * dl)))


def _softmax_csr_stats(W: sp.csr_matrix, pi: np.ndarray, lengths, compiled: bool = False) -> _Stats:
    r"""Block moments of the tabular-softmax estimates ``g_i = score_sum(W_i)`` from CSR weights,
    without forming ``g`` on all ``A`` actions of every visited state.

    Per trajectory ``i`` and visited state ``s`` (a *group*, row sum :math:`w_s = \sum_a W_{isa}`):
    :math:`g_{isa} = W_{isa} - w_s\pi(a|s)`; on the actions not visited in the group it is
    :math:`-w_s\pi(a|s)`, whose squares sum to :math:`w_s^2\sum_{b\notin\text{visited}}\pi(b|s)^2`
    (read from a table of :math:`\sum_{b\ne a}\pi(b|s)^2` when one action was visited, summed
    directly, left to right, otherwise: no cancellation in ``||g_i||^2``). Column sums of ``g`` and
    ``g^2`` follow by ``bincount`` over entries and groups. ``compiled=True`` forms the same sums
    (bitwise) with the compiled kernel :func:`upg_theory._engine_numba.softmax_csr_sums`.
    """
    nb = W.shape[0]
    S, A = pi.shape
    W.sum_duplicates()
    if compiled:
        from ._engine_numba import as_kernel_array as a, softmax_csr_sums

        pif = a(pi.reshape(S * A), np.float64)
        sums = softmax_csr_sums(a(W.data, np.float64), a(W.indices, np.int64),
                                a(W.indptr, np.int64), pif, pif * pif, _others_sq(pi), A)
    else:
        sums = _softmax_csr_sums(W, pi)
    xa, xb, s1a, s2a, s3a, ws_s, ws2_s = sums
    pif = pi.ravel()
    x = xa + xb
    s1 = s1a - pif * np.repeat(ws_s, A)
    s2 = s2a + (pif * pif) * np.maximum(np.repeat(ws2_s, A) - s3a, 0.0)
    return _stats_from_sums(nb, x, s1, s2, lengths)


def _softmax_csr_sums(W: sp.csr_matrix, pi: np.ndarray) -> tuple:
    """The bincount sums of :func:`_softmax_csr_stats`: per row ``sum ge^2`` and ``sum w_s^2 u_s``;
    per pair ``sum w``, ``sum ge^2``, ``sum w_s^2``; per state ``sum w_s``, ``sum w_s^2``."""
    nb = W.shape[0]
    S, A = pi.shape
    nnz = W.data.shape[0]
    rows = np.repeat(np.arange(nb), np.diff(W.indptr))
    p, w = W.indices.astype(np.intp, copy=False), W.data
    s = p // A
    first = np.empty(nnz, dtype=bool)
    first[:1] = True
    grp = rows * S + s
    np.not_equal(grp[1:], grp[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    gid = np.cumsum(first) - 1
    ws = np.add.reduceat(w, starts) if nnz else np.zeros(0)
    gs, grows = s[starts], rows[starts]
    pif = pi.ravel()
    wse = ws.take(gid)
    ge = w - wse * pif.take(p)
    ge2 = ge * ge
    n_vis = np.diff(np.append(starts, nnz))
    u2 = np.empty(starts.shape[0])
    one = n_vis == 1
    off2 = _others_sq(pi)
    u2[one] = off2.take(p.take(starts[one]))
    many = np.flatnonzero(~one)
    if many.size:
        sub = (pi * pi)[gs[many]]
        local = np.full(starts.shape[0], -1, dtype=np.intp)
        local[many] = np.arange(many.size)
        e = np.flatnonzero(local.take(gid) >= 0)
        sub[local.take(gid.take(e)), p.take(e) - s.take(e) * A] = 0.0
        u = sub[:, 0].copy()  # left to right over the actions (the compiled kernel's order)
        for b in range(1, A):
            u += sub[:, b]
        u2[many] = u
    ws2 = ws * ws
    return (np.bincount(rows, weights=ge2, minlength=nb),
            np.bincount(grows, weights=ws2 * u2, minlength=nb),
            np.bincount(p, weights=w, minlength=S * A),
            np.bincount(p, weights=ge2, minlength=S * A),
            np.bincount(p, weights=wse * wse, minlength=S * A),
            np.bincount(gs, weights=ws, minlength=S),
            np.bincount(gs, weights=ws2, minlength=S))


def _others_sq(pi: np.ndarray) -> np.ndarray:
    """``out[s, a] = sum_{b != a} pi(b|s)^2`` (flat), by prefix and suffix sums: no cancellation."""
    q = pi * pi
    pre = np.zeros_like(q)
    np.cumsum(q[:, :-1], axis=1, out=pre[:, 1:])
    suf = np.zeros_like(q)
    suf[:, :-1] = np.cumsum(q[:, :0:-1], axis=1)[:, ::-1]
    return (pre + suf).ravel()


def _merge(a: _Stats, b: _Stats) -> _Stats:
    """Chan et al.'s pairwise update of means and central moments (M2; M3 for ||g||^2)."""
    n = a.n + b.n
    fa, fb = a.n / n, b.n / n
    dg = b.mean_g - a.mean_g
    dx = b.mean_x - a.mean_x
    dl = b.mean_l - a.mean_l
    m3 = (a.m3_x + b.m3_x + dx**3 * a.n * fb * (fa - fb)
          + 3.0 * dx * (fa * b.m2_x - fb * a.m2_x))
    return _Stats(n=n, mean_g=a.mean_g + dg * fb, m2_g=a.m2_g + b.m2_g + dg * dg * (a.n * fb),
                  mean_x=a.mean_x + dx * fb, m2_x=a.m2_x + b.m2_x + dx * dx * (a.n * fb), m3_x=m3,
                  mean_l=a.mean_l + dl * fb, m2_l=a.m2_l + b.m2_l + dl * dl * (a.n * fb))


class _Merger:
    """Pairwise (binary-counter) merging of block statistics, in block order.

    The merge tree depends only on the sequence of blocks, so the result is bitwise independent of
    how blocks were grouped for computation; rounding grows like log(number of blocks).
    """

    def __init__(self):
        self._stack: list[tuple[int, _Stats]] = []

    def push(self, s: _Stats) -> None:
        level = 0
        while self._stack and self._stack[-1][0] == level:
            _, top = self._stack.pop()
            s = _merge(top, s)
            level += 1
        self._stack.append((level, s))

    def result(self) -> MonteCarlo:
        if not self._stack:
            raise ValueError("no estimates to summarise")
        s = self._stack[-1][1]
        for _, t in reversed(self._stack[:-1]):
            s = _merge(t, s)
        n = s.n
        if n > 1:
            var_g = s.m2_g / (n - 1)
            var_x = s.m2_x / (n - 1)
            var_l = s.m2_l / (n - 1)
            mean_se = np.sqrt(var_g / n)
            x_se = math.sqrt(var_x / n)
            l_se = math.sqrt(var_l / n)
            variance = float(var_g.sum())
            skew = (math.sqrt(n) * s.m3_x / s.m2_x**1.5) if s.m2_x > 0 else 0.0
        else:
            mean_se = np.full_like(s.mean_g, np.nan)
            x_se = l_se = variance = skew = math.nan
        return MonteCarlo(mean=s.mean_g, mean_se=mean_se, second_moment=s.mean_x,
                          second_moment_se=x_se, mean_length=s.mean_l, mean_length_se=l_se, n=n,
                          variance=variance, second_moment_skewness=skew)


# ----------------------------------------------------------------------------- scores
def grads_from_weights(policy, W):
    r"""Gradient estimates :math:`g_i = \sum_{s,a} W_i(s,a)\nabla\log\pi(a|s)` of a block of trajectories.

    Parameters
    ----------
    policy : SoftmaxPolicy or LogLinearPolicy
    W : ndarray (nb, S, A) or CSR matrix (nb, S*A)

    Returns
    -------
    ndarray (nb, d), or a CSR matrix (nb, d) for a tabular policy with CSR weights
    """
    S, A = policy.n_states, policy.n_actions
    if not sp.issparse(W):
        if type(policy).score_sum is SoftmaxPolicy.score_sum and np.isrealobj(policy.probs):
            return _softmax_score_sum(W, np.asarray(policy.probs, dtype=np.float64))
        return policy.score_sum(W)
    if isinstance(policy, SoftmaxPolicy) and np.isrealobj(policy.probs):
        return _softmax_score_sum_csr(sp.csr_matrix(W), np.asarray(policy.probs, dtype=np.float64))
    return np.asarray(W @ np.asarray(policy.scores).reshape(S * A, -1))


def _softmax_score_sum_csr(W: sp.csr_matrix, pi: np.ndarray) -> sp.csr_matrix:
    """``SoftmaxPolicy.score_sum`` of CSR weights (nb, S*A), as CSR, without sparse products.

    For each trajectory and visited state ``s``: ``g[s, a] = W[s, a] - (sum_b W[s, b]) pi(a|s)``
    on all ``A`` actions (the row sums by ``reduceat`` over the stored entries, in index order).
    """
    nb = W.shape[0]
    S, A = pi.shape
    W.sum_duplicates()  # canonical: sorted indices, no duplicates (a no-op for the engine's W)
    rows = np.repeat(np.arange(nb), np.diff(W.indptr))
    s = W.indices // A
    grp = rows * S + s
    first = np.empty(grp.shape[0], dtype=bool)
    if grp.shape[0] == 0:
        return sp.csr_matrix((nb, S * A))
    first[0] = True
    np.not_equal(grp[1:], grp[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    ws = np.add.reduceat(W.data, starts)
    gs = s[starts]
    gb = pi[gs] * -ws[:, None]
    gb[np.cumsum(first) - 1, W.indices - s * A] += W.data  # (group, action) cells are distinct
    indptr = np.zeros(nb + 1, dtype=W.indptr.dtype)
    np.cumsum(np.bincount(rows[starts], minlength=nb) * A, out=indptr[1:])
    cols = (gs[:, None] * A + np.arange(A)).ravel()
    out = sp.csr_matrix((gb.ravel(), cols, indptr), shape=(nb, S * A))
    out.has_sorted_indices = True
    return out


def _softmax_score_sum(W: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``SoftmaxPolicy.score_sum`` for a block ``W`` (nb, S, A), with flat-array operations.

    ``g[s, a] = W[s, a] - (sum_b W[s, b]) pi(a|s)``; the row sums are ``A - 1`` strided additions and
    the broadcast runs over the long (S*A) axis, several times faster than reducing and broadcasting
    over the short action axis. Only element-wise operations are used (no BLAS, no pairwise
    reduction), so each estimate is rounded identically whatever the block's position in memory.
    """
    nb, S, A = W.shape
    ws = W[:, :, 0].copy()  # row sums by element-wise additions: the same rounding for any layout
    for a in range(1, A):
        ws += W[:, :, a]
    t = np.repeat(ws.ravel(), A).reshape(nb, S * A)
    t *= pi.reshape(S * A)
    np.subtract(W.reshape(nb, S * A), t, out=t)
    return t


def _densify(g) -> np.ndarray:
    return g.toarray() if sp.issparse(g) else np.asarray(g)


# ----------------------------------------------------------------------------- estimators
class Estimator(ABC):
    """A gradient estimator: draws estimates of :math:`\\nabla J` and knows its exact moments.

    Most estimators are a :class:`TrajectoryEstimator` of a
    :class:`~upg_theory.sampling.TrajectoryRule` (kinds ``tail``/``total``/``q``, any discount,
    horizon law and baseline), which has a vectorised sampler and exact moments for free. For an
    estimator no rule describes, subclass this class and implement
    ``_blocks(mdp, policy, n, rng, chunk_size, block_size=BLOCK_SIZE)``: a generator of
    ``(grads, lengths)`` pairs -- ``grads`` a dense (nb, d) array (or CSR matrix) of estimates,
    ``lengths`` the (nb,) numbers of state-action pairs each used -- with ``n`` estimates in all,
    drawn from ``np.random.default_rng(rng)`` (``chunk_size`` may be ignored). ``sample`` and
    ``monte_carlo`` then work; :meth:`moments` raises ``NotImplementedError`` unless overridden
    (:func:`upg_theory.exact_moments.enumerate_moments` gives exact moments of any function of a
    path on small MDPs), and :mod:`upg_theory.testing` falls back to Monte Carlo.

    Attributes
    ----------
    name : str
    params : dict
    unbiased : bool
        Whether ``E[g] = grad J`` for every MDP and policy (Lemmas 1-2).
    """

    name: str
    params: dict
    unbiased: bool

    @abstractmethod
    def _blocks(self, mdp, policy, n: int, rng, chunk_size, block_size: int = BLOCK_SIZE
                ) -> Iterator[tuple[object, np.ndarray]]:
        """Yield ``(grads, lengths)`` per block, ``grads`` dense (nb, d) or CSR; ``n`` in total."""

    def moments(self, mdp, policy):
        """Exact :class:`upg_theory.exact_moments.Moments` of one estimate (override to provide)."""
        raise NotImplementedError(f"{type(self).__name__} has no exact moments")

    def sample(self, mdp, policy, n: int, rng=None) -> Sample:
        """``n`` independent estimates.

        Parameters
        ----------
        mdp : FiniteMDP
        policy : SoftmaxPolicy or LogLinearPolicy
        n : int
            Number of estimates (>= 1).
        rng : None, int, SeedSequence or Generator

        Returns
        -------
        Sample
        """
        n = _check_count(n, "n")
        grads, lengths = [], []
        for g, L in self._blocks(mdp, policy, n, rng, None):
            grads.append(_densify(g))
            lengths.append(L)
        return Sample(grads=np.concatenate(grads), lengths=np.concatenate(lengths))

    def monte_carlo(self, mdp, policy, n: int, rng=None, chunk_size: int | None = None) -> MonteCarlo:
        """Streaming Monte Carlo moments of ``n`` estimates (memory independent of ``n``).

        Results are bitwise identical for every ``chunk_size`` (it only sets how many trajectories
        are stepped together); for one-trajectory estimators they equal
        ``MonteCarlo.from_sample(self.sample(mdp, policy, n, rng))`` bitwise for dense weight tables
        (to rounding above ``DENSE_W_MAX_PAIRS`` pairs, see :meth:`MonteCarlo.from_sample`).

        Returns
        -------
        MonteCarlo
        """
        n = _check_count(n, "n")
        if chunk_size is not None:
            chunk_size = _check_count(chunk_size, "chunk_size")
        acc = _Merger()
        for st in self._stats_blocks(mdp, policy, n, rng, chunk_size):
            acc.push(st)
        return acc.result()

    def _stats_blocks(self, mdp, policy, n, rng, chunk_size) -> Iterator[_Stats]:
        """Moments of each block of estimates (subclasses may skip forming the estimates)."""
        for g, L in self._blocks(mdp, policy, n, rng, chunk_size):
            yield _block_stats(g, L)

    def batch(self, m: int) -> "BatchEstimator":
        """The estimator averaging ``m`` independent trajectories (its moments follow eq. 32)."""
        return BatchEstimator(self, m)

    def with_backend(self, backend: str) -> "Estimator":
        """A copy drawing its trajectories with the engine backend ``backend`` ("auto", "numpy"
        or "numba", :func:`upg_theory.sampling.resolve_backend`); estimates are bitwise the same.
        """
        raise NotImplementedError(f"{type(self).__name__} has no engine backend to choose")

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"{type(self).__name__}({self.name!r}{', ' if args else ''}{args})"


class TrajectoryEstimator(Estimator):
    """An estimator defined by a :class:`~upg_theory.sampling.TrajectoryRule` (one trajectory each).

    Parameters
    ----------
    name : str
    rule : callable ``mdp -> TrajectoryRule``
    moments : callable ``(mdp, policy) -> Moments``, optional
    unbiased : bool
    params : dict, optional
    method : {"auto", "joint", "two_stage"}
        Transition sampler of :class:`~upg_theory.sampling.TrajectorySampler`.
    backend : {"auto", "numpy", "numba"}
        Engine backend of :class:`~upg_theory.sampling.TrajectorySampler` (results are bitwise
        the same with either).
    """

    def __init__(self, name: str, rule: Callable, moments: Callable | None = None, *,
                 unbiased: bool = False, params: dict | None = None, method: str = "auto",
                 backend: str = "auto"):
        self.name = name
        self._rule = rule
        self._moments = moments
        self.unbiased = bool(unbiased)
        self.params = dict(params or {})
        self.method = method
        self.backend = check_backend(backend)  # "auto" is resolved by the sampler, when one is built

    def with_backend(self, backend: str) -> "TrajectoryEstimator":
        out = copy.copy(self)
        out.backend = check_backend(backend)
        return out

    def _engine(self, mdp, policy, n) -> TrajectorySampler:
        return TrajectorySampler(mdp, policy, method=self.method, n=n, backend=self.backend)

    def rule(self, mdp) -> TrajectoryRule:
        """The trajectory rule on this MDP (resolves gamma-dependent horizons and discounts)."""
        return self._rule(mdp)

    def _blocks(self, mdp, policy, n, rng, chunk_size, block_size=BLOCK_SIZE):
        engine = self._engine(mdp, policy, n)
        for blk in engine.run(self.rule(mdp), n, rng, chunk_size=chunk_size, block_size=block_size):
            yield grads_from_weights(policy, blk.W), blk.lengths

    def _stats_blocks(self, mdp, policy, n, rng, chunk_size):
        engine = self._engine(mdp, policy, n)
        tabular = isinstance(policy, SoftmaxPolicy) and np.isrealobj(policy.probs)
        fast = tabular and engine.n_pairs > DENSE_W_MAX_PAIRS
        compiled = (tabular and not fast and engine.backend == "numba"
                    and type(policy).score_sum is SoftmaxPolicy.score_sum)
        pi = np.asarray(policy.probs, dtype=np.float64) if tabular else None
        for blk in engine.run(self.rule(mdp), n, rng, chunk_size=chunk_size):
            if fast:
                yield _softmax_csr_stats(blk.W, pi, blk.lengths, engine.backend == "numba")
            elif compiled:
                yield _softmax_dense_stats(blk.W, pi, blk.lengths)
            else:
                yield _block_stats(grads_from_weights(policy, blk.W), blk.lengths)

    def simulate(self, mdp, policy, n: int, rng=None, *, record_paths: bool = False,
                 chunk_size: int | None = None) -> Simulation:
        """Like :meth:`sample` (same seed, same estimates) and also the horizons and paths."""
        n = _check_count(n, "n")
        engine = self._engine(mdp, policy, n)
        grads, lengths, hor, paths = [], [], [], []
        for blk in engine.run(self.rule(mdp), n, rng, chunk_size=chunk_size,
                              record_paths=record_paths):
            grads.append(_densify(grads_from_weights(policy, blk.W)))
            lengths.append(blk.lengths)
            hor.append(blk.horizons)
            if record_paths:
                paths.extend(blk.paths)
        return Simulation(sample=Sample(np.concatenate(grads), np.concatenate(lengths)),
                          horizons=np.concatenate(hor), paths=paths if record_paths else None)

    def moments(self, mdp, policy):
        """Exact moments: the ``moments`` callable if one was given, else
        :func:`upg_theory.exact_moments.rule_moments` of the rule (every rule has them)."""
        if self._moments is None:
            from .exact_moments import rule_moments

            return rule_moments(mdp, policy, self.rule(mdp))
        return self._moments(mdp, policy)


class BatchEstimator(Estimator):
    r"""The average of ``m`` independent estimates of ``base`` (the batch of eq. 32).

    .. math:: E\|\bar g\|^2 = \|E g\|^2 + \mathrm{Var}(g)/m,

    its length is the total number of state-action pairs of the ``m`` trajectories.
    """

    def __init__(self, base: Estimator, m: int):
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1:
            raise ValueError(f"m is {m!r}, expected an integer batch size >= 1")
        if isinstance(base, BatchEstimator):
            base, m = base.base, base.m * int(m)
        self.base = base
        self.m = int(m)
        self.name = base.name
        self.params = {**base.params, "m": self.m}
        self.unbiased = base.unbiased

    @property
    def backend(self) -> str:
        return getattr(self.base, "backend", "auto")

    def with_backend(self, backend: str) -> "BatchEstimator":
        return BatchEstimator(self.base.with_backend(backend), self.m)

    def _blocks(self, mdp, policy, n, rng, chunk_size, block_size=BLOCK_SIZE):
        m = self.m
        per_block = max(1, block_size // m)  # batches per base block: blocks hold whole batches
        base_chunk = None if chunk_size is None else chunk_size * m
        for g, L in self.base._blocks(mdp, policy, n * m, rng, base_chunk, per_block * m):
            k = g.shape[0] // m
            if sp.issparse(g):
                avg = sp.kron(sp.identity(k, format="csr"), np.full((1, m), 1.0 / m), format="csr")
                yield sp.csr_matrix(avg @ g), L.reshape(k, m).sum(axis=1)
            else:
                yield g.reshape(k, m, -1).mean(axis=1), L.reshape(k, m).sum(axis=1)

    def moments(self, mdp, policy):
        from .exact_moments import Moments

        mom = self.base.moments(mdp, policy)
        return Moments(mean=mom.mean, second_moment=mom.batch_second_moment(self.m),
                       expected_length=self.m * float(mom.expected_length), gradient=mom.gradient)


def batch(estimator: Estimator, m: int) -> BatchEstimator:
    """``estimator.batch(m)``: the average of ``m`` independent estimates."""
    return BatchEstimator(estimator, m)


# ----------------------------------------------------------------------------- parameters
def default_horizon(gamma: float) -> int:
    """The effective horizon ``round(1 / (1 - gamma))`` (at least 1) of the fixed-horizon estimators."""
    return max(1, int(round(1.0 / (1.0 - float(gamma)))))


def _check_horizon(horizon) -> int | None:
    if horizon is None:
        return None
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon is {horizon!r}, expected an integer >= 1")
    return int(horizon)


def _reward_discount(gamma: float, alpha: float) -> float:
    """``beta = gamma^alpha`` (``0^0 = 1``), as ``exp(alpha log gamma)``."""
    if gamma == 0.0:
        return 1.0 if alpha == 0.0 else 0.0
    return math.exp(alpha * math.log(gamma))


# ----------------------------------------------------------------------------- built-ins
def _fixed_horizon_estimator(name: str, kind: str, moments_name: str, horizon) -> TrajectoryEstimator:
    H = _check_horizon(horizon)

    def resolve(mdp) -> int:
        return default_horizon(mdp.gamma) if H is None else H

    def rule(mdp):
        return TrajectoryRule(kind=kind, discount=mdp.gamma, horizons=FixedHorizon(resolve(mdp)))

    def moments(mdp, policy):
        from . import exact_moments

        return getattr(exact_moments, moments_name)(mdp, policy, resolve(mdp))

    return TrajectoryEstimator(name, rule, moments, unbiased=False, params={"horizon": H})


def _alpha_ugpomdp_estimator(name: str, alpha: float, params: dict) -> TrajectoryEstimator:
    def rule(mdp):
        _, q = continuation(mdp.gamma, alpha)
        return TrajectoryRule(kind="tail", discount=_reward_discount(mdp.gamma, alpha),
                              horizons=GeometricHorizon(q))

    def moments(mdp, policy):
        from .exact_moments import alpha_ugpomdp_moments

        return alpha_ugpomdp_moments(mdp, policy, alpha)

    return TrajectoryEstimator(name, rule, moments, unbiased=True, params=params)


def _alpha_qpgt_estimator(name: str, alpha: float, params: dict) -> TrajectoryEstimator:
    def rule(mdp):
        g = mdp.gamma
        _, q2 = continuation(g, alpha)
        return TrajectoryRule(kind="q", discount=_reward_discount(g, alpha),
                              horizons=TwoPhaseGeometricHorizon(1.0 - g, q2), scale=1.0 / (1.0 - g))

    def moments(mdp, policy):
        from .exact_moments import alpha_qpgt_moments

        return alpha_qpgt_moments(mdp, policy, alpha)

    return TrajectoryEstimator(name, rule, moments, unbiased=True, params=params)


def _reinforce(horizon=None):
    return _fixed_horizon_estimator("reinforce", "total", "reinforce_moments", horizon)


def _gpomdp(horizon=None):
    return _fixed_horizon_estimator("gpomdp", "tail", "gpomdp_moments", horizon)


def _pgt(horizon=None):
    return _fixed_horizon_estimator("pgt", "tail", "pgt_moments", horizon)


def _ugpomdp():
    return _alpha_ugpomdp_estimator("ugpomdp", 0.0, {})


def _alpha_ugpomdp(alpha=0.5):
    a = check_alpha(alpha)
    return _alpha_ugpomdp_estimator("alpha_ugpomdp", a, {"alpha": a})


def _qpgt():
    return _alpha_qpgt_estimator("qpgt", 0.0, {})


def _alpha_qpgt(alpha=0.5):
    a = check_alpha(alpha)
    return _alpha_qpgt_estimator("alpha_qpgt", a, {"alpha": a})


def _rpg(alpha=0.5):
    if check_alpha(alpha) != 0.5:
        raise ValueError(f"alpha is {alpha!r}, but rpg is alpha_qpgt with alpha = 1/2 fixed")
    return _alpha_qpgt_estimator("rpg", 0.5, {})


# ----------------------------------------------------------------------------- registry
_REGISTRY: dict[str, Callable[..., Estimator]] = {}
_PARAMS: dict[str, tuple[str, ...] | None] = {}


def register(name: str, factory: Callable[..., Estimator], *, params: tuple[str, ...] | None = None,
             replace: bool = False) -> None:
    """Add an estimator to the registry under ``name``.

    Parameters
    ----------
    name : str
    factory : callable
        ``factory(**params) -> Estimator``.
    params : tuple of str, optional
        Accepted parameter names (checked by :func:`make`); ``None`` passes everything through.
    replace : bool
        Allow overwriting an existing name.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name is {name!r}, expected a non-empty string")
    if not callable(factory):
        raise ValueError(f"factory for {name!r} is not callable")
    if name in _REGISTRY and not replace:
        raise ValueError(f"estimator {name!r} is already registered (pass replace=True)")
    _REGISTRY[name] = factory
    _PARAMS[name] = None if params is None else tuple(params)


def available() -> tuple[str, ...]:
    """Registered estimator names, in registration order."""
    return tuple(_REGISTRY)


def make(name: str, *, backend: str = "auto", **params) -> Estimator:
    """The estimator registered as ``name`` with ``params`` (e.g. ``alpha``, ``horizon``).

    ``backend`` ("auto", "numpy" or "numba") selects the trajectory engine's backend
    (:meth:`Estimator.with_backend`; estimates are bitwise the same with either).

    Raises
    ------
    ValueError
        Unknown name (the message lists the valid ones), unknown parameter, or a parameter out of
        range (``alpha`` outside [0, 1), ``horizon`` < 1), or an unknown backend.
    ImportError
        ``backend="numba"`` without numba installed.
    """
    check_backend(backend)
    if name not in _REGISTRY:
        raise ValueError(f"unknown estimator {name!r}; valid names: {', '.join(_REGISTRY)}")
    allowed = _PARAMS[name]
    if allowed is not None:
        extra = sorted(set(params) - set(allowed))
        if extra:
            acc = ", ".join(allowed) if allowed else "none"
            raise ValueError(f"unknown parameter {extra[0]!r} for estimator {name!r} (accepted: {acc})")
    est = _REGISTRY[name](**params)
    return est if backend == "auto" else est.with_backend(backend)


for _name, _factory, _params in [
    ("reinforce", _reinforce, ("horizon",)), ("gpomdp", _gpomdp, ("horizon",)),
    ("pgt", _pgt, ("horizon",)), ("ugpomdp", _ugpomdp, ()),
    ("alpha_ugpomdp", _alpha_ugpomdp, ("alpha",)), ("qpgt", _qpgt, ()),
    ("alpha_qpgt", _alpha_qpgt, ("alpha",)), ("rpg", _rpg, ("alpha",)),
]:
    register(_name, _factory, params=_params)
del _name, _factory, _params
