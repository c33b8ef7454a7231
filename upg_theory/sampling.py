r"""Vectorised trajectory engine for the policy-gradient estimators (Section 2.2, 3; Appendix D).

Every estimator of the paper is a weighted sum of scores along one sampled trajectory,

.. math:: \widehat G = \sum_t c_t\, \psi_t, \qquad \psi_t = \nabla\log\pi^\theta(a_t\mid s_t),

so a trajectory is summarised by the table of weights
:math:`W(s,a) = \sum_t c_t\, 1[(s_t,a_t)=(s,a)]` and :math:`\widehat G = \sum_{s,a} W(s,a)\,
\nabla\log\pi^\theta(a\mid s)` (``policy.score_sum(W)``). This module draws many trajectories at
once and returns their tables ``W`` (never per-step score vectors):

* ``kind="tail"`` — eqs. (7)/(8) (GPOMDP = PGT), (11)/(23) (UGPOMDP), (12) (:math:`\alpha`-UGPOMDP):
  :math:`c_t = \sum_{t'=t}^{L-1} \beta^{t'} r_{t'}`, the reward-to-go, by one backward pass over
  the stored rewards;
* ``kind="total"`` — eq. (6) (REINFORCE): :math:`c_t = R = \sum_t \beta^t r_t`;
* ``kind="q"`` — eqs. (9)/(13), Algorithms 4 and 7 (Q-PGT, :math:`\alpha`-QPGT, RPG): one weight
  :math:`\widehat Q\,/(1-\gamma)` on the pair :math:`(s_\tau, a_\tau)`, :math:`\tau = H_1 - 1`, with
  :math:`\widehat Q = \sum_{t\ge\tau} \beta^{t-\tau} r_t` (backward recursion
  :math:`Q_t = r_t + \beta Q_{t+1}`, read at :math:`t = \tau`).

Each kind has its own accumulator; ``W`` is one ``np.bincount`` over flat keys
(trajectory, s, a) for S*A <= :data:`DENSE_W_MAX_PAIRS`, else one sort of the keys (packed with
their entry index, so equal keys stay in time order) and ``np.add.reduceat`` into a CSR matrix.

Layout. The horizons are drawn first, so every trajectory's length ``L`` is known before it is
stepped. Trajectories are ranked by decreasing ``L``; the ones alive at step ``t`` are then the
ranks ``0 .. m_t - 1`` and every step works on contiguous prefixes: pairs and rewards are stored
time-major (step after step, rank order within a step). Next state-action pairs come from
Walker/Vose alias tables (O(1) per draw): for small problems one table of the state-action chain
:math:`K[(s,a),(s',a')] = P(s'|s,a)\pi(a'|s')` (one uniform per transition), otherwise a table of
:math:`P(\cdot|s,a)` (dense or CSR rows; built once per MDP, :func:`kernel_tables`) followed by
a table of :math:`\pi(\cdot|s')` (two uniforms). The initial pair is drawn by inversion of the
cumulative distribution (``searchsorted``). With rewards on transitions, the reward of a step is
read with the drawn next state (:class:`TrajectorySampler` Notes).

Randomness and reproducibility (SPEC 7). Trajectories are grouped in fixed blocks of
:data:`BLOCK_SIZE`; block ``b`` draws its horizons and then its uniforms from its own generator,
the ``b``-th child of one ``SeedSequence`` spawned from ``rng``; within a block the uniforms are
laid out time-major in the block's own rank order (:class:`TrajectorySampler` Notes). Several
blocks are stepped together (a chunk) for speed; each trajectory keeps reading its own block's
uniforms, so a trajectory's path, its weights (additions in time order) and every
per-trajectory quantity are bitwise identical for any chunk size. Results depend on the seed,
``n`` and ``block_size`` only. (This layout replaced a trajectory-major one: the same seed gives
other -- equally distributed -- trajectories than before.)

Backends. The engine has two implementations of its inner loops, chosen by the ``backend``
keyword of :class:`TrajectorySampler` (and of :func:`upg_theory.estimators.make`):
``"numpy"`` (array passes over contiguous prefixes, as described above), ``"numba"`` (compiled
loops, :mod:`upg_theory._engine_numba`; needs the optional numba package, ``pip install
'upg-theory[fast]'``) and ``"auto"`` (the default: numba when it can be imported, else numpy);
an unknown name is a ValueError and ``"numba"`` without numba an ImportError. The compiled kernels
read exactly the uniforms the numpy passes read and perform the same floating-point operations in
the same order (no fast-math, no threads), so **every output -- W (dense and CSR), lengths,
horizons, paths, and every Monte Carlo statistic of** :mod:`upg_theory.estimators` **-- is bitwise
identical between the backends** for every seed, ``n``, chunk size and block size
(``tests/test_engine_backends.py``). numba is imported on first use, not with the package; the
kernels compile on their first call (about 5 CPU seconds with an empty cache) and are cached on
disk. With the numba backend a chunk is one block unless ``chunk_size`` says otherwise.

Memory is bounded independently of the number of trajectories: a chunk holds a few buffers of its
number of transitions (at most :data:`CHUNK_ELEMENTS`, :data:`CSR_CHUNK_ELEMENTS` with sparse W)
and, for S*A <= :data:`DENSE_W_MAX_PAIRS`, the dense ``W`` of its trajectories (at most
:data:`DENSE_W_CELLS` cells), except that one block is always simulated whole
(``BLOCK_SIZE * E[L]`` transitions; for expected lengths in the thousands this is the dominant
memory use).

Alongside the engine are the literal, one-trajectory implementations of the printed algorithms
(eqs. (6)-(8), Algorithms 2, 3, 4, 6, 7), which replay a recorded :class:`Path`; they are the
reference the engine is tested against.
"""

from __future__ import annotations

import math
import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import cached_property
from typing import Iterator

import numpy as np
import scipy.sparse as sp

from tabular_mdps import FiniteMDP, LogLinearPolicy
from tabular_mdps.evaluation import check_compatible

__all__ = [
    "BLOCK_SIZE", "continuation", "AliasTable", "alias_table",
    "HorizonLaw", "FixedHorizon", "GeometricHorizon", "TwoPhaseGeometricHorizon",
    "DiscreteHorizon", "TwoPhaseHorizon",
    "TrajectoryRule", "Path", "Block", "TrajectorySampler", "kernel_tables", "root_seed_sequence",
    "reinforce_estimate", "gpomdp_estimate", "pgt_estimate",
    "algorithm2_ugpomdp", "algorithm3_ugpomdp", "algorithm6_alpha_ugpomdp",
    "algorithm4_qpgt", "algorithm7_alpha_qpgt", "rule_estimate", "BACKENDS", "check_backend", "resolve_backend",
]

#: Trajectories per random-number block; each block has its own spawned generator.
BLOCK_SIZE = 4096

#: Above this many joint-table entries (S*A rows times padded row length) the engine samples the
#: next state and the next action from two separate tables instead of one state-action table.
JOINT_MAX_ENTRIES = 2**20

#: With fewer trajectories than this, ``method="auto"`` samples in two stages (PG steps: the joint
#: table would be rebuilt for a few transitions).
JOINT_MIN_TRAJECTORIES = 256

#: Up to this many state-action pairs the weight tables W are dense arrays (block x S x A);
#: above it they are CSR matrices (one row per trajectory).
DENSE_W_MAX_PAIRS = 1024

#: Memory budget per chunk: transitions stepped together (each per-transition buffer -- pairs,
#: rewards, uniforms -- has this many elements at most, except that one block is always simulated
#: whole).
CHUNK_ELEMENTS = 2**20

#: Transitions per chunk when W is sparse (S*A > DENSE_W_MAX_PAIRS): the per-transition buffers of
#: the sort that forms W stay small enough to be cache-resident.
CSR_CHUNK_ELEMENTS = 2**19

