r"""Vectorised trajectory engine for the policy-gradient estimators (Section 2.2, 3; Appendix D).

Every estimator of the paper is a weighted sum of scores along one sampled trajectory,

.. math:: \widehat G = \sum_t c_t\, \psi_t, \qquad \psi_t = \nabla\log\pi^\theta(a_t\mid s_t),

so a trajectory is summarised by the table of weights
:math:`W(s,a) = \sum_t c_t\, 1[(s_t,a_t)=(s,a)]` and :math:`\widehat G = \sum_{s,a} W(s,a)\,
\nabla\log\pi^\theta(a\mid s)` (``policy.score_sum(W)``). This module draws many trajectories at
once and returns their tables ``W`` (never per-step score vectors):

* ``kind="tail"`` — eqs. (7)/(8) (GPOMDP = PGT), (11)/(23) (UGPOMDP), (12) (:math:`\alpha`-UGPOMDP):
  :math:`c_t = \sum_{t'=t}^{L-1} \beta^{t'} r_{t'}`. It is streamed forward as
  :math:`c_t = R - P_t` with :math:`R = \sum_t \beta^t r_t` and the exclusive prefix
  :math:`P_t = \sum_{t'<t} \beta^{t'} r_{t'}`: each step appends the scalars (flat index of
  (trajectory, s_t, a_t), :math:`P_t`) and one scatter-add (``np.bincount``) forms ``W``; no score
  vector is built and no path is walked backwards.
* ``kind="total"`` — eq. (6) (REINFORCE): :math:`c_t = R`, i.e. :math:`W = R\,N(s,a)` with visit
  counts :math:`N`.
* ``kind="q"`` — eqs. (9)/(13), Algorithms 4 and 7 (Q-PGT, :math:`\alpha`-QPGT, RPG): one weight
  :math:`\widehat Q\,/(1-\gamma)` on the pair :math:`(s_\tau, a_\tau)`, :math:`\tau = H_1 - 1`, with
  :math:`\widehat Q = \sum_{t\ge\tau} \beta^{t-\tau} r_t`.

Sampling. Next state-action pairs come from Walker/Vose alias tables (O(1) per draw): for small
problems one table of the state-action chain :math:`K[(s,a),(s',a')] = P(s'|s,a)\pi(a'|s')`
(one uniform per transition), otherwise a table of :math:`P(\cdot|s,a)` (dense or CSR rows) followed
by a table of :math:`\pi(\cdot|s')` (two uniforms). The initial pair is drawn by inversion of the
cumulative distribution (``searchsorted``).

Randomness and reproducibility (SPEC 7). Trajectories are grouped in fixed blocks of
:data:`BLOCK_SIZE`; block ``b`` draws its horizons and then all its uniforms from its own generator,
the ``b``-th child of one ``SeedSequence`` spawned from ``rng``. A trajectory's path is a fixed
function of its block's random numbers, so results do not depend on how blocks are grouped into
chunks for the vectorised stepping (the chunk only bounds memory), and every per-trajectory
quantity is bitwise identical for any chunk size.

Memory is bounded independently of the number of trajectories: a chunk holds a few float64 /
index buffers of its number of transitions and, for S*A <= :data:`DENSE_W_MAX_PAIRS`, the dense
``W`` of its trajectories, within :data:`CHUNK_ELEMENTS` elements each, except that one block is
always simulated whole (``BLOCK_SIZE * E[L]`` transitions; for expected lengths in the thousands
this is the dominant memory use).

Alongside the engine are the literal, one-trajectory implementations of the printed algorithms
(eqs. (6)-(8), Algorithms 2, 3, 4, 6, 7), which replay a recorded :class:`Path`; they are the
reference the engine is tested against.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Iterator

import numpy as np
import scipy.sparse as sp

from tabular_mdps import FiniteMDP, LogLinearPolicy
from tabular_mdps.evaluation import check_compatible

__all__ = [
    "BLOCK_SIZE", "continuation", "AliasTable", "alias_table",
    "HorizonLaw", "FixedHorizon", "GeometricHorizon", "TwoPhaseGeometricHorizon",
    "TrajectoryRule", "Path", "Block", "TrajectorySampler", "root_seed_sequence",
    "reinforce_estimate", "gpomdp_estimate", "pgt_estimate",
    "algorithm2_ugpomdp", "algorithm3_ugpomdp", "algorithm6_alpha_ugpomdp",
    "algorithm4_qpgt", "algorithm7_alpha_qpgt",
]

#: Trajectories per random-number block; each block has its own spawned generator.
BLOCK_SIZE = 4096

#: Above this many joint-table entries (S*A rows times padded row length) the engine samples the
#: next state and the next action from two separate tables instead of one state-action table.
JOINT_MAX_ENTRIES = 2**20

#: Up to this many state-action pairs the weight tables W are dense arrays (block x S x A);
#: above it they are CSR matrices (one row per trajectory).
DENSE_W_MAX_PAIRS = 1024

#: Memory budget per chunk (number of float64 elements of the dense W table and of each per-step
#: buffer). Every array stays below glibc's 32 MiB mmap threshold, so buffers are reused between
#: chunks instead of being page-faulted in afresh.
CHUNK_ELEMENTS = 2**22

_INTP = np.intp


# ----------------------------------------------------------------------------- horizon laws
def continuation(gamma: float, alpha: float = 0.0) -> tuple[float, float]:
    r"""``(p, 1 - p)`` with :math:`p = \gamma^{1-\alpha}`, the continuation probability of the horizon.

    :math:`H - 1 \sim \mathrm{Geom}(1 - p)` (Algorithms 1-7). ``1 - p`` is computed as
    ``-expm1((1 - alpha) log gamma)``, accurate for gamma -> 1 and alpha -> 1; ``alpha = 0`` gives
    ``(gamma, 1 - gamma)`` exactly and ``gamma = 0`` gives ``(0, 1)``.
    """
    g, a = float(gamma), float(alpha)
    if not (0.0 <= g < 1.0):
        raise ValueError(f"gamma is {gamma!r}, expected 0 <= gamma < 1")
    if not (0.0 <= a < 1.0):
        raise ValueError(f"alpha is {alpha!r}, expected 0 <= alpha < 1")
    if g == 0.0:
        return 0.0, 1.0
    if a == 0.0:
        return g, 1.0 - g  # exact: no log / expm1 rounding
    e = (1.0 - a) * math.log(g)
    return math.exp(e), -math.expm1(e)


class HorizonLaw(ABC):
    """How the horizon(s) of a trajectory are drawn.

    A law returns, for ``n`` trajectories, an integer array ``(n, k)`` of horizons (``k = 1`` or 2)
    and maps it to the trajectory length ``L`` (number of state-action pairs visited) and to the
    start ``tau`` of the reward weighting.
    """

    #: number of horizons per trajectory
    n_phases: int = 1

    @abstractmethod
    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Horizons of ``n`` trajectories, int64 array of shape (n, n_phases)."""

    def lengths(self, horizons: np.ndarray) -> np.ndarray:
        """Number of state-action pairs visited, ``H`` (one phase)."""
        return horizons[:, 0]

    def starts(self, horizons: np.ndarray) -> np.ndarray:
        """Index ``tau`` of the first rewarded step (0 for one phase)."""
        return np.zeros(horizons.shape[0], dtype=np.int64)

    @abstractmethod
    def mean_length(self) -> float:
        """``E[L]``."""


class FixedHorizon(HorizonLaw):
    """The deterministic horizon ``H`` of REINFORCE / GPOMDP / PGT (eqs. 6-8); draws nothing."""

    def __init__(self, horizon: int):
        if isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon is {horizon!r}, expected an integer >= 1")
        self.horizon = int(horizon)

    def draw(self, rng, n):
        return np.full((n, 1), self.horizon, dtype=np.int64)

    def mean_length(self):
        return float(self.horizon)

    def __repr__(self):
        return f"FixedHorizon({self.horizon})"


def _check_success(q, name):
    q = float(q)
    if not (0.0 < q <= 1.0):
        raise ValueError(f"{name} is {q!r}, expected 0 < {name} <= 1")
    return q


class GeometricHorizon(HorizonLaw):
    r""":math:`H - 1 \sim \mathrm{Geom}(q)` on {0, 1, ...}: ``H = rng.geometric(q)`` (Algorithms 1-3, 5, 6).

    Parameters
    ----------
    q : float
        Success probability ``1 - p`` (``p = gamma^(1-alpha)``), ``0 < q <= 1``.
    """

    def __init__(self, q: float):
        self.q = _check_success(q, "q")

    def draw(self, rng, n):
        return rng.geometric(self.q, size=(n, 1)).astype(np.int64, copy=False)

    def mean_length(self):
        return 1.0 / self.q

    def __repr__(self):
        return f"GeometricHorizon(q={self.q!r})"


class TwoPhaseGeometricHorizon(HorizonLaw):
    r"""The two horizons of Algorithms 4 and 7: :math:`H_1 - 1 \sim \mathrm{Geom}(q_1)`,
    :math:`H_2 - 1 \sim \mathrm{Geom}(q_2)`, drawn in that order (all ``H_1`` of a block, then
    all ``H_2``).

    The trajectory visits ``L = H_1 + H_2 - 1`` pairs; rewards count from ``tau = H_1 - 1``.
    """

    n_phases = 2

    def __init__(self, q1: float, q2: float):
        self.q1 = _check_success(q1, "q1")
        self.q2 = _check_success(q2, "q2")

    def draw(self, rng, n):
        h1 = rng.geometric(self.q1, size=n)
        h2 = rng.geometric(self.q2, size=n)
        return np.stack([h1, h2], axis=1).astype(np.int64, copy=False)

    def lengths(self, horizons):
        return horizons[:, 0] + horizons[:, 1] - 1

    def starts(self, horizons):
        return horizons[:, 0] - 1

    def mean_length(self):
        return 1.0 / self.q1 + 1.0 / self.q2 - 1.0

    def __repr__(self):
        return f"TwoPhaseGeometricHorizon(q1={self.q1!r}, q2={self.q2!r})"