#: Largest dense weight table W of one chunk (trajectories times S*A, float64; 16 MiB, below glibc's
#: mmap threshold, so it is not page-faulted in afresh for every chunk). The budget of a
#: chunk is ``clip(2^16 E[L], 2^19, DENSE_W_CELLS)`` cells: short trajectories need few steps per
#: chunk, so a cache-sized W wins; long ones need many steps, whose fixed cost a larger chunk
#: spreads over more trajectories.
DENSE_W_CELLS = 2**21

_INTP = np.intp

#: Engine backends: ``"numba"`` (compiled kernels, needs the optional numba package: the ``fast``
#: extra), ``"numpy"`` (array passes only) and ``"auto"`` (numba when it can be imported).
BACKENDS = ("auto", "numpy", "numba")

#: Blocks per chunk of the numba backend when ``chunk_size`` is not given (its per-step cost is
#: negligible, and one block's uniforms are read contiguously); None: the numpy budget.
COMPILED_BLOCKS_PER_CHUNK = 1

_COMPILED: list = []


def _compiled_kernels():
    """The kernel module, imported (and numba with it) on first request; None without numba."""
    if not _COMPILED:
        try:
            from . import _engine_numba
        except ImportError:
            _engine_numba = None
        _COMPILED.append(_engine_numba)
    return _COMPILED[0]


def check_backend(backend: str) -> str:
    """``backend`` if it can be used, without importing numba for ``"auto"`` (nothing is sampled yet).

    Raises what :func:`resolve_backend` raises for an unknown backend or a missing numba.
    """
    if backend == "auto":
        return backend
    resolve_backend(backend)
    return backend


def resolve_backend(backend: str = "auto") -> str:
    """The engine backend that ``backend`` selects: ``"numba"`` or ``"numpy"``.

    Raises
    ------
    ValueError
        ``backend`` is not one of :data:`BACKENDS`.
    ImportError
        ``backend="numba"`` but numba cannot be imported.
    """
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(f"backend is {backend!r}, expected one of {', '.join(map(repr, BACKENDS))}")
    if backend == "numpy":
        return "numpy"
    if _compiled_kernels() is not None:
        return "numba"
    if backend == "numba":
        raise ImportError("backend 'numba' needs the optional numba package "
                          "(pip install numba, or the extra: pip install 'upg-theory[fast]')")
    return "numpy"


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

    @property
    def max_horizon(self) -> int:
        """The horizon (the largest with positive probability)."""
        return self.horizon

    def survival(self) -> np.ndarray:
        """``P(H > t)`` for ``t = 0, ..., H - 1``: all ones."""
        return np.ones(self.horizon)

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


class DiscreteHorizon(HorizonLaw):
    r"""A horizon law of the user's own with finite support: :math:`P(H = h) = \mathrm{pmf}[h-1]`.

    Parameters
    ----------
    pmf : array_like, shape (K,)
        Probabilities of ``H = 1, ..., K``: non-negative, summing to 1 within 1e-12 (they are
        then divided by their sum). Trailing zeros are dropped.

    Notes
    -----
    ``H`` is drawn by inversion of the cumulative distribution, one uniform per trajectory.
    """

    def __init__(self, pmf):
        try:
            w = np.array(pmf, dtype=np.float64).ravel()
        except (TypeError, ValueError):
            raise ValueError(f"pmf is {pmf!r}, expected an array of probabilities") from None
        if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("pmf must be a non-empty array of finite, non-negative probabilities")
        if abs(float(w.sum()) - 1.0) > 1e-12:
            raise ValueError(f"pmf sums to {float(w.sum())!r}, expected 1")
        last = int(np.flatnonzero(w)[-1])
        self.pmf = w[:last + 1] / w.sum()
        self.pmf.setflags(write=False)
        self._cdf = np.cumsum(self.pmf)

    @property
    def max_horizon(self) -> int:
        """The largest horizon with positive probability."""
        return int(self.pmf.shape[0])

    def draw(self, rng, n):
        u = rng.random(n)
        h = np.searchsorted(self._cdf, u, side="right") + 1
        return np.minimum(h, self.max_horizon).astype(np.int64).reshape(n, 1)

    def survival(self) -> np.ndarray:
        """``P(H > t)`` for ``t = 0, ..., max_horizon - 1``."""
        return np.concatenate([[1.0], 1.0 - self._cdf[:-1]]).clip(0.0, 1.0)

    def mean_length(self):
        return float(np.arange(1, self.max_horizon + 1) @ self.pmf)

    def __repr__(self):
        return f"DiscreteHorizon(pmf={self.pmf.tolist()!r})"


class TwoPhaseHorizon(HorizonLaw):
    r"""Two independent one-phase laws, as in Algorithms 4 and 7 but of any kind: ``H_1`` from
    ``first``, then ``H_2`` from ``second`` (all ``H_1`` of a block, then all ``H_2``).

    The trajectory visits ``L = H_1 + H_2 - 1`` pairs; rewards count from ``tau = H_1 - 1``.
    """

    n_phases = 2

    def __init__(self, first: HorizonLaw, second: HorizonLaw):
        for name, law in (("first", first), ("second", second)):
            if not isinstance(law, HorizonLaw) or law.n_phases != 1:
                raise ValueError(f"{name} is {law!r}, expected a one-phase HorizonLaw")
        self.first, self.second = first, second

    def draw(self, rng, n):
        h1 = self.first.draw(rng, n)[:, 0]
        h2 = self.second.draw(rng, n)[:, 0]
        return np.stack([h1, h2], axis=1).astype(np.int64, copy=False)

    def lengths(self, horizons):
        return horizons[:, 0] + horizons[:, 1] - 1

    def starts(self, horizons):
        return horizons[:, 0] - 1

    def mean_length(self):
        return self.first.mean_length() + self.second.mean_length() - 1.0

    def __repr__(self):
        return f"TwoPhaseHorizon({self.first!r}, {self.second!r})"


class TwoPhaseGeometricHorizon(TwoPhaseHorizon):
    r"""The two horizons of Algorithms 4 and 7: :math:`H_1 - 1 \sim \mathrm{Geom}(q_1)`,
    :math:`H_2 - 1 \sim \mathrm{Geom}(q_2)`, drawn in that order (all ``H_1`` of a block, then
    all ``H_2``).

    The trajectory visits ``L = H_1 + H_2 - 1`` pairs; rewards count from ``tau = H_1 - 1``. The
    :class:`TwoPhaseHorizon` of two :class:`GeometricHorizon` laws, with their success
    probabilities as attributes.
    """

    def __init__(self, q1: float, q2: float):
        self.q1 = _check_success(q1, "q1")
        self.q2 = _check_success(q2, "q2")

    def draw(self, rng, n):
        h1 = rng.geometric(self.q1, size=n)
        h2 = rng.geometric(self.q2, size=n)
        return np.stack([h1, h2], axis=1).astype(np.int64, copy=False)

    def mean_length(self):
        return 1.0 / self.q1 + 1.0 / self.q2 - 1.0

    @property
    def first(self) -> "GeometricHorizon":
        """The law of ``H_1``."""
        return GeometricHorizon(self.q1)

    @property
    def second(self) -> "GeometricHorizon":
        """The law of ``H_2``."""
        return GeometricHorizon(self.q2)

    def __repr__(self):
        return f"TwoPhaseGeometricHorizon(q1={self.q1!r}, q2={self.q2!r})"


_KINDS = ("tail", "total", "q")