_KINDS = ("tail", "total", "q")


@dataclass(frozen=True)
class TrajectoryRule:
    r"""What one trajectory contributes: its horizon law and its score weights (see module doc).

    Attributes
    ----------
    kind : {"tail", "total", "q"}
        ``tail``: :math:`c_t = \sum_{t'\ge t}\beta^{t'} r_{t'}`; ``total``: :math:`c_t = \sum_{t'}
        \beta^{t'} r_{t'}`; ``q``: weight :math:`\sum_{t\ge\tau}\beta^{t-\tau}r_t` on the pair at
        :math:`\tau`.
    discount : float
        :math:`\beta` (``gamma`` for eqs. 6-8, ``gamma**alpha`` for eqs. 11-13).
    horizons : HorizonLaw
    scale : float
        Constant factor on every weight (``1/(1-gamma)`` for eqs. 9 and 13).
    """

    kind: str
    discount: float
    horizons: HorizonLaw
    scale: float = 1.0

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"kind is {self.kind!r}, expected one of {', '.join(_KINDS)}")
        if not np.isfinite(self.discount) or self.discount < 0:
            raise ValueError(f"discount is {self.discount!r}, expected a finite number >= 0")
        if not np.isfinite(self.scale):
            raise ValueError(f"scale is {self.scale!r}, expected a finite number")
        if not isinstance(self.horizons, HorizonLaw):
            raise ValueError(f"horizons is {self.horizons!r}, expected a HorizonLaw")
        if self.kind == "q" and self.horizons.n_phases != 2:
            raise ValueError("kind 'q' needs a two-phase horizon law (H1, H2)")


@dataclass(frozen=True, eq=False)
class Path:
    """One recorded trajectory: the pairs ``(s_t, a_t)`` and rewards ``r_t``, t = 0..L-1.

    ``horizons`` is ``(H,)`` for one-phase laws and ``(H1, H2)`` for Algorithms 4 and 7.
    """

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    horizons: tuple

    @property
    def length(self) -> int:
        return int(self.states.shape[0])


@dataclass(frozen=True, eq=False)
class Block:
    """The engine's output for one block of trajectories.

    Attributes
    ----------
    W : ndarray (nb, S, A) or scipy.sparse.csr_matrix (nb, S*A)
        Per-trajectory score weights; ``policy.score_sum(W)`` is the gradient estimate.
    lengths : ndarray (nb,) int64
        Number of state-action pairs visited.
    horizons : ndarray (nb, k) int64
        The sampled horizons.
    paths : list of Path or None
        The recorded trajectories (only with ``record_paths=True``).
    """

    W: object
    lengths: np.ndarray
    horizons: np.ndarray
    paths: list | None = None


# ----------------------------------------------------------------------------- alias tables
@dataclass(frozen=True, eq=False)
class AliasTable:
    """Walker's alias tables of ``m`` distributions over ``K`` columns each.

    ``prob[i, j]`` is the probability of keeping column ``j`` once it is chosen uniformly, else
    ``alias[i, j]`` is returned.
    """

    prob: np.ndarray
    alias: np.ndarray

    def implied(self) -> np.ndarray:
        """The distributions the table samples exactly, ``(m, K)`` (for checking)."""
        m, K = self.prob.shape
        out = self.prob.copy()
        np.add.at(out, (np.repeat(np.arange(m), K), self.alias.ravel()), (1.0 - self.prob).ravel())
        return out / K