def _baseline_table(baseline, mdp: FiniteMDP, policy) -> np.ndarray | None:
    """The baseline as a read-only (S, A) table (a state baseline repeated over actions)."""
    if baseline is None:
        return None
    b = baseline(mdp, policy) if callable(baseline) else baseline
    S, A = mdp.n_states, mdp.n_actions
    try:
        b = np.array(b, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"baseline is not a numeric array ({type(b).__name__})") from None
    if b.shape == (S,):
        b = np.repeat(b[:, None], A, axis=1)
    elif b.shape != (S, A):
        raise ValueError(f"baseline has shape {b.shape}, expected (S,) = ({S},) for a state "
                         f"baseline or (S, A) = ({S}, {A}) for a state-action baseline")
    if not np.all(np.isfinite(b)):
        raise ValueError("baseline has a non-finite value")
    b.setflags(write=False)
    return b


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
    baseline : None, array (S,) or (S, A), or callable ``(mdp, policy) -> array``
        Subtracted from the weights: for ``tail`` and ``total`` the weight of pair ``t`` becomes
        :math:`c_t - \beta^t b(s_t)` (or :math:`b(s_t, a_t)`), for ``q`` the weight of the pair at
        :math:`\tau` becomes :math:`\widehat Q - b(s_\tau[, a_\tau])`; ``scale`` multiplies the
        difference. A state baseline leaves the mean unchanged; a state-action baseline in general
        does not (:func:`upg_theory.exact_moments.rule_moments` gives the exact bias). A callable
        is called once per MDP and policy (e.g. ``lambda mdp, pol: evaluate(mdp, pol).V``).
        Not compared by ``==``.

    Examples
    --------
    UGPOMDP with the state baseline :math:`V^\pi` (eq. 11 with a baseline):

    >>> from tabular_mdps import evaluate
    >>> rule = TrajectoryRule("tail", discount=1.0, horizons=GeometricHorizon(1 - 0.9),
    ...                       baseline=lambda mdp, pol: evaluate(mdp, pol).V)
    """

    kind: str
    discount: float
    horizons: HorizonLaw
    scale: float = 1.0
    baseline: object = field(default=None, compare=False)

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
        b = self.baseline
        if b is not None and not callable(b):
            arr = np.asarray(b)
            if arr.ndim not in (1, 2) or not np.issubdtype(arr.dtype, np.number):
                raise ValueError(f"baseline has shape {arr.shape} ({arr.dtype}), expected a "
                                 "numeric (S,) or (S, A) array or a callable (mdp, policy)")

    def baseline_table(self, mdp: FiniteMDP, policy) -> np.ndarray | None:
        """The baseline on ``mdp`` under ``policy`` as an (S, A) table, or None without one."""
        return _baseline_table(self.baseline, mdp, policy)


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
    rows = np.arange(m)
    rows2 = rows[:, None]  # (plain fancy indexing: take/put_along_axis cost more than the draws
    qs = q[rows2, order]   # for the small tables of a PG step)
    prob_s = np.ones((m, K))
    alias_s = np.empty((m, K), dtype=_INTP)
    alias_s[:] = np.arange(K, dtype=_INTP)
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
    prob[rows2, order] = prob_s
    alias[rows2, order] = order[rows2, alias_s]
    return AliasTable(prob=prob, alias=alias)


class _AliasSampler:
    """Flat alias tables for O(1) vectorised draws: ``draw(rows, u)`` -> mapped column values.

    ``extra`` (optional, same shape as ``p``) is a second value per column -- the reward of a
    transition -- read with the same flat output index as the column value (``extra_out``).
    """

    def __init__(self, p: np.ndarray, values: np.ndarray, extra: np.ndarray | None = None):
        tab = alias_table(p)
        m, K = tab.prob.shape
        self.K = K
        self.prob = np.ascontiguousarray(tab.prob.ravel())
        vals = np.asarray(values, dtype=_INTP).reshape(m, K)
        self.out = _with_alias(vals, tab.alias)
        self.extra_out = (None if extra is None else
                          _with_alias(np.asarray(extra, dtype=np.float64).reshape(m, K), tab.alias))
        self._tab, self._vals = tab, vals

    @property
    def table(self) -> AliasTable:
        """The :class:`AliasTable` the flat arrays hold (read back from them after an in-place
        update, :meth:`TrajectorySampler.update_policy`)."""
        if self._tab is None:
            m, K = self._vals.shape
            prob = self.prob.reshape(m, K).copy()
            alias = self.out.reshape(m, K, 2)[:, :, 0] - np.arange(0, m * K, K)[:, None]
            self._tab = AliasTable(prob=prob, alias=alias)
        return self._tab

    @cached_property
    def threshold(self) -> np.ndarray:
        """Column ``j`` is kept iff ``u K < j + prob`` (the fractional part of ``u K`` below prob)."""
        return np.ascontiguousarray((self.table.prob + np.arange(self.K)).ravel())

    @cached_property
    def direct(self) -> bool:
        """Whether each column's value is the column itself (dense joint tables)."""
        m, K = self._vals.shape
        return bool(np.array_equal(self._vals, np.broadcast_to(np.arange(K), (m, K))))

    @cached_property
    def alias_values(self) -> np.ndarray:
        """The value of each column's alias (flat): all a direct table needs to look up."""
        return np.ascontiguousarray(np.take_along_axis(self._vals, self.table.alias, axis=1).ravel())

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


def _with_alias(vals: np.ndarray, alias: np.ndarray) -> np.ndarray:
    """Flat table ``out[2 (row K + col) + keep]``: the alias's value (rejected) or the column's."""
    m, K = vals.shape
    out = np.empty((m, K, 2), dtype=vals.dtype)
    out[:, :, 0] = np.take_along_axis(vals, alias, axis=1)  # rejected: the alias
    out[:, :, 1] = vals                                      # accepted: the column
    return out.ravel()


class _Work:
    """Per-trajectory scratch buffers of one chunk (reused by every step)."""

    def __init__(self, n: int):
        self.v = np.empty(n)
        self.p = np.empty(n)
        self.j = np.empty(n, dtype=_INTP)
        self.i = np.empty(n, dtype=_INTP)
        self.k = np.empty(n, dtype=bool)
        self.s = np.empty(n, dtype=_INTP)
        self.src = np.empty(n, dtype=_INTP)
        self.u = np.empty(n)


def _alias_draw(smp: _AliasSampler, rows, u, out, w: _Work, m: int) -> np.ndarray:
    """Inlined :meth:`_AliasSampler.draw` on preallocated buffers; writes the columns to ``out``.

    Returns the flat output index (a view into ``w.i``), which also addresses ``smp.extra_out``.
    """
    v = w.v[:m]
    np.multiply(u, smp.K, out=v)
    j = w.j[:m]
    np.copyto(j, v, casting="unsafe")  # truncation = floor for v >= 0
    idx = w.i[:m]
    np.multiply(rows, smp.K, out=idx)
    idx += j
    v -= j  # fractional part
    pr = w.p[:m]
    smp.prob.take(idx, out=pr, mode="clip")  # indices are valid: clip skips buffering
    keep = w.k[:m]
    np.less(v, pr, out=keep)
    idx <<= 1
    idx += keep
    smp.out.take(idx, out=out, mode="clip")
    return idx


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


# ----------------------------------------------------------------------------- kernel tables
def _real_probs(policy) -> np.ndarray:
    pi = np.asarray(policy.probs)
    if np.iscomplexobj(pi):
        raise ValueError("policy has complex parameters; sampling needs a real policy")
    return np.asarray(pi, dtype=np.float64)


def _csr_rows_padded(P: sp.csr_matrix, R: sp.csr_matrix | None = None):
    """Rows of a CSR matrix padded to equal length: (probabilities, column indices, rewards).

    ``R`` (transition rewards with exactly ``P``'s pattern, ``R.data`` aligned with ``P.data``)
    is padded the same way; the third result is None without it.
    """
    nnz = np.diff(P.indptr)
    Kmax = max(int(nnz.max()), 1)
    m = P.shape[0]
    rows = np.repeat(np.arange(m), nnz)
    slot = np.arange(P.indices.size) - np.repeat(P.indptr[:-1], nnz)
    probs = np.zeros((m, Kmax))
    cols = np.zeros((m, Kmax), dtype=_INTP)
    probs[rows, slot] = P.data
    cols[rows, slot] = P.indices
    rew = None
    if R is not None:
        rew = np.zeros((m, Kmax))
        rew[rows, slot] = R.data
    # padded slots have probability 0 and are never returned; point them at a valid column
    cols[probs == 0] = np.broadcast_to(cols[:, :1], (m, Kmax))[probs == 0]
    return probs, cols, rew


class _KernelTables:
    """What the sampler needs of an MDP alone, built once per MDP (:func:`kernel_tables`).

    ``Pp, Pc, Rp``: the rows of ``P(.|s,a)`` padded to ``K`` columns (probabilities, next states,
    transition rewards or None); ``state``: their alias tables (two-stage sampling, built on first
    use); ``rho``: inversion table of the initial state; ``rewards``: ``r(s, a)`` flat.
    """

    def __init__(self, mdp: FiniteMDP):
        S, A = mdp.n_states, mdp.n_actions
        P = mdp.P_matrix
        R = mdp.R
        if sp.issparse(P):
            self.Pp, self.Pc, self.Rp = _csr_rows_padded(P, R)
        else:
            self.Pp = np.asarray(P)
            self.Pc = np.broadcast_to(np.arange(S, dtype=_INTP), (S * A, S))
            self.Rp = None if R is None else np.asarray(R, dtype=np.float64).reshape(S * A, S)
        self.rewards = np.ascontiguousarray(mdp.r, dtype=np.float64).ravel()
        self.rho = np.asarray(mdp.rho, dtype=np.float64)
        self.rho_cdf = _CdfSampler(self.rho)
        self.transition_rewards = bool(mdp.has_transition_rewards)
        self._state = None
        self._compiled_state = None

    @property
    def state(self) -> _AliasSampler:
        if self._state is None:
            self._state = _AliasSampler(self.Pp, self.Pc, self.Rp)
        return self._state

    def compiled_state(self, E) -> tuple:
        """:attr:`state` as the first table's arguments of ``_engine_numba.forward`` (module
        ``E``), built on first use and kept: the int32 copy of its aliases (``S A K`` entries,
        4.5 ms of a 6 ms PG batch at S = 1000 when it was rebuilt per policy) is per MDP."""
        if self._compiled_state is None:
            self._compiled_state = _first_table_args(self.state, E.TWO_STAGE,
                                                     self.transition_rewards, E)
        return self._compiled_state


def _first_table_args(t1: _AliasSampler, mode: int, trans: bool, E) -> tuple:
    """``(K1, thr1, prob1, out1, alias1, direct1, extra1)`` of ``_engine_numba.forward`` for the
    first (joint or next-state) table ``t1`` in ``mode``; ``trans``: rewards on transitions."""
    f64, i64 = np.float64, np.int64
    none_f = np.empty(0)
    thr = t1.threshold if mode == E.JOINT_PAIRS else none_f
    extra = t1.extra_out if trans else none_f
    # tables whose kept value is the column itself: only the aliases (int32) are looked up
    direct = mode != E.JOINT_TRANSITIONS and not trans and t1.direct and t1.K < 2**31
    alias = (t1.out.reshape(-1, 2)[:, 0].astype(np.int32) if direct
             else np.empty(0, dtype=np.int32))
    a = E.as_kernel_array
    return (int(t1.K), a(thr, f64), a(t1.prob, f64), a(t1.out, i64), a(alias, np.int32),
            bool(direct), a(extra, f64))


_TABLES: "weakref.WeakKeyDictionary[FiniteMDP, _KernelTables]" = weakref.WeakKeyDictionary()


def kernel_tables(mdp: FiniteMDP) -> _KernelTables:
    """The policy-independent sampling tables of ``mdp``, cached for the MDP's lifetime.

    A :class:`TrajectorySampler` for a new policy on the same MDP rebuilds only the policy's tables
    (PG runs build one sampler per iterate).
    """
    tab = _TABLES.get(mdp)
    if tab is None:
        tab = _TABLES[mdp] = _KernelTables(mdp)
    return tab