def alias_table(p) -> AliasTable:
    """Alias tables of the rows of ``p`` (non-negative, each with positive sum), vectorised over rows.

    Vose's pairing on the sorted row: the current largest column donates mass to the smallest
    remaining one; when its residual drops below 1 it is itself completed by the next largest.
    ``K - 1`` vectorised steps for ``K`` columns; rows are normalised first.

    Parameters
    ----------
    p : array_like, shape (m, K) or (K,)

    Returns
    -------
    AliasTable
        With ``implied()`` equal to the normalised rows up to O(K) rounding errors.
    """
    p = np.array(p, dtype=np.float64, ndmin=2)
    if p.ndim != 2 or p.shape[1] == 0:
        raise ValueError(f"p must have shape (m, K) with K >= 1, got {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError("p must be finite and non-negative")
    m, K = p.shape
    tot = p.sum(axis=1, keepdims=True)
    if np.any(tot <= 0):
        raise ValueError(f"row {int(np.argmin(tot[:, 0]))} of p has no positive entry")
    q = p * (K / tot)
    order = np.argsort(q, axis=1, kind="stable")
    qs = np.take_along_axis(q, order, axis=1)
    prob_s = np.ones((m, K))
    alias_s = np.broadcast_to(np.arange(K, dtype=_INTP), (m, K)).copy()
    rows = np.arange(m)
    i = np.zeros(m, dtype=_INTP)
    j = np.full(m, K - 1, dtype=_INTP)
    res = qs[:, K - 1].copy()
    for _ in range(K - 1):
        left = res >= 1.0  # the current large column j can still donate: complete column i
        qi = np.minimum(qs[rows, i], 1.0)
        jm1 = j - 1
        pos = np.where(left, i, j)
        prob_s[rows, pos] = np.where(left, qi, np.clip(res, 0.0, 1.0))
        alias_s[rows, pos] = np.where(left, j, jm1)
        res = np.where(left, res - (1.0 - qi), qs[rows, np.maximum(jm1, 0)] - (1.0 - res))
        i += left
        j -= ~left
    prob = np.empty_like(prob_s)
    alias = np.empty_like(alias_s)
    np.put_along_axis(prob, order, prob_s, axis=1)
    np.put_along_axis(alias, order, np.take_along_axis(order, alias_s, axis=1), axis=1)
    return AliasTable(prob=prob, alias=alias)


class _AliasSampler:
    """Flat alias tables for O(1) vectorised draws: ``draw(rows, u)`` -> mapped column values."""

    def __init__(self, p: np.ndarray, values: np.ndarray):
        tab = alias_table(p)
        m, K = tab.prob.shape
        self.K = K
        self.prob = np.ascontiguousarray(tab.prob.ravel())
        vals = np.asarray(values, dtype=_INTP).reshape(m, K)
        out = np.empty((m, K, 2), dtype=_INTP)
        out[:, :, 0] = np.take_along_axis(vals, tab.alias, axis=1)  # rejected: the alias
        out[:, :, 1] = vals                                          # accepted: the column
        self.out = out.ravel()

    def draw(self, rows: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Draw one column per entry of ``rows`` from uniforms ``u`` (``u`` is overwritten)."""
        u *= self.K
        j = u.astype(_INTP)  # u < 1 so u*K < K (K*(1 - 2^-53) rounds below K)
        idx = rows * self.K
        idx += j
        u -= j  # fractional part, exact
        keep = u < self.prob.take(idx)
        idx <<= 1
        idx += keep
        return self.out.take(idx)


class _CdfSampler:
    """Inversion sampling of one distribution (used once per trajectory, for the initial pair)."""

    def __init__(self, p: np.ndarray):
        p = np.asarray(p, dtype=np.float64).ravel()
        self.cdf = np.cumsum(p)
        self.total = self.cdf[-1]
        self.last = int(np.flatnonzero(p > 0)[-1])

    def draw(self, u: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.cdf, u * self.total, side="right")
        return np.minimum(idx, self.last, out=idx)


# ----------------------------------------------------------------------------- seeds
def root_seed_sequence(rng=None) -> np.random.SeedSequence:
    """One fresh ``SeedSequence`` from ``rng`` (None, int, SeedSequence or Generator).

    A child is spawned from the generator's seed sequence, so an integer seed always gives the same
    root and a ``Generator`` gives a new root on every call (its spawn counter advances).
    """
    gen = np.random.default_rng(rng)
    ss = getattr(gen.bit_generator, "seed_seq", None)
    if isinstance(ss, np.random.SeedSequence):
        return ss.spawn(1)[0]
    return np.random.SeedSequence(gen.integers(0, 2**63, size=4, dtype=np.uint64))


# ----------------------------------------------------------------------------- the engine
def _real_probs(policy) -> np.ndarray:
    pi = np.asarray(policy.probs)
    if np.iscomplexobj(pi):
        raise ValueError("policy has complex parameters; sampling needs a real policy")
    return np.asarray(pi, dtype=np.float64)


def _csr_rows_padded(P: sp.csr_matrix):
    """Rows of a CSR matrix padded to equal length: (probabilities, column indices)."""
    P = sp.csr_matrix(P)
    nnz = np.diff(P.indptr)
    Kmax = max(int(nnz.max()), 1)
    m = P.shape[0]
    rows = np.repeat(np.arange(m), nnz)
    slot = np.arange(P.indices.size) - np.repeat(P.indptr[:-1], nnz)
    probs = np.zeros((m, Kmax))
    cols = np.zeros((m, Kmax), dtype=_INTP)
    probs[rows, slot] = P.data
    cols[rows, slot] = P.indices
    # padded slots have probability 0 and are never returned; point them at a valid column
    cols[probs == 0] = np.broadcast_to(cols[:, :1], (m, Kmax))[probs == 0]
    return probs, cols


class TrajectorySampler:
    r"""Draws many trajectories of ``policy`` on ``mdp`` at once and returns their weight tables.

    Parameters
    ----------
    mdp : FiniteMDP
        Dense or sparse kernel.
    policy : SoftmaxPolicy or LogLinearPolicy
        Real parameters.
    method : {"auto", "joint", "two_stage"}
        ``joint``: one alias table of the state-action chain ``P(s'|s,a) pi(a'|s')`` (one uniform
        per transition); ``two_stage``: next state then next action (two uniforms). ``auto`` picks
        ``joint`` when its table has at most :data:`JOINT_MAX_ENTRIES` entries.

    Notes
    -----
    Random numbers of one trajectory (``u`` per state-action pair, one or two per pair): the
    initial pair ``(s_0, a_0)`` by inversion of ``rho(s) pi(a|s)`` (joint) or of ``rho`` and then
    ``pi(.|s_0)`` (two-stage); then one draw per transition. A block draws ``horizons`` first, then
    all its uniforms, trajectory after trajectory.
    """

    def __init__(self, mdp: FiniteMDP, policy: LogLinearPolicy, method: str = "auto"):
        check_compatible(mdp, policy)
        if method not in ("auto", "joint", "two_stage"):
            raise ValueError(f"method is {method!r}, expected 'auto', 'joint' or 'two_stage'")
        pi = _real_probs(policy)
        S, A = mdp.n_states, mdp.n_actions
        self.n_states, self.n_actions, self.n_pairs = S, A, S * A
        self.rewards = np.ascontiguousarray(mdp.r, dtype=np.float64).ravel()
        P = mdp.P_matrix
        if sp.issparse(P):
            Pp, Pc = _csr_rows_padded(P)
        else:
            Pp, Pc = np.asarray(P), np.broadcast_to(np.arange(S, dtype=_INTP), (S * A, S))
        joint_entries = S * A * Pp.shape[1] * A
        if method == "auto":
            method = "joint" if joint_entries <= JOINT_MAX_ENTRIES else "two_stage"
        self.method = method
        pairs = np.arange(S * A, dtype=_INTP).reshape(S, A)
        if method == "joint":
            # K[(s,a), (k, a')] = P(c_k|s,a) pi(a'|c_k), column value c_k*A + a'
            probs = (Pp[:, :, None] * pi[Pc]).reshape(S * A, -1)
            values = pairs[Pc].reshape(S * A, -1)
            self._next = _AliasSampler(probs, values)
            self._init = _CdfSampler((mdp.rho[:, None] * pi).ravel())
            self.n_uniforms = 1
        else:
            self._state = _AliasSampler(Pp, Pc)
            self._action = _AliasSampler(pi, pairs)
            self._init_state = _CdfSampler(mdp.rho)
            self.n_uniforms = 2
        self._init_transition_rewards(mdp, Pp, Pc)

    def _init_transition_rewards(self, mdp: FiniteMDP, Pp, Pc) -> None:
        """Rewards on transitions: the reward of pair ``x`` is ``R(x, s')`` for the drawn next state.

        The next state is also drawn after the last pair (from one extra uniform per trajectory,
        drawn after the block's other uniforms), so that the last reward has its law too.
        """
        self.transition = mdp.has_transition_rewards
        if not self.transition:
            return
        S = self.n_states
        self._last_state = getattr(self, "_state", None) or _AliasSampler(Pp, Pc)
        R = mdp.R
        if sp.issparse(R):
            rows = np.repeat(np.arange(R.shape[0], dtype=_INTP), np.diff(R.indptr))
            keys = rows * S + R.indices.astype(_INTP)
            o = np.argsort(keys, kind="stable")
            self._R_keys, self._R_vals = keys[o], np.asarray(R.data, dtype=np.float64)[o]
        else:
            self._R_keys = None
            self._R_vals = np.ascontiguousarray(R, dtype=np.float64).ravel()   # [x * S + s']

    def _transition_reward(self, x: np.ndarray, s_next: np.ndarray) -> np.ndarray:
        """``R(x, s')`` for pairs ``x`` and drawn next states ``s'`` (dense index or CSR nonzero)."""
        key = x * self.n_states + s_next
        if self._R_keys is not None:
            key = np.searchsorted(self._R_keys, key)
        return self._R_vals.take(key)

    # --------------------------------------------------------------- one draw for many
    def _draw_initial(self, U: np.ndarray, ptr: np.ndarray) -> np.ndarray:
        if self.n_uniforms == 1:
            return self._init.draw(U.take(ptr))
        s = self._init_state.draw(U.take(ptr))
        return self._action.draw(s, U.take(ptr + 1))

    def _draw_next(self, x: np.ndarray, U: np.ndarray, ptr: np.ndarray) -> np.ndarray:
        """Next pairs of the trajectories now at pairs ``x``; advances the pointers ``ptr``."""
        if self.n_uniforms == 1:
            u = U.take(ptr)
            ptr += 1
            return self._next.draw(x, u)
        u1 = U.take(ptr)
        u2 = U.take(ptr + 1)
        ptr += 2
        return self._action.draw(self._state.draw(x, u1), u2)

    # --------------------------------------------------------------- public API
    def run(self, rule: TrajectoryRule, n: int, rng=None, *, chunk_size: int | None = None,
            block_size: int = BLOCK_SIZE, record_paths: bool = False) -> Iterator[Block]:
        """Simulate ``n`` trajectories; yield one :class:`Block` per block, in order.

        Parameters
        ----------
        rule : TrajectoryRule
        n : int
            Number of trajectories (>= 1).
        rng : None, int, SeedSequence or Generator
        chunk_size : int, optional
            Trajectories stepped together (rounded up to whole blocks). Only memory and speed depend
            on it; default: as many blocks as fit :data:`CHUNK_ELEMENTS`.
        block_size : int
            Trajectories per random-number block (results depend on it; default
            :data:`BLOCK_SIZE`).
        record_paths : bool
            Also return every trajectory as a :class:`Path` (small ``n`` only).
        """
        n = _check_count(n, "n")
        block_size = _check_count(block_size, "block_size")
        if chunk_size is not None:
            chunk_size = _check_count(chunk_size, "chunk_size")
            per_chunk = max(1, -(-chunk_size // block_size))
        else:
            per_chunk = None
        root = root_seed_sequence(rng)
        n_blocks = -(-n // block_size)
        pending = []  # blocks drawn but not yet simulated: (horizons, uniforms)
        pend_traj = pend_T = 0
        for b in range(n_blocks):
            nb = min(block_size, n - b * block_size)
            gen = np.random.default_rng(root.spawn(1)[0])
            H = rule.horizons.draw(gen, nb)
            L = rule.horizons.lengths(H)
            if np.any(L < 1):
                raise ValueError("horizon law produced a trajectory with no state-action pair")
            T = int(L.sum())
            U = gen.random(self.n_uniforms * T)
            if self.transition:   # the state after each trajectory's last pair
                U = (U, gen.random(nb))
            if per_chunk is None:
                dense_cells = (pend_traj + nb) * self.n_pairs if self.n_pairs <= DENSE_W_MAX_PAIRS else 0
                if pending and (dense_cells > CHUNK_ELEMENTS
                                or self.n_uniforms * (pend_T + T) > CHUNK_ELEMENTS):
                    yield from self._run_chunk(rule, pending, record_paths)
                    pending, pend_traj, pend_T = [], 0, 0
            pending.append((H, U))
            pend_traj += nb
            pend_T += T
            if per_chunk is not None and len(pending) == per_chunk:
                yield from self._run_chunk(rule, pending, record_paths)
                pending, pend_traj, pend_T = [], 0, 0
        if pending:
            yield from self._run_chunk(rule, pending, record_paths)

    def _run_chunk(self, rule, pending, record_paths) -> Iterator[Block]:
        Hs = [h for h, _ in pending]
        H = np.concatenate(Hs) if len(Hs) > 1 else Hs[0]
        U_last = None
        if self.transition:
            U_last = np.concatenate([u[1] for _, u in pending])
            pending = [(h, u[0]) for h, u in pending]
        U = np.concatenate([u for _, u in pending]) if len(pending) > 1 else pending[0][1]
        law = rule.horizons
        L = np.ascontiguousarray(law.lengths(H), dtype=_INTP)
        tau = np.ascontiguousarray(law.starts(H), dtype=_INTP)
        if np.any(tau < 0) or np.any(tau >= L):
            raise ValueError("horizon law produced a reward start outside its trajectory")
        W, paths = self._simulate(rule, L, tau, H, U, record_paths, U_last)
        start = 0
        for h in Hs:
            nb = h.shape[0]
            stop = start + nb
            yield Block(W=W[start:stop], lengths=L[start:stop].astype(np.int64), horizons=h,
                        paths=None if paths is None else paths[start:stop])
            start = stop

    def _simulate(self, rule: TrajectoryRule, L, tau, H, U, record, U_last=None):
        """Step all trajectories of one chunk together (alive ones form a prefix when sorted by L)."""
        n_c = L.shape[0]
        SA = self.n_pairs
        nu = self.n_uniforms
        kind = rule.kind
        beta = float(rule.discount)
        off = np.zeros(n_c, dtype=_INTP)
        np.cumsum(nu * L[:-1], out=off[1:])
        order = np.argsort(-L, kind="stable")  # rank -> chunk-local trajectory
        L_sorted = L[order]
        L_max = int(L_sorted[0])
        alive = np.searchsorted(-L_sorted, -np.arange(L_max + 1), side="left")  # #{L > t}
        ptr = off[order]
        x = self._draw_initial(U, ptr)
        ptr += nu
        T = int(L.sum())
        rewards = self.rewards
        keep_keys = kind != "q" or record
        keys = np.empty(T, dtype=_INTP) if keep_keys else None
        key_base = order * SA
        acc = np.zeros(n_c)  # discounted reward sum so far (tail/total) or Q-hat (q)
        discounted = beta != 1.0
        if kind == "tail":
            prefix = np.empty(T)
            rank = np.empty(T, dtype=_INTP)
            ranks = np.arange(n_c, dtype=_INTP)
        if kind == "q":
            tau_sorted = tau[order]
            by_start = np.argsort(tau_sorted, kind="stable")
            start_ptr = np.zeros(L_max + 1, dtype=_INTP)
            np.cumsum(np.bincount(tau_sorted, minlength=L_max), out=start_ptr[1:])
            qdisc = np.zeros(n_c)
            visited = np.empty(n_c, dtype=_INTP)
        joint = self.n_uniforms == 1
        if joint:  # the joint alias draw is inlined below, on preallocated work arrays
            nxt = self._next
            K, prob, out_tab = nxt.K, nxt.prob, nxt.out
            ub, pb = np.empty(n_c), np.empty(n_c)
            jb, ib = np.empty(n_c, dtype=_INTP), np.empty(n_c, dtype=_INTP)
            kb = np.empty(n_c, dtype=bool)
        rb = np.empty(n_c)
        trans = self.transition
        if trans:
            s_next = np.empty(n_c, dtype=_INTP)
        rec_r = np.empty(T) if (record and trans) else None
        pos = 0
        for t in range(L_max):
            m = int(alive[t])
            xa = x[:m]
            if keep_keys:
                np.add(key_base[:m], xa, out=keys[pos:pos + m])
            r = rb[:m]
            if trans:
                # draw the next pairs now: the reward depends on the next state, which is drawn
                # (from the extra uniform) also for the trajectories whose last pair this is
                m2 = int(alive[t + 1])
                x_next = self._draw_next(xa[:m2], U, ptr[:m2]) if m2 else None
                if m2:
                    np.floor_divide(x_next, self.n_actions, out=s_next[:m2])
                if m2 < m:
                    s_next[m2:m] = self._last_state.draw(xa[m2:], U_last.take(order[m2:m]))
                r[:] = self._transition_reward(xa, s_next[:m])
                if rec_r is not None:
                    rec_r[pos:pos + m] = r
            else:
                rewards.take(xa, out=r, mode="clip")  # indices are valid: clip skips buffering
            if kind == "tail":
                prefix[pos:pos + m] = acc[:m]
                rank[pos:pos + m] = ranks[:m]
                if discounted:
                    r *= beta**t  # a Python float: the same for every chunk layout
                acc[:m] += r
            elif kind == "total":
                if discounted:
                    r *= beta**t
                acc[:m] += r
            else:
                st = by_start[start_ptr[t]:start_ptr[t + 1]]
                if st.size:
                    qdisc[st] = 1.0
                    visited[st] = x[st]
                r *= qdisc[:m]
                acc[:m] += r
                if discounted:
                    qdisc[:m] *= beta
            pos += m
            m2 = int(alive[t + 1])
            if m2 == 0:
                break
            if trans:
                x[:m2] = x_next
                continue
            if not joint:
                x[:m2] = self._draw_next(x[:m2], U, ptr[:m2])
                continue
            # one alias draw per trajectory from the row x of the state-action chain (see
            # _AliasSampler.draw): column j = floor(u K), kept if frac(u K) < prob, else its alias
            p_ = ptr[:m2]
            u = ub[:m2]
            U.take(p_, out=u, mode="clip")
            p_ += 1
            u *= K
            j = jb[:m2]
            np.copyto(j, u, casting="unsafe")  # truncation = floor for u >= 0
            idx = ib[:m2]
            np.multiply(x[:m2], K, out=idx)
            idx += j
            u -= j
            pr = pb[:m2]
            prob.take(idx, out=pr, mode="clip")
            keep = kb[:m2]
            np.less(u, pr, out=keep)
            idx <<= 1
            idx += keep
            out_tab.take(idx, out=x[:m2], mode="clip")
        scale = float(rule.scale)
        if kind == "tail":
            c = acc.take(rank)
            c -= prefix  # c_t = R - P_t = sum_{t' >= t} beta^t' r_t'
            if scale != 1.0:
                c *= scale
            W = self._weights(keys, c, n_c)
        elif kind == "total":
            R = np.empty(n_c)
            R[order] = acc * scale
            ids = keys // SA
            W = self._weights(keys, R.take(ids), n_c)
        else:
            W = self._weights(key_base + visited, acc * scale, n_c)
        paths = self._paths(keys, L, H, rec_r) if record else None
        return W, paths

    def _weights(self, keys, c, n_c):
        """Scatter-add the weights ``c`` on flat keys ``trajectory * S*A + pair``."""
        SA = self.n_pairs
        if SA <= DENSE_W_MAX_PAIRS:
            W = np.bincount(keys, weights=c, minlength=n_c * SA)
            return W.reshape(n_c, self.n_states, self.n_actions)
        ids = keys // SA
        return sp.csr_matrix((c, (ids, keys - ids * SA)), shape=(n_c, SA))

    def _paths(self, keys, L, H, rec_r=None):
        SA, A = self.n_pairs, self.n_actions
        ids = keys // SA
        o = np.argsort(ids, kind="stable")  # entries are time-major: stable sort keeps time order
        sa = (keys - ids * SA)[o]
        rew = None if rec_r is None else rec_r[o]       # realised transition rewards
        bounds = np.concatenate([[0], np.cumsum(L)])
        out = []
        for i in range(L.shape[0]):
            x = sa[bounds[i]:bounds[i + 1]]
            r_i = self.rewards[x] if rew is None else rew[bounds[i]:bounds[i + 1]]
            out.append(Path(states=x // A, actions=x % A, rewards=r_i,
                            horizons=tuple(int(h) for h in H[i])))
        return out


def _check_count(n, name: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name} is {n!r}, expected a positive integer")
    return int(n)


# ----------------------------------------------------------------------------- literal algorithms
def _psi(path: Path, policy) -> np.ndarray:
    """Score vectors along the path, (L, d) (dense; for the reference implementations only)."""
    return np.asarray(policy.scores)[path.states, path.actions]


def _check_one_phase(path: Path) -> int:
    if len(path.horizons) != 1 or path.length != path.horizons[0]:
        raise ValueError(f"path of length {path.length} does not match horizons {path.horizons}")
    return path.horizons[0]


def reinforce_estimate(path: Path, policy, gamma: float) -> np.ndarray:
    r"""REINFORCE, eq. (6), one trajectory: :math:`\sum_t\gamma^t r_t \cdot \sum_{t'}\psi_{t'}`."""
    H = _check_one_phase(path)
    psi = _psi(path, policy)
    ret = 0.0
    for t in range(H):
        ret += gamma**t * path.rewards[t]
    return ret * psi.sum(axis=0)


def gpomdp_estimate(path: Path, policy, gamma: float) -> np.ndarray:
    r"""GPOMDP, eq. (7), one trajectory: :math:`\sum_t \gamma^t r_t \sum_{t'\le t}\psi_{t'}`."""
    H = _check_one_phase(path)
    psi = _psi(path, policy)
    g = np.zeros(psi.shape[1])
    for t in range(H):
        g += gamma**t * path.rewards[t] * psi[:t + 1].sum(axis=0)
    return g


def pgt_estimate(path: Path, policy, gamma: float) -> np.ndarray:
    r"""PGT, eq. (8), one trajectory: :math:`\sum_t (\sum_{t'\ge t}\gamma^{t'} r_{t'})\,\psi_t`."""
    H = _check_one_phase(path)
    psi = _psi(path, policy)
    g = np.zeros(psi.shape[1])
    for t in range(H):
        tail = sum(gamma**k * path.rewards[k] for k in range(t, H))
        g += tail * psi[t]
    return g


def algorithm2_ugpomdp(path: Path, policy) -> np.ndarray:
    """Algorithm 2 (UGPOMDP, eq. 22) as printed: forward, with the running score sum ``v_t``."""
    H = _check_one_phase(path)
    psi = _psi(path, policy)
    v = psi[0].copy()                      # line 1: v_0 = grad log pi(a_0|s_0)
    G = path.rewards[0] * v                # line 2
    for t in range(H - 1):                 # line 3: t = 0 .. H-2
        v = v + psi[t + 1]                 # line 6
        G = G + path.rewards[t + 1] * v    # line 7
    return G


def algorithm3_ugpomdp(path: Path, policy) -> np.ndarray:
    """Algorithm 3 (UGPOMDP, eq. 23) as printed: backward, with the reward-to-go ``R_t``."""
    H = _check_one_phase(path)
    psi = _psi(path, policy)
    R = path.rewards[H - 1]                # line 6
    G = R * psi[H - 1]                     # line 7
    for t in range(H - 2, -1, -1):         # line 8: t = H-2 .. 0
        R = R + path.rewards[t]            # line 9
        G = G + R * psi[t]                 # line 10
    return G


def algorithm6_alpha_ugpomdp(path: Path, policy, gamma: float, alpha: float) -> np.ndarray:
    r"""Algorithm 6 (:math:`\alpha`-UGPOMDP, eq. 12) as printed: forward, rewards weighted :math:`\gamma^{\alpha t}`."""
    H = _check_one_phase(path)
    psi = _psi(path, policy)
    v = psi[0].copy()
    G = path.rewards[0] * v
    for t in range(H - 1):
        v = v + psi[t + 1]
        G = G + gamma ** (alpha * (t + 1)) * path.rewards[t + 1] * v   # line 7
    return G


def _check_two_phase(path: Path) -> tuple[int, int]:
    if len(path.horizons) != 2 or path.length != path.horizons[0] + path.horizons[1] - 1:
        raise ValueError(f"path of length {path.length} does not match horizons {path.horizons}")
    return path.horizons


def algorithm4_qpgt(path: Path, policy, gamma: float) -> np.ndarray:
    """Algorithm 4 (Q-PGT, eq. 9) as printed, on a recorded path of length ``H1 + H2 - 1``."""
    H1, H2 = _check_two_phase(path)
    psi = _psi(path, policy)
    Q = path.rewards[H1 - 1]                         # line 5
    for t in range(H1 - 1, H1 + H2 - 2):             # line 6: t = H1-1 .. H1+H2-3
        Q = Q + path.rewards[t + 1]                  # line 9
    return Q * psi[H1 - 1] / (1.0 - gamma)           # line 10


def algorithm7_alpha_qpgt(path: Path, policy, gamma: float, alpha: float) -> np.ndarray:
    r"""Algorithm 7 (:math:`\alpha`-QPGT, eq. 13) as printed; ``alpha = 1/2`` is RPG."""
    H1, H2 = _check_two_phase(path)
    psi = _psi(path, policy)
    Q = path.rewards[H1 - 1]
    for t in range(H1 - 1, H1 + H2 - 2):
        Q = Q + gamma ** (alpha * ((t + 1) - (H1 - 1))) * path.rewards[t + 1]   # line 9
    return Q * psi[H1 - 1] / (1.0 - gamma)