# ----------------------------------------------------------------------------- the engine
class TrajectorySampler:
    r"""Draws many trajectories of ``policy`` on ``mdp`` at once and returns their weight tables.

    Parameters
    ----------
    mdp : FiniteMDP
        Dense or sparse kernel; rewards on pairs or on transitions.
    policy : SoftmaxPolicy or LogLinearPolicy
        Real parameters.
    method : {"auto", "joint", "two_stage"}
        ``joint``: one alias table of the state-action chain ``P(s'|s,a) pi(a'|s')`` (one uniform
        per transition); ``two_stage``: next state then next action (two uniforms). ``auto`` picks
        ``joint`` when its table has at most :data:`JOINT_MAX_ENTRIES` entries and ``n`` is not
        below :data:`JOINT_MIN_TRAJECTORIES`.
    n : int, optional
        Number of trajectories the sampler is built for (a hint for ``auto``): for a handful of
        trajectories, as in a PG step, building the joint table costs more than it saves, and
        ``two_stage`` rebuilds only the policy's table (the kernel's is cached per MDP).
    backend : {"auto", "numpy", "numba"}
        Implementation of the inner loops (module doc, *Backends*); results are bitwise the same.
        The resolved name is the attribute ``backend``.

    Notes
    -----
    The tables of ``P`` come from :func:`kernel_tables` (built once per MDP); only the policy's
    tables are built here.

    Random numbers of a block (the stream it draws from its own generator, after its horizons).
    The block's trajectories are ranked by decreasing length ``L`` (ties in block order), so the
    trajectories alive at step ``t`` are the ranks ``0 .. m_t - 1``, ``m_t = #{L > t}``. The block
    draws one array of ``d`` rows of ``nu`` uniforms (``nu = 1`` joint, ``2`` two-stage: the state's
    uniform, then the action's), laid out time-major: first the initial draws of ranks
    ``0 .. nb-1``, then for ``t = 0, 1, ...`` the draws of the transitions out of step ``t`` of
    ranks ``0 .. d_t - 1``, where ``d_t = m_{t+1}`` (rewards on pairs) or ``d_t = m_t`` (rewards on
    transitions: the last pair's next state is drawn too, for its reward
    :math:`R(s_{L-1}, a_{L-1}, s_L)`). The initial pair is drawn by inversion of ``rho(s) pi(a|s)``
    (joint) or of ``rho`` and then the alias table of ``pi(.|s_0)``.

    Reward of step ``t``: ``r(s_t, a_t)`` (pairs), or, after drawing ``s_{t+1}`` from the row of
    ``(s_t, a_t)``, ``R(s_t, a_t, s_{t+1})`` -- ``mdp.R.reshape(S*A, S)[x, s']`` for a dense kernel,
    ``mdp.R.data[k]`` for the drawn nonzero ``k`` of ``P``'s CSR row.
    """

    def __init__(self, mdp: FiniteMDP, policy: LogLinearPolicy, method: str = "auto",
                 n: int | None = None, *, backend: str = "auto"):
        check_compatible(mdp, policy)
        if method not in ("auto", "joint", "two_stage"):
            raise ValueError(f"method is {method!r}, expected 'auto', 'joint' or 'two_stage'")
        self._mdp, self._policy = mdp, policy   # for the rules' baselines
        self.backend = resolve_backend(backend)
        pi = _real_probs(policy)
        S, A = mdp.n_states, mdp.n_actions
        self.n_states, self.n_actions, self.n_pairs = S, A, S * A
        tab = kernel_tables(mdp)
        self.tables = tab
        self.rewards = tab.rewards
        self.transition_rewards = mdp.has_transition_rewards
        Kp = tab.Pp.shape[1]
        if method == "auto":
            small = n is not None and n < JOINT_MIN_TRAJECTORIES
            method = "joint" if S * A * Kp * A <= JOINT_MAX_ENTRIES and not small else "two_stage"
        self.method = method
        self.n_uniforms = 1 if method == "joint" else 2
        if method != "joint":
            self._state = tab.state
        self._build_policy_tables(pi)

    def _build_policy_tables(self, pi: np.ndarray) -> None:
        """The tables of the policy ``pi`` (S, A): the joint table and initial inversion table, or
        the action table; and their compiled-kernel arguments."""
        S, A, tab = self.n_states, self.n_actions, self.tables
        pairs = np.arange(S * A, dtype=_INTP).reshape(S, A)
        if self.n_uniforms == 1:
            # K[(s,a), (k, a')] = P(c_k|s,a) pi(a'|c_k), column value c_k*A + a'
            probs = (tab.Pp[:, :, None] * pi[tab.Pc]).reshape(S * A, -1)
            values = pairs[tab.Pc].reshape(S * A, -1)
            rew = None if tab.Rp is None else np.repeat(tab.Rp, A, axis=1)
            self._next = _AliasSampler(probs, values, rew)
            self._init = _CdfSampler((tab.rho[:, None] * pi).ravel())
        else:
            self._action = _AliasSampler(pi, pairs)
        self._kernel_args = self._initial_args = None
        if self.backend == "numba":
            self._kernel_args = self._compiled_tables()
            self._initial_args = self._compiled_initial_tables()

    def update_policy(self, policy: LogLinearPolicy) -> None:
        """Draw from now on from ``policy`` (same MDP, same S and A): a PG run keeps one sampler.

        Only the policy's tables change. Two-stage sampling (every PG batch below
        :data:`JOINT_MIN_TRAJECTORIES`) rewrites the action table in place -- with the numba
        backend by the compiled :func:`upg_theory._engine_numba.policy_alias`, bitwise the table
        :func:`alias_table` builds -- so the compiled arguments stay valid; a joint sampler
        rebuilds its tables. Draws equal those of a new ``TrajectorySampler(mdp, policy, ...)``
        with the same method and backend, bitwise (``tests/test_sampler_update_policy.py``).
        """
        S, A = self.n_states, self.n_actions
        if (policy.n_states, policy.n_actions) != (S, A):
            raise ValueError(f"policy has shape ({policy.n_states}, {policy.n_actions}), the "
                             f"sampler's MDP ({S}, {A})")
        pi = _real_probs(policy)
        self._policy = policy
        if self.n_uniforms == 1:
            self._build_policy_tables(pi)
            return
        act = self._action
        if self.backend == "numba":
            p = np.ascontiguousarray(pi, dtype=np.float64)   # read only: no copy needed
            if not (p.min() >= 0.0 and p.max() < np.inf):   # NaN fails both
                raise ValueError("p must be finite and non-negative")
            tot = p.sum(axis=1, keepdims=True)
            if not tot.min() > 0.0:
                raise ValueError(f"row {int(np.argmin(tot[:, 0]))} of p has no positive entry")
            _compiled_kernels().policy_alias(p * (A / tot), act.prob, act.out)
        else:
            new = alias_table(pi)
            act.prob[:] = new.prob.ravel()
            act.out.reshape(S, A, 2)[:, :, 0] = new.alias + np.arange(0, S * A, A)[:, None]
        act._tab = None   # read back from the flat arrays on request (``_AliasSampler.table``)
        for stale in ("threshold", "alias_values"):
            act.__dict__.pop(stale, None)

    def _buffer(self, name: str, size: int, dtype) -> np.ndarray:
        """A fresh array of ``size`` entries, or (``run(..., reuse=True)``) a prefix of the
        sampler's kept buffer ``name``, grown when too small (``grown[:k] = buf[:k]`` in
        :meth:`run` copies between distinct buffers: a grown one is new)."""
        if not getattr(self, "_reusing", False):
            return np.empty(size, dtype=dtype)
        pool = self.__dict__.setdefault("_pool", {})
        have = pool.get(name)
        if have is None or have.shape[0] < size:
            have = pool[name] = np.empty(max(size, 1), dtype=dtype)
        return have[:size]

    def _compiled_initial_tables(self) -> tuple:
        """The initial-draw tables as the arguments of ``_engine_numba.initial``."""
        a = _compiled_kernels().as_kernel_array
        if self.n_uniforms == 1:
            cdf, act = self._init, (0, np.empty(0), np.empty(0, dtype=np.int64))
        else:
            cdf = self.tables.rho_cdf
            act = (int(self._action.K), a(self._action.prob, np.float64),
                   a(self._action.out, np.int64))
        return (self.n_uniforms == 2, a(cdf.cdf, np.float64), float(cdf.total),
                int(cdf.last)) + act

    def _compiled_tables(self) -> tuple:
        """The sampling tables as the arguments of ``_engine_numba.forward`` (fixed dtypes).

        Two-stage sampling reads the kernel's table as prepared once per MDP
        (:meth:`_KernelTables.compiled_state`); only the policy's action table is converted here.
        """
        E = _compiled_kernels()
        f64, i64 = np.float64, np.int64
        none_f, none_i = np.empty(0), np.empty(0, dtype=i64)
        trans = bool(self.transition_rewards)
        K2, prob2, out2 = 0, none_f, none_i
        if self.n_uniforms == 1:
            mode = E.JOINT_TRANSITIONS if trans else E.JOINT_PAIRS
            first = _first_table_args(self._next, mode, trans, E)
        else:
            mode = E.TWO_STAGE
            first = self.tables.compiled_state(E)
            t2 = self._action
            K2, prob2, out2 = t2.K, t2.prob, t2.out
        a = E.as_kernel_array
        return ((int(mode), trans) + first
                + (int(K2), a(prob2, f64), a(out2, i64), a(self.rewards, f64)))

    # --------------------------------------------------------------- public API
    def run(self, rule: TrajectoryRule, n: int, rng=None, *, chunk_size: int | None = None,
            block_size: int = BLOCK_SIZE, record_paths: bool = False,
            reuse: bool = False) -> Iterator[Block]:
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
        reuse : bool
            Work in the sampler's own buffers, kept from call to call (numba backend): the ``W``
            of a yielded block is overwritten by the next block or call, so read it first. For
            a PG loop, whose fresh per-batch arrays (uniforms, pairs, rewards, ``W``) were
            page-faulted in anew on every iterate. Results are the same.
        """
        n = _check_count(n, "n")
        block_size = _check_count(block_size, "block_size")
        per_chunk = COMPILED_BLOCKS_PER_CHUNK if self.backend == "numba" else None
        if chunk_size is not None:
            per_chunk = max(1, -(-_check_count(chunk_size, "chunk_size") // block_size))
        root = root_seed_sequence(rng)
        base = rule.baseline_table(self._mdp, self._policy)
        base = None if base is None else base.ravel()
        dense = self.n_pairs <= DENSE_W_MAX_PAIRS
        cap = CHUNK_ELEMENTS if dense else CSR_CHUNK_ELEMENTS  # transitions per chunk
        mean_L = float(rule.horizons.mean_length())
        w_cap = int(min(max(2**16 * mean_L, 2**19), DENSE_W_CELLS)) if np.isfinite(mean_L) else 2**19
        nu = self.n_uniforms
        self._reusing = bool(reuse) and self.backend == "numba"
        buf = self._buffer("U", 0, np.float64) if self._reusing else np.empty(0)
        pending, pend_traj, pend_T, used = [], 0, 0, 0
        for b in range(-(-n // block_size)):
            gen = np.random.default_rng(root.spawn(1)[0])
            blk = self._draw_horizons(rule, gen, min(block_size, n - b * block_size))
            if per_chunk is None and pending:
                cells = (pend_traj + blk.n) * self.n_pairs if dense else 0
                if cells > w_cap or pend_T + blk.T > cap:
                    yield from self._run_chunk(rule, pending, buf, record_paths, base)
                    pending, pend_traj, pend_T, used = [], 0, 0, 0
            need = (used + blk.n_draws) * nu
            if need > buf.shape[0]:  # a larger buffer; the pending blocks' uniforms move with it
                size = need if per_chunk is not None else max(need, (cap + 2 * blk.n) * nu)
                grown = self._buffer("U", size, np.float64) if self._reusing else np.empty(size)
                grown[:used * nu] = buf[:used * nu]
                buf = grown
            # the block's stream: its uniforms, drawn after its horizons (class Notes)
            gen.random(out=buf[used * nu:need])
            blk.row0 = used
            used += blk.n_draws
            pending.append(blk)
            pend_traj += blk.n
            pend_T += blk.T
            if per_chunk is not None and len(pending) == per_chunk:
                yield from self._run_chunk(rule, pending, buf, record_paths, base)
                pending, pend_traj, pend_T, used = [], 0, 0, 0
        if pending:
            yield from self._run_chunk(rule, pending, buf, record_paths, base)

    # --------------------------------------------------------------- one block's random numbers
    def _draw_horizons(self, rule: TrajectoryRule, gen: np.random.Generator, nb: int) -> "_BlockDraw":
        """Horizons, ranks by decreasing length and number of draws of one block (class Notes)."""
        law = rule.horizons
        H = law.draw(gen, nb)
        L = np.ascontiguousarray(law.lengths(H), dtype=_INTP)
        tau = np.ascontiguousarray(law.starts(H), dtype=_INTP)
        if self.backend == "numba":  # checks, ranks and alive counts in one compiled pass
            status, order, alive, T = _compiled_kernels().block_layout(
                L.astype(np.int64, copy=False), tau.astype(np.int64, copy=False))
            if status == 0:
                n_draws = nb + (T if self.transition_rewards else T - nb)
                return _BlockDraw(H=H, L=L, tau=tau, order=order, alive=alive, T=int(T),
                                  n_draws=int(n_draws))
        if np.any(L < 1):
            raise ValueError("horizon law produced a trajectory with no state-action pair")
        if np.any(tau < 0) or np.any(tau >= L):
            raise ValueError("horizon law produced a reward start outside its trajectory")
        if self.backend == "numba":  # the same permutation by a compiled counting sort
            order = _compiled_kernels().ranks_by_length(L.astype(np.int64, copy=False),
                                                         int(L.max()))
        else:
            order = np.argsort(-L, kind="stable")  # rank -> trajectory of the block
        L_sorted = L[order]
        alive = np.searchsorted(-L_sorted, -np.arange(int(L_sorted[0]) + 1), side="left")
        T = int(alive.sum())
        n_draws = nb + (T if self.transition_rewards else T - nb)
        return _BlockDraw(H=H, L=L, tau=tau, order=order, alive=alive, T=T, n_draws=n_draws)

    # --------------------------------------------------------------- one chunk of blocks
    def _run_chunk(self, rule, blocks, buf, record_paths, base=None) -> Iterator[Block]:
        lay = _ChunkLayout(blocks, buf, self.n_uniforms, self.transition_rewards)
        compiled = self.backend == "numba"
        X, Rw = self._forward_compiled(lay) if compiled else self._forward(lay)
        paths = self._paths(lay, X, Rw, blocks) if record_paths else None
        kind, beta, scale = rule.kind, float(rule.discount), float(rule.scale)
        W_b = None
        if base is not None and kind != "q":   # before the accumulators overwrite X
            W_b = self._baseline_weights(lay, X, base, beta, scale)
        if compiled:
            W = self._weights_compiled(kind, lay, X, Rw, beta, scale, base)
        elif kind == "tail":
            W = self._tail_weights(lay, X, Rw, beta, scale)
        elif kind == "total":
            W = self._total_weights(lay, X, Rw, beta, scale)
        else:
            W = self._q_weights(lay, X, Rw, beta, scale, base)
        if W_b is not None:
            W = W - W_b if sp.issparse(W) else np.subtract(W, W_b, out=W)
        start = 0
        for i, blk in enumerate(blocks):
            stop = start + blk.n
            Wb = W if len(blocks) == 1 else W[start:stop]  # a CSR slice would copy
            yield Block(W=Wb, lengths=blk.L.astype(np.int64), horizons=blk.H,
                        paths=None if paths is None else paths[i])
            start = stop

    def _uniforms(self, lay: "_ChunkLayout", seg: int, d: int, w: _Work, col: int = 0):
        """The uniforms of draw segment ``seg`` (0: initial; ``t + 1``: out of step ``t``) of the
        chunk's ranks ``0 .. d-1``, read from their blocks' streams (a view for one block)."""
        nu = lay.nu
        if lay.single:
            p = (lay.row0 + int(lay.seg_off[0][seg])) * nu + col
            return lay.U[p:p + d * nu:nu]
        src = w.src[:d]
        lay.seg_base[seg].take(lay.blk_of_rank[:d], out=src, mode="clip")
        src += lay.local_rank[:d]
        if col:
            src += col
        u = w.u[:d]
        lay.U.take(src, out=u, mode="clip")
        return u

    def _forward(self, lay: "_ChunkLayout"):
        """Step all trajectories of the chunk: pairs ``X`` and rewards ``Rw``, time-major (rank
        order within a step); the arrays have ``m_0`` slack entries at the end."""
        T, M = lay.T, lay.alive
        n_c = int(M[0])
        X = np.empty(T + n_c, dtype=_INTP)
        Rw = np.empty(T + n_c)
        w = _Work(n_c)
        self._initial(lay, X[:n_c], w)
        trans = self.transition_rewards
        joint = self.n_uniforms == 1
        if joint and not trans:
            self._forward_joint(lay, X, Rw, w)
            return X, Rw
        pos = 0
        for t in range(lay.L_max):
            m = int(M[t])
            m2 = int(M[t + 1])
            xa = X[pos:pos + m]
            d = m if trans else m2
            if not trans:
                self.rewards.take(xa, out=Rw[pos:pos + m], mode="clip")
            if d:
                xn = X[pos + m:pos + m + d]  # beyond m2: scratch, overwritten by the next step
                if joint:
                    idx = _alias_draw(self._next, xa[:d], self._uniforms(lay, t + 1, d, w), xn, w, d)
                    rew_tab = self._next.extra_out
                else:
                    s = w.s[:d]
                    idx = _alias_draw(self._state, xa[:d], self._uniforms(lay, t + 1, d, w), s, w, d)
                    if trans:
                        self._state.extra_out.take(idx, out=Rw[pos:pos + m], mode="clip")
                    _alias_draw(self._action, s, self._uniforms(lay, t + 1, d, w, 1), xn, w, d)
                    rew_tab = None
                if trans and joint:
                    rew_tab.take(idx, out=Rw[pos:pos + m], mode="clip")
            pos += m
        return X, Rw

    def _forward_joint(self, lay, X, Rw, w: _Work):
        """:meth:`_forward` for the joint sampler with rewards on pairs, with the alias draw inlined.

        Draw: ``v = u K``, column ``j = floor(v)``, kept iff ``v < j + prob`` (Marsaglia's square
        histogram, the threshold ``j + prob`` stored), else its alias; for a dense kernel the
        column's value is ``j`` itself, so only the alias values are looked up.
        """
        M = lay.alive
        nxt = self._next
        K, thr, rewards = nxt.K, nxt.threshold, self.rewards
        direct = nxt.direct
        alias_vals = nxt.alias_values if direct else nxt.out
        single = lay.single
        if single:
            U, u0 = lay.U, lay.row0
            seg_off = lay.seg_off[0]
        else:
            U, seg_base, blk, local = lay.U, lay.seg_base, lay.blk_of_rank, lay.local_rank
        pos = 0
        for t in range(lay.L_max):
            m = int(M[t])
            m2 = int(M[t + 1])
            xa = X[pos:pos + m]
            rewards.take(xa, out=Rw[pos:pos + m], mode="clip")  # valid indices: clip skips checks
            if m2 == 0:
                break
            if single:
                p = u0 + int(seg_off[t + 1])
                u = U[p:p + m2]
            else:
                u = w.src[:m2]
                seg_base[t + 1].take(blk[:m2], out=u, mode="clip")
                u += local[:m2]
                u = U.take(u, out=w.u[:m2], mode="clip")
            v = w.v[:m2]
            np.multiply(u, K, out=v)
            j = w.j[:m2]
            np.copyto(j, v, casting="unsafe")  # truncation = floor for v >= 0
            idx = w.i[:m2]
            np.multiply(xa[:m2], K, out=idx)
            idx += j
            pr = w.p[:m2]
            thr.take(idx, out=pr, mode="clip")
            keep = w.k[:m2]
            np.less(v, pr, out=keep)
            xn = X[pos + m:pos + m + m2]
            if direct:
                alias_vals.take(idx, out=xn, mode="clip")
                np.copyto(xn, j, where=keep)
            else:
                idx <<= 1
                idx += keep
                alias_vals.take(idx, out=xn, mode="clip")
            pos += m

    # --------------------------------------------------------------- compiled backend
    def _forward_compiled(self, lay: "_ChunkLayout"):
        """:meth:`_forward` by the compiled kernel: the same uniforms, the same pairs and rewards."""
        E = _compiled_kernels()
        T, M = lay.T, lay.alive
        n_c = int(M[0])
        X = self._buffer("X", T + n_c, _INTP)
        Rw = self._buffer("Rw", T + n_c, np.float64)
        if lay.single:  # one block: rank i reads row (row0 + seg_off[t + 1]) * nu + i * nu
            seg_base = ((lay.row0 + lay.seg_off[0][:lay.L_max + 1]) * lay.nu).reshape(-1, 1)
            blk = np.zeros(n_c, dtype=_INTP)
            local = np.arange(0, n_c * lay.nu, lay.nu, dtype=_INTP)
        else:
            seg_base, blk, local = lay.seg_base, lay.blk_of_rank, lay.local_rank
        a = E.as_kernel_array
        seg_base, blk, local = a(seg_base, np.int64), a(blk, np.int64), a(local, np.int64)
        E.initial(X[:n_c], lay.U, seg_base, blk, local, *self._initial_args)
        E.forward(X, Rw, a(M, np.int64), lay.U, seg_base, blk, local, *self._kernel_args)
        return X, Rw

    def _baseline_weights(self, lay, X, base, beta, scale):
        r"""The baseline's part of ``W``: :math:`\sum_t \mathrm{scale}\,\beta^t b(x_t)` on the
        cell of each visited pair, summed in time order (so independent of the chunking)."""
        M, SA = lay.alive, self.n_pairs
        c = np.empty(lay.T)
        keys = np.empty(lay.T, dtype=_INTP)
        key_base = lay.traj_of_rank * SA
        pos = 0
        for t in range(lay.L_max):
            m = int(M[t])
            xa = X[pos:pos + m]
            np.multiply(base[xa], scale * beta**t, out=c[pos:pos + m])
            np.add(xa, key_base[:m], out=keys[pos:pos + m])
            pos += m
        return self._weights(keys, c, lay.n)

    def _weights_compiled(self, kind, lay, X, Rw, beta, scale, base=None):
        """The accumulators of :meth:`_tail_weights`, :meth:`_total_weights`, :meth:`_q_weights`
        by compiled kernels, with the same operations in the same order."""
        E = _compiled_kernels()
        M, SA, n_c, L_max = lay.alive, self.n_pairs, lay.n, lay.L_max
        traj = E.as_kernel_array(lay.traj_of_rank, np.int64)
        if kind == "q":
            Qhat = np.empty(n_c)
            x_tau = np.empty(n_c, dtype=np.int64)
            E.q_pass(X, Rw, M, beta, E.as_kernel_array(lay.tau_of_rank, np.int64), Qhat, x_tau)
            if base is not None:
                Qhat -= base[x_tau]
            return self._weights(traj * SA + x_tau, Qhat * scale, n_c)
        if kind == "tail":  # Python floats, as the numpy passes compute them
            E.tail_costs(Rw, M, _step_factors(beta, scale, L_max))
        else:
            E.total_costs(Rw, M, _step_factors(beta, 1.0, L_max), scale)
        if SA <= DENSE_W_MAX_PAIRS:
            W = self._buffer("W", n_c * SA, np.float64).reshape(n_c, SA)
            E.scatter_dense(W, X, Rw, M, traj)
            return W.reshape(n_c, self.n_states, self.n_actions)
        E.add_key_base(X, M, traj * SA)  # CSR: numpy's sort + reduceat (_engine_numba doc)
        return _csr_from_keys(X[:lay.T], Rw[:lay.T], n_c, SA)

    def _initial(self, lay, x0, w):
        n_c = x0.shape[0]
        if self.n_uniforms == 1:
            x0[:] = self._init.draw(self._uniforms(lay, 0, n_c, w))
            return
        s = self.tables.rho_cdf.draw(self._uniforms(lay, 0, n_c, w))
        _alias_draw(self._action, s, self._uniforms(lay, 0, n_c, w, 1), x0, w, n_c)

    # --------------------------------------------------------------- accumulators, one per kind
    def _tail_weights(self, lay, X, Rw, beta, scale):
        r"""``kind="tail"``: :math:`c_t = \sum_{t'\ge t}\beta^{t'} r_{t'}` by one backward pass."""
        M, SA = lay.alive, self.n_pairs
        G = np.zeros(int(M[0]))
        key_base = lay.traj_of_rank * SA
        pos = lay.T
        for t in range(lay.L_max - 1, -1, -1):
            m = int(M[t])
            pos -= m
            r = Rw[pos:pos + m]
            f = scale * beta**t  # a Python float: the same for every chunk layout
            if f != 1.0:
                r *= f
            g = G[:m]
            g += r
            np.copyto(r, g)  # c_t, in place of the reward
            xa = X[pos:pos + m]
            xa += key_base[:m]  # flat key trajectory * S*A + pair, in place of the pair
        return self._weights(X[:lay.T], Rw[:lay.T], lay.n)

    def _total_weights(self, lay, X, Rw, beta, scale):
        r"""``kind="total"``: :math:`c_t = R = \sum_{t'}\beta^{t'} r_{t'}` on every step (eq. 6):
        one forward pass for ``R``, one pass writing it on every step of the trajectory."""
        M, SA = lay.alive, self.n_pairs
        G = np.zeros(int(M[0]))
        pos = 0
        for t in range(lay.L_max):
            m = int(M[t])
            r = Rw[pos:pos + m]
            if beta != 1.0:
                r *= beta**t
            G[:m] += r
            pos += m
        if scale != 1.0:
            G *= scale
        key_base = lay.traj_of_rank * SA
        pos = 0
        for t in range(lay.L_max):
            m = int(M[t])
            np.copyto(Rw[pos:pos + m], G[:m])
            xa = X[pos:pos + m]
            xa += key_base[:m]
            pos += m
        return self._weights(X[:lay.T], Rw[:lay.T], lay.n)

    def _q_weights(self, lay, X, Rw, beta, scale, base=None):
        r"""``kind="q"``: weight :math:`\sum_{t\ge\tau}\beta^{t-\tau}r_t` on the pair at :math:`\tau`
        (backward recursion :math:`Q_t = r_t + \beta Q_{t+1}`, read at :math:`t = \tau`)."""
        M, SA = lay.alive, self.n_pairs
        n_c = int(M[0])
        tau_r = lay.tau_of_rank
        by_start = np.argsort(tau_r, kind="stable")
        start_ptr = np.zeros(lay.L_max + 1, dtype=_INTP)
        np.cumsum(np.bincount(tau_r, minlength=lay.L_max), out=start_ptr[1:])
        G = np.zeros(n_c)
        Qhat = np.empty(n_c)
        x_tau = np.empty(n_c, dtype=_INTP)
        pos = lay.T
        for t in range(lay.L_max - 1, -1, -1):
            m = int(M[t])
            pos -= m
            g = G[:m]
            if beta != 1.0:
                g *= beta
            g += Rw[pos:pos + m]
            st = by_start[start_ptr[t]:start_ptr[t + 1]]
            if st.size:
                Qhat[st] = G[st]
                x_tau[st] = X[pos + st]
        keys = lay.traj_of_rank * SA + x_tau
        if base is not None:
            Qhat -= base[x_tau]
        return self._weights(keys, Qhat * scale, n_c)

    def _weights(self, keys, c, n_c):
        """Sum the weights ``c`` on flat keys ``trajectory * S*A + pair``; additions to one cell
        happen in time order, whatever the chunking."""
        SA = self.n_pairs
        if SA <= DENSE_W_MAX_PAIRS:
            W = np.bincount(keys, weights=c, minlength=n_c * SA)
            return W.reshape(n_c, self.n_states, self.n_actions)
        return _csr_from_keys(keys, c, n_c, SA)

    def _paths(self, lay, X, Rw, blocks):
        """The recorded trajectories of each block (before the accumulators overwrite X, Rw)."""
        A = self.n_actions
        rank = np.empty(lay.n, dtype=_INTP)
        rank[lay.traj_of_rank] = np.arange(lay.n)
        off = np.concatenate([[0], np.cumsum(lay.alive[:-1])])
        out, start = [], 0
        for blk in blocks:
            paths = []
            for i in range(blk.n):
                where = off[:blk.L[i]] + rank[start + i]
                x = X[where]
                paths.append(Path(states=x // A, actions=x % A, rewards=Rw[where].copy(),
                                  horizons=tuple(int(h) for h in blk.H[i])))
            out.append(paths)
            start += blk.n
        return out


def _csr_from_keys(keys, c, n_c, SA) -> sp.csr_matrix:
    """CSR weights (n_c, S*A) from flat keys: one sort of ``key * 2^b + entry`` (unique, so the
    fast unstable sort is deterministic and equal keys stay in time order), then ``reduceat``."""
    T = keys.shape[0]
    bits = max(1, int(T - 1).bit_length())
    if (n_c * SA) << bits < 2**62:
        z = keys << bits
        z += np.arange(T, dtype=_INTP)
        z.sort()
        entry = z & ((1 << bits) - 1)
        z >>= bits
        ks = z
    else:  # keys too wide to pack: a stable sort keeps equal keys in time order
        entry = np.argsort(keys, kind="stable")
        ks = keys[entry]
    first = np.empty(T, dtype=bool)
    first[0] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    uk = ks[starts]
    data = np.add.reduceat(c.take(entry), starts)
    rows = uk // SA
    cols = uk - rows * SA
    indptr = np.zeros(n_c + 1, dtype=_INTP)
    np.cumsum(np.bincount(rows, minlength=n_c), out=indptr[1:])
    W = sp.csr_matrix((data, cols, indptr), shape=(n_c, SA))
    W.has_sorted_indices = True
    return W


@dataclass(eq=False)
class _BlockDraw:
    """One block's horizons, ranks (``order``: rank -> trajectory), alive counts, number of draws
    and the row of its first draw in the chunk's uniform buffer."""

    H: np.ndarray
    L: np.ndarray
    tau: np.ndarray
    order: np.ndarray
    alive: np.ndarray
    T: int
    n_draws: int
    row0: int = 0

    @property
    def n(self) -> int:
        return int(self.L.shape[0])


class _ChunkLayout:
    """Blocks stepped together: chunk ranks by decreasing length (ties by block, then block rank),
    so the alive trajectories of every step are a prefix; each rank keeps reading its own block's
    uniforms (``seg_base[seg][block] + local rank``), so paths do not depend on the grouping."""

    def __init__(self, blocks: list, U: np.ndarray, nu: int, transition_rewards: bool):
        self.single = len(blocks) == 1
        self.U, self.nu, self.row0 = U, nu, blocks[0].row0
        if self.single:   # the general code below with one block, without its concatenations
            b = blocks[0]
            self.n, self.L_max, self.T = b.n, b.alive.shape[0] - 1, b.T
            self.alive = np.asarray(b.alive, dtype=_INTP)
            d = b.alive[:-1] if transition_rewards else b.alive[1:]
            off = np.empty(d.shape[0] + 2, dtype=_INTP)
            off[0], off[1] = 0, b.n
            np.cumsum(d, out=off[2:])
            off[2:] += b.n
            self.seg_off = [off]
            self.traj_of_rank = np.asarray(b.order, dtype=_INTP)
            self.tau_of_rank = b.tau[self.traj_of_rank]
            return
        starts = np.cumsum([0] + [b.n for b in blocks])
        self.n = int(starts[-1])
        self.L_max = max(b.alive.shape[0] - 1 for b in blocks)
        alive = np.zeros(self.L_max + 1, dtype=_INTP)
        for b in blocks:
            alive[:b.alive.shape[0]] += b.alive
        self.alive = alive
        self.T = int(alive.sum())
        traj = np.concatenate([s + b.order for s, b in zip(starts, blocks)])  # block-major ranks
        tau = np.concatenate([b.tau for b in blocks])
        # offsets of each block's draw segments (0: initial, t + 1: out of step t) in its stream
        seg_off = []
        for b in blocks:
            d = b.alive[:-1] if transition_rewards else b.alive[1:]
            seg_off.append(np.concatenate([[0], np.cumsum(np.concatenate([[b.n], d]))]))
        self.seg_off = seg_off
        if self.single:
            self.traj_of_rank = traj
        else:
            L_cat = np.concatenate([b.L[b.order] for b in blocks])
            g = np.argsort(-L_cat, kind="stable")  # chunk rank -> block-major position
            blk = np.repeat(np.arange(len(blocks)), [b.n for b in blocks])
            self.blk_of_rank = blk[g]
            self.local_rank = (g - starts[self.blk_of_rank]) * nu
            self.traj_of_rank = traj[g]
            base = np.zeros((self.L_max + 1, len(blocks)), dtype=_INTP)
            for k, (b, so) in enumerate(zip(blocks, seg_off)):
                base[:so.shape[0] - 1, k] = (b.row0 + so[:-1]) * nu
            self.seg_base = base
        self.tau_of_rank = tau[self.traj_of_rank]


_FACTORS: dict = {}


def _step_factors(beta: float, scale: float, L: int) -> np.ndarray:
    """``[scale * beta**t for t in range(L)]`` (Python floats, as the numpy passes compute them)
    as an array, kept per ``(beta, scale)`` and extended on demand (a PG batch at gamma = 0.99
    has L_max near 1000, and the list cost 0.1 ms per batch); callers must not write to it (it
    stays writable: the compiled kernels take one array type)."""
    key = (float(beta), float(scale))
    have = _FACTORS.get(key)
    if have is None or have.shape[0] < L:
        start = 0 if have is None else have.shape[0]
        more = [scale * beta**t for t in range(start, max(L, 2 * start))]
        have = np.concatenate([np.empty(0) if have is None else have, np.array(more, dtype=float)])
        if len(_FACTORS) > 256:
            _FACTORS.clear()
        _FACTORS[key] = have
    return have[:L]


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


def rule_estimate(path: Path, policy, rule: TrajectoryRule, baseline=None) -> np.ndarray:
    r"""The estimate of ``rule`` on one recorded path, literally (the engine's reference).

    ``tail``: :math:`\mathrm{scale}\sum_t \psi_t(\sum_{t'\ge t}\beta^{t'}r_{t'} - \beta^t b_t)`;
    ``total``: :math:`\mathrm{scale}\sum_t \psi_t(\sum_{t'}\beta^{t'}r_{t'} - \beta^t b_t)`;
    ``q``: :math:`\mathrm{scale}\,\psi_\tau(\sum_{t\ge\tau}\beta^{t-\tau}r_t - b_\tau)`,
    :math:`\tau = H_1 - 1`. ``baseline`` is the (S, A) table of
    :meth:`TrajectoryRule.baseline_table` (None: none).
    """
    psi = _psi(path, policy)
    L = path.length
    beta, scale = float(rule.discount), float(rule.scale)
    disc = np.array([beta**t for t in range(L)])
    b = np.zeros(L) if baseline is None else np.asarray(baseline)[path.states, path.actions]
    if rule.kind == "q":
        tau = int(path.horizons[0]) - 1
        q_hat = float(np.sum(disc[:L - tau] * path.rewards[tau:]))
        return scale * (q_hat - b[tau]) * psi[tau]
    dr = disc * path.rewards
    c = np.cumsum(dr[::-1])[::-1] if rule.kind == "tail" else np.full(L, dr.sum())
    return scale * ((c - disc * b) @ psi)
