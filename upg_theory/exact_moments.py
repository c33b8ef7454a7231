r"""Exact first and second moments of the paper's policy-gradient estimators on a finite MDP.

For one trajectory's estimate ``g`` this module returns the exact mean ``E[g]`` (a d-vector), the
exact second moment ``E||g||^2``, the exact expected number of state-action pairs visited and the
exact policy gradient ``G`` (eq. 5), so that bias, variance and the batch second moment of eq. (32)
follow. Everything is obtained by linear solves (geometric horizons) or backward recursions in the
number of steps remaining (fixed horizons); nothing is sampled and nothing is truncated. The
derivation, line by line, is in ``docs/derivations.md``; the notation below follows it.

Notation
--------
State-action pairs ``x = (s, a)`` are indexed ``s*A + a``. ``P`` is the (S*A, S) matrix of
``P(s'|s,a)``, ``Pi`` the (S, S*A) matrix ``Pi[s, (s,a)] = pi(a|s)``, ``K = P Pi`` the pair kernel and
``P_pi = Pi P`` the state kernel. For ``0 <= c < 1`` write ``N_c = (I - c P_pi)^{-1}`` (S x S) and
``M_c = (I - c K)^{-1}`` (S*A x S*A). The push-through identity

.. math:: K M_c = P N_c \Pi, \qquad M_c b = b + c\, P N_c \Pi b, \qquad
          \mu_0^\top M_c = (\rho^\top N_c)\,\Pi

moves every solve to the state level (S x S), where ``mu_0(s, a) = rho(s) pi(a|s)``.
``psi_x = grad log pi(a|s)`` and ``r_x = r(s, a)``.

Geometric horizons (alpha-UGPOMDP eq. 12, Alg. 6; UGPOMDP eq. 11 is alpha = 0)
-------------------------------------------------------------------------------
With ``beta = gamma^alpha``, ``p = gamma^(1-alpha)`` (so ``beta p = gamma``) and
``c = p beta^2 = gamma^(1+alpha)``, the PGT form (23) and the memoryless horizon give, per start
pair, ``R = r + C beta R'`` and ``g = psi R + C beta g'`` with ``C ~ Bern(p)``, hence

.. math::
    m_R = M_\gamma r = Q, \quad E[R^2] = M_c (r^2 + 2\gamma\, r\, K Q),
    \quad E[gR] = M_c(\psi E[R^2] + \gamma\, r\, K m_g), \quad m_g = M_\gamma(\psi Q),

.. math::
    E\|g\|^2 = \mu_0^\top M_c\big(\|\psi\|^2 E[R^2] + 2\gamma\, r\, \psi\cdot(K m_g)
               + 2c\, \psi\cdot(K\, E[gR])\big).

The d-dimensional unknowns ``m_g`` and ``E[gR]`` only enter through the contractions
``psi_x . (K m_g)(x)`` and ``psi_x . (K E[gR])(x)``; they are computed at the state level with two
factorisations (``I - gamma P_pi`` and ``I - c P_pi``), and for tabular softmax policies (whose
scores at different states are orthogonal) through the selected entries ``(P N_c)(x, s(x))`` only.

Q-PGT family (alpha-QPGT eq. 13, Alg. 7; Q-PGT eq. 9 / Alg. 4 is alpha = 0; RPG is alpha = 1/2)
-------------------------------------------------------------------------------------------------
The pair at time ``H_1 - 1`` has law ``d_rho(s) pi(a|s)``; ``Q-hat`` from it has mean ``Q`` and second
moment ``E[R^2]`` above, so ``E[g] = G`` (eq. 5) and
``E||g||^2 = sum_x d_rho(s) pi(a|s) ||psi_x||^2 E[R^2](x) / (1 - gamma)^2``.

Fixed horizons (GPOMDP eq. 7 = PGT eq. 8, REINFORCE eq. 6)
-----------------------------------------------------------
Backward recursions in the number of steps remaining ``n = 0, ..., H`` (no solves); REINFORCE needs
the joint moments ``E[R^a]``, ``E[R^a Psi]``, ``E[R^a ||Psi||^2]`` (a = 0, 1, 2) of the discounted
return ``R`` and the score sum ``Psi``. Their bias ``E[g] - G`` is returned (``Moments.bias``). For
tabular policies the d-dimensional recursions are unrolled over lags, so that only S x S matrix
products ``P_pi^k`` and ``T_L`` are propagated (``docs/derivations.md``, Section 4).

Rewards on transitions ``R(s, a, s')``: the means use ``r(s, a) = E[R | s, a]``; the second moments
use the joint law of (next state, reward) -- ``E[R^2 | x]`` for ``r^2`` and
``K_R f = (P o R) Pi f`` for ``r K f`` (``docs/derivations.md``, Section 9); rewards on pairs take
the pair-reward expressions unchanged.

Large sparse MDPs: ``I - c P_pi`` is factored densely up to :data:`DENSE_FACTOR_MAX_STATES` states
when many right-hand sides follow, by SuperLU when the fill-in is affordable, otherwise solved by
Krylov iterations to a true relative residual of ``tabular_mdps.linalg.KRYLOV_RTOL`` (1e-12) per
right-hand side. Log-linear policies need ``d`` right-hand sides (S*A = 10^5 with d = 4 takes about
a second); the Q-PGT family needs a few at any size. The selected entries of tabular policies
come, on a sparse MDP whose breadth-first levels are narrow (chains, grids, corridors), from
block-tridiagonal selected inversion of one 2S x 2S matrix (``docs/derivations.md``, Section 11;
:mod:`tabular_mdps.selected_inverse`), within :data:`SELECTED_INVERSE_MAX_FLOPS` and
:data:`SELECTED_INVERSE_MAX_BYTES`; otherwise from S unit-column solves in chunks, refused beyond
:data:`COLUMN_PATH_MAX_FLOPS` of SuperLU triangular solves. Measured on one
core (``benchmarks/bench_moments.py --tabular-grid 160``): a 160 x 160 slippery gridworld,
S*A = 102,400, gamma = 0.9, takes 1.0-1.8 s for UGPOMDP and 2-3.5 s for alpha-UGPOMDP (traced
peak 113 / 139 MiB; one S x S array would be 4.9 GiB), 0.3-0.6 s for Q-PGT / RPG, against ~3.7 min
for the column path (one chunk of 163 columns timed at full size in the same run, times
S / 163); 200 x 200 (S*A = 160,000) takes 3.4 s and 250 MiB, 300 x 300 (S*A = 360,000) 13 s and
700 MiB (the largest square grid within the limits); a chain of 50,000 states 2 s. A kernel that only Krylov iterations can
solve is refused for tabular UGPOMDP-type moments above :data:`DENSE_FACTOR_MAX_STATES` states (S
Krylov solves per resolvent), with a one-line ValueError. Fixed horizons on sparse MDPs propagate
``P_pi^k`` as sparse matrices (exact) while they hold at most
:data:`FIXED_HORIZON_POWER_MAX_NNZ` entries -- GPOMDP / REINFORCE at H = 10 on that gridworld take
about 2 s; the powers fill in at H ~ 28 there -- then dense columns up to
:data:`DENSE_FACTOR_MAX_STATES` states, and a larger MDP is refused with a one-line ValueError.

Cost (dense, tabular): geometric horizons O(S^3) (milliseconds at S*A = 1000); fixed horizons
O(H S^3 + H log H S A) time and O(H S A) memory (lag sums as FFT convolutions, Section 10), and
GPOMDP beyond :func:`rounding_horizon` at the cost of that horizon. See
``benchmarks/bench_moments.py``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from tabular_mdps import FiniteMDP, LogLinearPolicy, SoftmaxPolicy, policy_gradient, resolvent
from tabular_mdps.evaluation import check_compatible, state_kernel
from tabular_mdps.selected_inverse import (MIN_BLOCK, level_blocks, triangular_block_cost,
                                           triangular_inverse_entries)

from . import sampling as smp
from .enumeration import enumerate_moments as _enumerate
from .rule_recursions import rule_mean_and_second_moment

__all__ = [
    "Moments",
    "GeometricHorizon",
    "geometric_horizon",
    "alpha_ugpomdp_moments",
    "alpha_qpgt_moments",
    "gpomdp_moments",
    "reinforce_moments",
    "ugpomdp_moments",
    "qpgt_moments",
    "rpg_moments",
    "pgt_moments",
    "gpomdp_moments_by_horizon",
    "reinforce_joint_moments",
    "return_second_moment",
    "rounding_horizon",
    "rule_moments",
    "enumerate_moments",
]

#: Entries of one dense work array (state rows x parameter columns) before the parameter
#: columns are processed in chunks (2**22 float64 = 32 MiB).
CHUNK_ENTRIES = 2 ** 22

#: Up to this many states ``I - c P_pi`` is factored densely even for a sparse MDP: the exact
#: moments need many columns of its inverse, which is dense, and dense LU solves with many
#: right-hand sides are far faster than sparse triangular solves.
DENSE_FACTOR_MAX_STATES = 4096

#: Largest estimated work (flops) and memory (bytes) of the block-tridiagonal selected inversion
#: that gives the tabular selected entries on a sparse MDP (:func:`_selected_plan`); 2e11 flops
#: are ~40 s of single-threaded dense LAPACK/BLAS (a 160 x 160 gridworld needs 1.1e10).
SELECTED_INVERSE_MAX_FLOPS = 2e11
SELECTED_INVERSE_MAX_BYTES = 2 ** 30
#: Smallest block of consecutive breadth-first levels (``tabular_mdps.selected_inverse.MIN_BLOCK``).
SELECTED_MIN_BLOCK = MIN_BLOCK
#: Largest work of the column path on a sparse factorisation (S unit-column SuperLU solves per
#: resolvent, ~1 GFlop/s): 1e11 flops is about two minutes on one core.
COLUMN_PATH_MAX_FLOPS = 1e11


# ----------------------------------------------------------------------------------- result type
@dataclass(frozen=True)
class Moments:
    """Exact moments of one trajectory's gradient estimate ``g``.

    Attributes
    ----------
    mean : ndarray, shape (d,)
        ``E[g]``.
    second_moment : float
        ``E||g||^2`` of one trajectory's estimate.
    expected_length : float
        Expected number of state-action pairs visited (actions taken, rewards observed).
    gradient : ndarray, shape (d,), optional
        The exact policy gradient ``G = grad J`` (eq. 5), for :attr:`bias`.
    """

    mean: np.ndarray
    second_moment: float
    expected_length: float
    gradient: np.ndarray | None = None

    @property
    def variance(self) -> float:
        """``E||g - E g||^2 = E||g||^2 - ||E g||^2`` (rounding below 0 is clipped to 0)."""
        return max(float(self.second_moment - self.mean @ self.mean), 0.0)

    @property
    def bias(self) -> np.ndarray:
        """``E[g] - G``; zero (to rounding) for the unbiased estimators (Lemmas 1-2)."""
        if self.gradient is None:
            raise ValueError("gradient is None: these moments carry no exact gradient to compare with")
        return self.mean - self.gradient

    def batch_second_moment(self, m) -> float:
        """Second moment of the average of ``m`` independent trajectories, eq. (32).

        .. math:: E\\|\\tfrac1m \\textstyle\\sum_i g_i\\|^2 = \\|E g\\|^2 + \\mathrm{Var}(g)/m,

        which equals ``(1 - 1/m) ||G||^2 + E||g||^2 / m`` when ``E g = G``.
        """
        if isinstance(m, bool) or not isinstance(m, numbers.Integral) or m < 1:
            raise ValueError(f"m is {m!r}, expected an integer batch size >= 1")
        mean_sq = float(self.mean @ self.mean)
        return mean_sq + (float(self.second_moment) - mean_sq) / int(m)


# -------------------------------------------------------------------------- horizon parameters
@dataclass(frozen=True)
class GeometricHorizon:
    """Constants of the alpha-UPG horizon law (Section 3.2), computed without cancellation.

    Attributes
    ----------
    beta : float
        Reward discount ``gamma^alpha``.
    p : float
        Continuation probability ``gamma^(1-alpha)``; ``H - 1 ~ Geom(1 - p)``.
    one_minus_p : float
        ``1 - p`` as ``-expm1((1 - alpha) log gamma)``.
    c : float
        ``p beta^2 = gamma^(1+alpha)``, the scale of the second-moment resolvent.
    """

    beta: float
    p: float
    one_minus_p: float
    c: float

    @property
    def expected_horizon(self) -> float:
        """``E[H] = 1 / (1 - p)`` (Lemma 2)."""
        return 1.0 / self.one_minus_p


def check_alpha(alpha) -> float:
    """``float(alpha)`` if ``0 <= alpha < 1`` (the range of alpha-UPG), else a ValueError naming alpha."""
    if isinstance(alpha, bool):
        raise ValueError(f"alpha is {alpha!r}, expected a number with 0 <= alpha < 1")
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise ValueError(f"alpha is {alpha!r}, expected a number with 0 <= alpha < 1") from None
    if not (0.0 <= a < 1.0):
        raise ValueError(f"alpha is {a!r}, expected 0 <= alpha < 1")
    return a


def geometric_horizon(gamma: float, alpha: float = 0.0) -> GeometricHorizon:
    """Horizon constants of alpha-UGPOMDP / alpha-QPGT (eqs. 12, 13; Algorithms 6, 7).

    Parameters
    ----------
    gamma : float
        Discount factor in [0, 1).
    alpha : float
        In [0, 1); ``alpha = 0`` gives ``beta = 1``, ``p = c = gamma`` exactly.

    Returns
    -------
    GeometricHorizon
    """
    a = check_alpha(alpha)
    g = float(gamma)
    if not (0.0 <= g < 1.0):
        raise ValueError(f"gamma is {gamma!r}, expected 0 <= gamma < 1")
    if g == 0.0:
        # 0^0 = 1: with alpha = 0 the single reward is undiscounted; p = 0 since 1 - alpha > 0
        return GeometricHorizon(beta=1.0 if a == 0.0 else 0.0, p=0.0, one_minus_p=1.0, c=0.0)
    if a == 0.0:
        # exactly the constants of UGPOMDP (11) and Q-PGT (9): beta = 1, p = c = gamma
        return GeometricHorizon(beta=1.0, p=g, one_minus_p=1.0 - g, c=g)
    beta = math.pow(g, a)
    p = math.pow(g, 1.0 - a)
    one_minus_p = -math.expm1((1.0 - a) * math.log(g))
    return GeometricHorizon(beta=beta, p=p, one_minus_p=one_minus_p, c=g * beta)


#: Largest working memory of the exact fixed-horizon recursions, O(H S A) (about 25 arrays of
#: (H + 1) S A doubles); a longer horizon is refused with a clear message instead of swapping.
FIXED_HORIZON_MAX_BYTES = 4 * 2 ** 30
#: Bytes per (step, pair) of the fixed-horizon recursions (measured peak ~25 doubles; margin).
_FIXED_HORIZON_BYTES_PER_ENTRY = 30 * 8
#: Relative size (of the natural scales r_max G / (1-gamma)^2 and r_max^2 G^2 / (1-gamma)^3) below
#: which the GPOMDP terms beyond a horizon are neglected (:func:`rounding_horizon`).
ROUNDING_TAIL = 2.0 ** -60


def rounding_horizon(delta: float) -> int:
    r"""Horizon beyond which GPOMDP's moments move by less than rounding (``delta < 1``).

    With ``Delta = g_H - g_n = sum_{t=n}^{H-1} delta^t r_t v_t`` (any ``H > n``), Cauchy-Schwarz,
    ``|r_t| <= r_max`` and the martingale bound ``E||v_t||^2 <= (t+1) G^2`` give
    ``||E g_H - E g_n|| <= r_max G sqrt(T_0 T_1)`` and
    ``|E||g_H||^2 - E||g_n||^2| <= 2 r_max^2 G^2 sqrt(T_0 T_1) / (1-delta)^(3/2)``, with
    ``T_0 = sum_{t>=n} delta^t`` and ``T_1 = sum_{t>=n} delta^t (t+1)``. Returns the smallest
    ``n`` (found by doubling and bisection) at which both are below :data:`ROUNDING_TAIL` times
    the natural scales ``r_max G / (1-delta)^2`` and ``r_max^2 G^2 / (1-delta)^3``.
    """
    d = float(delta)
    if not (0.0 <= d < 1.0):
        raise ValueError(f"delta is {delta!r}, expected 0 <= delta < 1")
    if d == 0.0:
        return 1
    q = 1.0 - d
    lc = math.log(max(q * q, 2.0 * q ** 1.5))

    def small(n: int) -> bool:
        # log of max(...) * delta^n * sqrt((n+1)/q^2 + d/q^3) = log(max(...) sqrt(T_0 T_1))
        return lc + n * math.log(d) + 0.5 * math.log((n + 1) / q ** 2 + d / q ** 3) <= \
            math.log(ROUNDING_TAIL)

    hi = 1
    while not small(hi):
        hi *= 2
    lo = hi // 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if small(mid) else (mid, hi)
    return hi


def _check_memory(H: int, S: int, A: int) -> None:
    need = (H + 1) * S * A * _FIXED_HORIZON_BYTES_PER_ENTRY
    if need > FIXED_HORIZON_MAX_BYTES:
        raise ValueError(f"horizon {H} needs about {need / 2 ** 30:.3g} GiB for exact fixed-horizon "
                         f"moments at S*A = {S * A} (O(H S A) memory); at most "
                         f"{FIXED_HORIZON_MAX_BYTES / 2 ** 30:.3g} GiB is allowed")


def _check_horizon(horizon, gamma: float) -> int:
    if horizon is None:
        return max(1, int(round(1.0 / (1.0 - gamma))))
    if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral) or horizon < 1:
        raise ValueError(f"horizon is {horizon!r}, expected an integer >= 1")
    return int(horizon)


# --------------------------------------------------------------------------- state-level model
class _Model:
    """The MDP and policy at the state level: ``P`` (S*A, S), ``P_pi`` and weighted kernels."""

    def __init__(self, mdp: FiniteMDP, policy: LogLinearPolicy):
        check_compatible(mdp, policy)
        if np.iscomplexobj(policy.probs):
            raise ValueError("policy has complex parameters; exact moments need real parameters")
        self.S, self.A = mdp.n_states, mdp.n_actions
        self.gamma = mdp.gamma
        self.pi = np.asarray(policy.probs, dtype=np.float64)
        self.r = np.asarray(mdp.r, dtype=np.float64)
        self.rho = np.asarray(mdp.rho, dtype=np.float64)
        self.sparse = mdp.is_sparse
        self.P = mdp.P_matrix.tocsr() if self.sparse else np.asarray(mdp.P_matrix)
        self.P3 = None if self.sparse else self.P.reshape(self.S, self.A, self.S)
        self.P_pi = state_kernel(mdp, self.pi)
        self.mu0 = self.rho[:, None] * self.pi
        self._init_rewards(mdp)

    def _init_rewards(self, mdp: FiniteMDP) -> None:
        """Reward law of one transition (``docs/derivations.md``, Section 9).

        ``r_sq = E[R^2 | x]``. ``P_cross`` is the (S*A, S) matrix the cross terms are applied with:
        ``P`` itself for rewards on pairs (the reward ``r_x`` then multiplies afterwards, see
        :meth:`cross`), ``P o R = P(s'|x) R(x, s')`` for rewards on transitions;
        ``P_cross2 = P o R^2`` (REINFORCE only).
        """
        self.transition = mdp.has_transition_rewards
        if not self.transition:
            self.r_sq = self.r ** 2
            self.P_cross, self.P_cross2 = self.P, None
            self.P3_cross = self.P3
            return
        self.r_sq = np.asarray(mdp.r2, dtype=np.float64)
        R = mdp.R
        if self.sparse:
            # R has exactly P's CSR pattern, R.data aligned with P_matrix.data
            P0 = mdp.P_matrix
            R = sp.csr_matrix((np.asarray(R.data), P0.indices, P0.indptr), shape=P0.shape)
            P1 = sp.csr_matrix((np.asarray(P0.data), P0.indices, P0.indptr), shape=P0.shape)
            self.P_cross = P1.multiply(R).tocsr()
            self.P_cross2 = self.P_cross.multiply(R).tocsr()
            self.P3_cross = None
        else:
            R2d = np.asarray(R, dtype=np.float64).reshape(self.S * self.A, self.S)
            self.P_cross = self.P * R2d
            self.P_cross2 = self.P_cross * R2d
            self.P3_cross = self.P_cross.reshape(self.S, self.A, self.S)

    def cross(self, coef: float, y: np.ndarray) -> np.ndarray:
        """``coef`` times the reward-weighted term whose kernel part is ``y`` (S, A).

        Rewards on pairs: ``coef * r * y`` with ``y = K f`` (the pair-reward expressions, bit for
        bit). Rewards on transitions: ``coef * y`` with ``y = K_R f`` already weighted by
        ``R(x, s')`` through :attr:`P_cross`.
        """
        if self.transition:
            return coef * y
        return coef * self.r * y

    def cross_kernel2(self):
        """``Pi (P o R^2)``: ``[s, s'] = sum_a pi(a|s) P(s'|s,a) R(s,a,s')^2`` (``Pi diag(r^2) P``)."""
        if not self.transition:
            return self.weighted_kernel(self.r * self.r)
        if self.sparse:
            rows = np.repeat(np.arange(self.S), self.A)
            Pi = sp.csr_matrix((self.pi.ravel(), (rows, np.arange(self.S * self.A))),
                               shape=(self.S, self.S * self.A))
            return (Pi @ self.P_cross2).tocsr()
        return np.einsum("sa,sat->st", self.pi,
                         self.P_cross2.reshape(self.S, self.A, self.S))

    def cross_kernel(self):
        """``P_r = Pi P_cross``-weighted state kernel: ``[s, s'] = sum_a pi(a|s) P(s'|s,a) R(s,a,s')``.

        For rewards on pairs this is :meth:`weighted_kernel` of ``r`` (the same numbers).
        """
        if not self.transition:
            return self.weighted_kernel(self.r)
        if self.sparse:
            rows = np.repeat(np.arange(self.S), self.A)
            Pi = sp.csr_matrix((self.pi.ravel(), (rows, np.arange(self.S * self.A))),
                               shape=(self.S, self.S * self.A))
            return (Pi @ self.P_cross).tocsr()
        return np.einsum("sa,sat->st", self.pi, self.P3_cross)

    def state_mean(self, f: np.ndarray) -> np.ndarray:
        """``(Pi f)(s) = sum_a pi(a|s) f(s, a)`` for f (S, A) -> (S,)."""
        return np.einsum("sa,sa->s", self.pi, f)

    def weighted_kernel(self, w: np.ndarray):
        """``Pi diag(w) P``: ``[s, s'] = sum_a pi(a|s) w(s, a) P(s'|s, a)`` (S, S), dense or CSR."""
        pw = self.pi * w
        if self.sparse:
            rows = np.repeat(np.arange(self.S), self.A)
            Pi_w = sp.csr_matrix((pw.ravel(), (rows, np.arange(self.S * self.A))),
                                 shape=(self.S, self.S * self.A))
            return (Pi_w @ self.P).tocsr()
        return np.einsum("sa,sat->st", pw, self.P3)

    def own_block_gather(self, j0: int, j1: int, X: np.ndarray, cross: bool = False) -> np.ndarray:
        """``out[j, a, q] = sum_t P(t | s, a) X[t, j, q]`` with ``s = j0 + j``, for s in [j0, j1).

        ``X`` has shape (S, j1 - j0, q): column block ``j`` belongs to state ``j0 + j``. This is the
        "own state" part of ``P X`` that the tabular contractions need (cost ``nnz(P rows) * q``).
        With ``cross=True`` the matrix is :attr:`P_cross` instead of ``P``.
        """
        m, q = j1 - j0, X.shape[2]
        if not self.sparse:
            # batched (A, S) @ (S, q) products, one per state of the chunk
            P3 = self.P3_cross if cross else self.P3
            return np.matmul(P3[j0:j1], X.transpose(1, 0, 2))
        sub = (self.P_cross if cross else self.P)[j0 * self.A:j1 * self.A]
        counts = np.diff(sub.indptr)
        rows = np.repeat(np.arange(m * self.A), counts)
        vals = sub.data[:, None] * X[sub.indices, rows // self.A, :]
        out = np.empty((m * self.A, q))
        for k in range(q):
            out[:, k] = np.bincount(rows, weights=vals[:, k], minlength=m * self.A)
        return out.reshape(m, self.A, q)


# ------------------------------------------------------------------------------ score algebra
class _TabularScores:
    """Score algebra of a tabular softmax policy, ``psi_{s,a} = e_{s,a} - pi(.|s)`` in block s.

    Scores at different states are orthogonal, so every contraction only needs the own-state
    block: the algorithms work with columns of S x S matrices, chunked by states ``[j0, j1)``.
    """

    def __init__(self, model: _Model, policy: SoftmaxPolicy):
        self.model = model
        self.policy = policy
        S = model.S
        pi = model.pi
        # ||e_a - pi||^2 = 1 - 2 pi_a + ||pi||^2
        self.sq_norms = 1.0 - 2.0 * pi + np.sum(pi * pi, axis=1, keepdims=True)
        m = max(1, min(S, CHUNK_ENTRIES // max(1, S)))
        self.chunks = [(j, min(S, j + m)) for j in range(0, S, m)]

    def blocks(self, f: np.ndarray) -> np.ndarray:
        """``score_sum(pi * f)`` as (..., S, A): row s is ``sum_a pi(a|s) f(s,a) psi_{s,a}``.

        ``f`` may carry leading (stacked) axes, (..., S, A).
        """
        f = np.asarray(f)
        return np.asarray(self.policy.score_sum(self.model.pi * f)).reshape(f.shape)

    def dot(self, v: np.ndarray) -> np.ndarray:
        """``psi_{s,a} . v`` for a parameter vector v given as (..., S, A) -> (..., S, A)."""
        return v - np.sum(self.model.pi * v, axis=-1, keepdims=True)


class _DenseScores:
    """Score algebra of a log-linear policy from its explicit scores (S, A, d).

    Parameter columns are chunked in slices of at most ``CHUNK_ENTRIES / S`` columns.
    """

    def __init__(self, model: _Model, policy: LogLinearPolicy):
        self.model = model
        self.psi3 = np.asarray(policy.scores, dtype=np.float64)
        self.d = self.psi3.shape[2]
        self.psi = self.psi3.reshape(model.S * model.A, self.d)
        self.sq_norms = np.einsum("sad,sad->sa", self.psi3, self.psi3)
        m = max(1, min(self.d, CHUNK_ENTRIES // max(1, model.S)))
        self.chunks = [(j, min(self.d, j + m)) for j in range(0, self.d, m)]

    def init(self, f: np.ndarray, chunk) -> np.ndarray:
        """``(Pi (psi f))(s) = sum_a pi(a|s) f(s,a) psi_{s,a}`` on the chunk's columns, (S, m)."""
        j0, j1 = chunk
        return np.einsum("sa,sad->sd", self.model.pi * f, self.psi3[:, :, j0:j1])

    def contract(self, X: np.ndarray, chunk, cross: bool = False) -> np.ndarray:
        """``psi_x . (P X)(x)`` over the chunk's columns, (S, A) (``P_cross`` if ``cross``)."""
        j0, j1 = chunk
        PX = np.asarray((self.model.P_cross if cross else self.model.P) @ X)
        return np.einsum("xd,xd->x", PX, self.psi[:, j0:j1]).reshape(self.model.S, self.model.A)

    def mean_vector(self, X: np.ndarray, chunk) -> np.ndarray:
        return self.model.rho @ X


def _scores(model: _Model, policy: LogLinearPolicy):
    if isinstance(policy, SoftmaxPolicy):
        return _TabularScores(model, policy)
    return _DenseScores(model, policy)


# ------------------------------------------------------------------------- geometric horizons
def _return_moments(model: _Model, hz: GeometricHorizon, res_g, res_c):
    """``V``, ``Q = M_gamma r``, ``E[R^2] = M_c (r^2 + 2 gamma r K Q)`` and ``w_c = mu_0^T M_c``.

    With rewards on transitions ``r^2`` is ``E[R^2 | x]`` and ``r K Q`` is ``K_R Q = (P o R) V``
    (``docs/derivations.md``, Section 9).
    """
    g, c = model.gamma, hz.c
    V = res_g.solve(model.state_mean(model.r))
    KQ = np.asarray(model.P @ V).reshape(model.S, model.A)          # K Q = P V
    Q = model.r + g * KQ
    KRQ = KQ if not model.transition else np.asarray(model.P_cross @ V).reshape(model.S, model.A)
    f = model.r_sq + model.cross(2.0 * g, KRQ)
    ER2 = f + c * np.asarray(model.P @ res_c.solve(model.state_mean(f))).reshape(model.S, model.A)
    w_c = res_c.solve(model.rho, transpose=True)[:, None] * model.pi
    return V, Q, ER2, w_c


def _contractions_tabular(model: _Model, sc: _TabularScores, hz: GeometricHorizon, res_g, res_c,
                          same: bool, Q, ER2):
    """``psi . (K m_g)`` and ``psi . (K E[gR])`` for a tabular policy via selected entries.

    On a sparse MDP with a narrow level structure (:func:`_selected_plan`) the selected entries
    come from block-tridiagonal selected inversion (:func:`_selected_entries`); otherwise from
    the columns below, which need S solves per resolvent -- refused for a Krylov resolvent
    (only above :data:`DENSE_FACTOR_MAX_STATES` states) and beyond :data:`COLUMN_PATH_MAX_FLOPS`
    (:func:`_check_columns_feasible`).
    """
    plan = _selected_plan(model)
    if plan is not None:
        eta_x, eta_c, zeta = _selected_entries(model, hz, plan)
    else:
        _check_columns_feasible(model, res_g, res_c)
        eta_x, eta_c, zeta = _selected_columns(model, sc, res_g, res_c, same)
    k1 = sc.dot(sc.blocks(Q))
    k2 = sc.dot(sc.blocks(ER2))
    return eta_x * k1, eta_c * k2 + model.gamma * zeta * k1


def _selected_columns(model: _Model, sc: _TabularScores, res_g, res_c, same: bool):
    """Own-state entries ``(P_cross N_gamma, P N_c, P N_c P_r N_gamma)(x, s(x))`` by column solves.

    For rewards on transitions the first is ``psi . (K_R m_g)``, from the own-state entries of
    ``(P o R) N_gamma`` (eq. 9.4 of the derivations).

    With ``b1 = score_sum(pi Q)``, ``b2 = score_sum(pi E[R^2])`` and ``P_r = Pi diag(r) P``:
    ``psi_x.(K m_g)(x) = (P N_gamma)(x, s) psi_x.b1`` and
    ``psi_x.(K E[gR])(x) = (P N_c)(x, s) psi_x.b2 + gamma (P N_c P_r N_gamma)(x, s) psi_x.b1``,
    ``s = s(x)``. The columns of ``N_gamma``, ``N_c`` are obtained by solves with unit right-hand
    sides, in chunks of states.
    """
    S, A = model.S, model.A
    P_r = model.cross_kernel()
    eta_g, eta_c, zeta = (np.empty((S, A)) for _ in range(3))
    eta_x = np.empty((S, A)) if model.transition else eta_g
    for j0, j1 in sc.chunks:
        m = j1 - j0
        E = np.zeros((S, m))
        E[np.arange(j0, j1), np.arange(m)] = 1.0
        Ng = res_g.solve(E)
        Nc = Ng if same else res_c.solve(E)
        W = res_c.solve(np.asarray(P_r @ Ng))
        stacked = np.stack([Ng, Nc, W], axis=2)                        # (S, m, 3)
        sel = model.own_block_gather(j0, j1, stacked)                  # (m, A, 3)
        eta_g[j0:j1], eta_c[j0:j1], zeta[j0:j1] = sel[..., 0], sel[..., 1], sel[..., 2]
        if model.transition:                                           # (P o R) N_gamma, own state
            eta_x[j0:j1] = model.own_block_gather(j0, j1, Ng[:, :, None], cross=True)[..., 0]
    return eta_x, eta_c, zeta


def _check_columns_feasible(model: _Model, res_g, res_c) -> None:
    """Refuse the column path when it needs S Krylov solves per resolvent (possible only above
    :data:`DENSE_FACTOR_MAX_STATES` states) or more than :data:`COLUMN_PATH_MAX_FLOPS` of
    triangular solves (``2 S nnz(LU)`` per resolvent, 2 or 3 of them)."""
    if res_g.method == "krylov" or res_c.method == "krylov":
        raise ValueError(
            f"exact moments of a tabular policy on this sparse MDP (S = {model.S}) need S "
            f"Krylov solves per resolvent: its factorisation fill is unaffordable and its "
            f"breadth-first levels are too wide for selected inversion; refused above "
            f"{DENSE_FACTOR_MAX_STATES} states (use a LogLinearPolicy with few features, or "
            f"Monte Carlo)")
    n_g, n_c = res_g.factor_nnz, res_c.factor_nnz        # N_gamma, N_c (not if c = gamma), W
    work = 2.0 * model.S * (n_g + n_c + (n_c if res_c is not res_g else 0))
    if res_g.sparse and work > COLUMN_PATH_MAX_FLOPS:
        raise ValueError(
            f"exact moments of a tabular policy on this sparse MDP (S = {model.S}) need S "
            f"column solves per resolvent, about {work:.3g} flops with its LU fill "
            f"(nnz {res_g.factor_nnz}), and its breadth-first levels are too wide for selected "
            f"inversion; refused above {COLUMN_PATH_MAX_FLOPS:.3g} flops (use a LogLinearPolicy "
            f"with few features, or Monte Carlo)")


def _level_graph(model: _Model) -> sp.csr_matrix:
    """Pattern of ``sum_a P(.|s, a)`` (S x S): contains those of ``P_pi`` and ``P_r`` for any pi."""
    ones = sp.csr_matrix((np.ones(model.S * model.A),
                          (np.repeat(np.arange(model.S), model.A), np.arange(model.S * model.A))),
                         shape=(model.S, model.S * model.A))
    G = (ones @ sp.csr_matrix(model.P)).tocsr()
    G.data[:] = 1.0
    return G


def _selected_plan(model: _Model):
    """Level blocks for selected inversion, or None when the column path is used instead.

    Used for sparse MDPs when the estimated work of block-tridiagonal selected inversion of the
    2S x 2S matrix of :func:`_selected_entries` is at most :data:`SELECTED_INVERSE_MAX_FLOPS`,
    its memory at most :data:`SELECTED_INVERSE_MAX_BYTES`, and (up to
    :data:`DENSE_FACTOR_MAX_STATES` states) the work is below that of the dense column path.
    """
    if not model.sparse:
        return None
    if not hasattr(model, "_plan"):                   # computed once per model
        model._plan = _plan_blocks(model)
    return model._plan


def _plan_blocks(model: _Model):
    perm, bounds = level_blocks(_level_graph(model), SELECTED_MIN_BLOCK)
    flops, nbytes = triangular_block_cost(bounds)
    dense_flops = 8.0 * float(model.S) ** 3          # dense LU and S-column solves, 2-3 resolvents
    if (flops > SELECTED_INVERSE_MAX_FLOPS or nbytes > SELECTED_INVERSE_MAX_BYTES
            or (model.S <= DENSE_FACTOR_MAX_STATES and flops > dense_flops)):
        return None
    return perm, bounds


def _selected_entries(model: _Model, hz: GeometricHorizon, plan):
    r"""Own-state entries ``(P_cross N_gamma, P N_c, P N_c P_r N_gamma)(x, s(x))`` by selected inversion.

    With ``B = [[I - c P_pi, -P_r], [0, I - gamma P_pi]]`` (2S x 2S),

    .. math:: B^{-1} = \begin{pmatrix} N_c & N_c P_r N_\gamma \\ 0 & N_\gamma \end{pmatrix},

    so all three are entries of ``B^{-1}`` at ``(t, s)`` with ``P(t | x) > 0``, ``s = s(x)``: next
    to the block diagonal when the states are ordered by breadth-first levels
    (:func:`tabular_mdps.selected_inverse.level_blocks`), obtained by
    :func:`tabular_mdps.selected_inverse.triangular_inverse_entries` (one elimination for both
    resolvents; the two diagonal parts are one when ``c = gamma``). Time ~ 33 sum_i b_i^3,
    memory O(sum_i b_i^2) for levels of b_i states.
    """
    S, A = model.S, model.A
    perm, bounds = plan
    I = sp.identity(S, format="csr")
    M_c = (I - hz.c * model.P_pi).tocsr()
    M_g = M_c if hz.c == model.gamma else (I - model.gamma * model.P_pi).tocsr()
    P = sp.csr_matrix(model.P)
    x = np.repeat(np.arange(S * A), np.diff(P.indptr))
    s, t = x // A, P.indices
    requests = [("D", t, s), ("A", t, s), ("W", t, s)]      # N_gamma, N_c, N_c P_r N_gamma
    if model.transition:
        Px = sp.csr_matrix(model.P_cross)
        xx = np.repeat(np.arange(S * A), np.diff(Px.indptr))
        requests.append(("D", Px.indices, xx // A))
    vals = triangular_inverse_entries(M_c, -sp.csr_matrix(model.cross_kernel()), M_g, requests,
                                      perm, bounds)
    out = [np.bincount(x, weights=P.data * v, minlength=S * A).reshape(S, A) for v in vals[:3]]
    eta_x = out[0]
    if model.transition:
        eta_x = np.bincount(xx, weights=Px.data * vals[3], minlength=S * A).reshape(S, A)
    return eta_x, out[1], out[2]


def _contractions_dense(model: _Model, sc: _DenseScores, hz: GeometricHorizon, res_g, res_c,
                        same: bool, Q, ER2):
    """``psi . (K m_g)`` and ``psi . (K E[gR])`` for a log-linear policy (d right-hand sides).

    ``K m_g = P X_1`` with ``X_1 = N_gamma Pi(psi Q)`` and ``K E[gR] = P X_2`` with
    ``X_2 = N_c (Pi(psi E[R^2]) + gamma P_r X_1)``; parameter columns in chunks. For rewards on
    transitions the first contraction is along ``P o R`` (``K_R m_g = (P o R) X_1``).
    """
    P_r = model.cross_kernel()
    kg = np.zeros((model.S, model.A))
    ky = np.zeros((model.S, model.A))
    for chunk in sc.chunks:
        X1 = res_g.solve(sc.init(Q, chunk))
        X2 = res_c.solve(sc.init(ER2, chunk) + model.gamma * np.asarray(P_r @ X1))
        kg += sc.contract(X1, chunk, cross=model.transition)
        ky += sc.contract(X2, chunk)
    return kg, ky


def _factor(model: _Model, c: float, densify: bool = True):
    """Factor ``I - c P_pi``: dense LU up to DENSE_FACTOR_MAX_STATES states when ``densify``
    (many right-hand sides follow), else :func:`tabular_mdps.resolvent` (SuperLU or Krylov)."""
    P_pi = model.P_pi
    if densify and sp.issparse(P_pi) and model.S <= DENSE_FACTOR_MAX_STATES:
        P_pi = P_pi.toarray()
    return resolvent(P_pi, c)


def _geometric_setup(mdp: FiniteMDP, policy: LogLinearPolicy, alpha):
    """Horizon constants, model and the factorisations of ``I - gamma P_pi`` and ``I - c P_pi``.

    A sparse kernel with narrow breadth-first levels (:func:`_selected_plan`) stays sparse: its
    LU has little fill, and tabular policies take their selected entries without column solves.
    """
    hz = geometric_horizon(mdp.gamma, alpha)
    model = _Model(mdp, policy)
    densify = _selected_plan(model) is None
    res_g = _factor(model, model.gamma, densify=densify)
    same = hz.c == model.gamma                      # alpha = 0 (or gamma = 0): one factorisation
    res_c = res_g if same else _factor(model, hz.c, densify=densify)
    return hz, model, res_g, res_c, same


def alpha_ugpomdp_moments(mdp: FiniteMDP, policy: LogLinearPolicy, alpha: float = 0.0) -> Moments:
    r"""Exact moments of alpha-UGPOMDP, eq. (12) / Algorithm 6 (UGPOMDP, eq. (11), for alpha = 0).

    ``H - 1 ~ Geom(1 - gamma^(1-alpha))`` and ``g = sum_{t<H} gamma^(alpha t) r_t v_t``.

    .. math::
        E\|g\|^2 = \sum_x w_c(x)\big(\|\psi_x\|^2 E[R^2](x) + 2\gamma r_x\, \psi_x\cdot(K m_g)(x)
                    + 2c\, \psi_x\cdot(K E[gR])(x)\big),\quad w_c^\top = \mu_0^\top (I - cK)^{-1},

    with ``c = gamma^(1+alpha)``; see the module docstring and ``docs/derivations.md`` (Section 2).
    With rewards on transitions ``r^2`` is ``E[R^2 | x]`` and ``r_x psi_x.(K m_g)(x)`` is
    ``psi_x.(K_R m_g)(x)``, ``K_R = (P o R) Pi`` (eqs. 9.1-9.4 of the derivations).
    Two factorisations of size S (one when alpha = 0).

    Parameters
    ----------
    mdp : FiniteMDP
        Dense or sparse.
    policy : SoftmaxPolicy or LogLinearPolicy
    alpha : float
        In [0, 1).

    Returns
    -------
    Moments
        ``mean`` equals ``G`` (Lemmas 1 and 2), ``expected_length = 1 / (1 - gamma^(1-alpha))``.
    """
    hz, model, res_g, res_c, same = _geometric_setup(mdp, policy, alpha)
    V, Q, ER2, w_c = _return_moments(model, hz, res_g, res_c)
    sc = _scores(model, policy)
    contractions = _contractions_tabular if isinstance(sc, _TabularScores) else _contractions_dense
    kg, ky = contractions(model, sc, hz, res_g, res_c, same, Q, ER2)
    b = sc.sq_norms * ER2 + model.cross(2.0 * model.gamma, kg) + 2.0 * hz.c * ky
    second = float(np.sum(w_c * b))
    # E[g] = mu_0^T M_gamma (psi Q) = score_sum(w_gamma Q), w_gamma^T = mu_0^T M_gamma
    w_g = res_g.solve(model.rho, transpose=True)[:, None] * model.pi
    mean = np.asarray(policy.score_sum(w_g * Q), dtype=np.float64)
    return Moments(mean=mean, second_moment=second, expected_length=hz.expected_horizon,
                   gradient=policy_gradient(mdp, policy))


def alpha_qpgt_moments(mdp: FiniteMDP, policy: LogLinearPolicy, alpha: float = 0.0) -> Moments:
    r"""Exact moments of alpha-QPGT, eq. (13) / Algorithm 7 (Q-PGT, eq. (9) / Alg. 4, at alpha = 0).

    ``H_1 - 1 ~ Geom(1 - gamma)`` selects the pair ``x = (s_{H_1-1}, a_{H_1-1}) ~ d_rho(s) pi(a|s)``;
    ``Q-hat = sum_{t<H_2} gamma^(alpha t) r_t`` from x with ``H_2 - 1 ~ Geom(1 - gamma^(1-alpha))``;
    ``g = Q-hat psi_x / (1 - gamma)``.

    .. math::
        E[g] = \frac{1}{1-\gamma}\sum_x d_\rho(s)\pi(a|s) Q(x)\psi_x = G, \qquad
        E\|g\|^2 = \frac{1}{(1-\gamma)^2}\sum_x d_\rho(s)\pi(a|s)\|\psi_x\|^2 E[\hat Q^2](x),

    with ``E[Q-hat^2] = (I - gamma^(1+alpha) K)^{-1}(r^2 + 2 gamma r K Q)`` (for rewards on
    transitions ``E[R^2 | x] + 2 gamma K_R Q``, eq. 9.1 of the derivations).

    Returns
    -------
    Moments
        ``expected_length = 1/(1 - gamma) + 1/(1 - gamma^(1-alpha)) - 1`` (pairs visited in both
        phases; the pair at ``H_1 - 1`` is shared).
    """
    hz, model, res_g, res_c, same = _geometric_setup(mdp, policy, alpha)
    V, Q, ER2, _ = _return_moments(model, hz, res_g, res_c)
    g = model.gamma
    occ = (1.0 - g) * res_g.solve(model.rho, transpose=True)[:, None] * model.pi   # d_rho(s) pi(a|s)
    sq = _scores(model, policy).sq_norms                                          # ||psi_x||^2
    second = float(np.sum(occ * sq * ER2)) / (1.0 - g) ** 2
    mean = np.asarray(policy.score_sum(occ * Q), dtype=np.float64) / (1.0 - g)
    length = 1.0 / (1.0 - g) + hz.expected_horizon - 1.0
    return Moments(mean=mean, second_moment=second, expected_length=length,
                   gradient=policy_gradient(mdp, policy))


def ugpomdp_moments(mdp: FiniteMDP, policy: LogLinearPolicy) -> Moments:
    """UGPOMDP, eq. (11) / Algorithm 2: :func:`alpha_ugpomdp_moments` with alpha = 0 (Lemma 1)."""
    return alpha_ugpomdp_moments(mdp, policy, 0.0)


def qpgt_moments(mdp: FiniteMDP, policy: LogLinearPolicy) -> Moments:
    """Q-PGT, eq. (9) / Algorithm 4: :func:`alpha_qpgt_moments` with alpha = 0."""
    return alpha_qpgt_moments(mdp, policy, 0.0)


def rpg_moments(mdp: FiniteMDP, policy: LogLinearPolicy) -> Moments:
    """RPG [61, Alg. 3]: :func:`alpha_qpgt_moments` with alpha = 1/2 (Section 3.2)."""
    return alpha_qpgt_moments(mdp, policy, 0.5)


def return_second_moment(mdp: FiniteMDP, policy: LogLinearPolicy, alpha: float = 0.0) -> np.ndarray:
    r"""``E[R^2 | s_0, a_0]`` (S, A) of the random-horizon return ``R = sum_{t<H} gamma^(alpha t) r_t``.

    This is ``E[Q-hat^2]`` of Algorithms 4 and 7:
    ``(I - gamma^(1+alpha) K)^{-1}(r^2 + 2 gamma r K Q)``.
    """
    hz, model, res_g, res_c, _ = _geometric_setup(mdp, policy, alpha)
    return _return_moments(model, hz, res_g, res_c)[2]


# ----------------------------------------------------------------------------- fixed horizons
def _check_discount(discount, gamma: float) -> float:
    if discount is None:
        return gamma
    d = float(discount)
    if not (0.0 <= d <= 1.0):
        raise ValueError(f"discount is {discount!r}, expected 0 <= discount <= 1")
    return d


def _state_recursion(M, src: np.ndarray, coupled=()) -> np.ndarray:
    """``y[0] = 0``, ``y[n] = src[n-1] + M y[n-1] + sum_j C_j x_j[n-1]`` for n = 1..N (N = len(src)).

    ``M`` and the ``C_j`` are S x S (dense or CSR), ``src`` (N, S); ``coupled`` holds pairs
    ``(C_j, x_j)`` with ``x_j`` of shape (N + 1, S). One matrix-vector product per step and term.
    """
    N, S = src.shape
    y = np.zeros((N + 1, S))
    for n in range(1, N + 1):
        v = src[n - 1] + M @ y[n - 1]
        for C, x in coupled:
            v = v + C @ x[n - 1]
        y[n] = v
    return y


def _apply_rows(M, Y: np.ndarray, S: int, A: int) -> np.ndarray:
    """``(M y_n)`` reshaped to (S, A) for every row ``y_n`` of ``Y`` (n, S); ``M`` is (S*A, S)."""
    return np.asarray(M @ Y.T).T.reshape(Y.shape[0], S, A)


def _return_tables(model: _Model, delta: float, H: int):
    """``E[R^(n)]`` and ``E[(R^(n))^2]`` for n = 0..H, each (H+1, S, A) (steps remaining n).

    ``m1^(n) = r + delta K m1^(n-1)`` and ``m2^(n) = r^2 + 2 delta r K m1^(n-1) + delta^2 K m2^(n-1)``
    (``r2`` and ``K_R`` for rewards on transitions), run at the state level: with
    ``v^(n) = Pi m1^(n)`` and ``u^(n) = Pi m2^(n)``, ``v^(n) = Pi r + delta P_pi v^(n-1)`` and
    ``u^(n) = Pi r^2 + 2 delta P_r v^(n-1) + delta^2 P_pi u^(n-1)`` (``Pi (r K f) = P_r Pi f``), then
    ``K m^(n-1) = P v^(n-1)`` for all n in one product.
    """
    S, A = model.S, model.A
    P_pi = model.P_pi
    P_r = model.cross_kernel()
    ones = np.ones((H, 1))
    v = _state_recursion(delta * P_pi, ones * model.state_mean(model.r))
    u = _state_recursion(delta ** 2 * P_pi, ones * model.state_mean(model.r_sq),
                         coupled=((2.0 * delta * P_r, v),))
    m1 = np.zeros((H + 1, S, A))
    m2 = np.zeros((H + 1, S, A))
    m1[1:] = model.r + delta * _apply_rows(model.P, v[:-1], S, A)
    m2[1:] = (model.r_sq + model.cross(2.0 * delta, _apply_rows(model.P_cross, v[:-1], S, A))
              + delta ** 2 * _apply_rows(model.P, u[:-1], S, A))
    return m1, m2


def _fixed_horizon_contractions(model: _Model, sc, delta: float, src1, src2, coef: float,
                                all_horizons: bool = True):
    """Contractions of the fixed-horizon recursions, for n = 0..H (H + 1 = len(src1)).

    With ``B(f) = Pi(psi f)`` (S x d), ``X_1^(0) = X_2^(0) = 0`` and, for n >= 1,
    ``X_1^(n) = B(src1[n]) + delta P_pi X_1^(n-1)``,
    ``X_2^(n) = B(src2[n]) + coef delta P_r X_1^(n-1) + delta^2 P_pi X_2^(n-1)``, returns
    ``k1[n] = psi . (P X_1^(n))``, ``kx[n] = psi . (P_cross X_1^(n))`` (``k1`` itself for rewards
    on pairs), ``k2[n] = psi . (P X_2^(n))`` (each (H+1, S, A)) and ``rho^T X_1^(n)``,
    ``rho^T X_2^(n)`` (each (H+1, d)). ``P_r`` is :meth:`_Model.cross_kernel`. GPOMDP has coef = 1
    (X_1 = Pi m_g, X_2 = Pi E[gR]); REINFORCE coef = 2 (X_1 = Pi E[R Psi], X_2 = Pi E[R^2 Psi]).
    """
    if isinstance(sc, _TabularScores):
        return _fixed_horizon_contractions_tabular(model, sc, delta, src1, src2, coef, all_horizons)
    H = len(src1) - 1
    S, A = model.S, model.A
    P_pi = model.P_pi
    P_r = model.cross_kernel()
    k1 = np.zeros((H + 1, S, A))
    kx = np.zeros((H + 1, S, A)) if model.transition else k1
    k2 = np.zeros((H + 1, S, A))
    means1, means2 = [], []
    for chunk in sc.chunks:
        X1 = np.zeros_like(sc.init(src1[0], chunk))
        X2 = np.zeros_like(X1)
        mc1 = np.zeros((H + 1, X1.shape[1]))
        mc2 = np.zeros((H + 1, X1.shape[1]))
        for n in range(1, H + 1):
            X2 = (sc.init(src2[n], chunk) + coef * delta * np.asarray(P_r @ X1)
                  + delta ** 2 * np.asarray(P_pi @ X2))
            X1 = sc.init(src1[n], chunk) + delta * np.asarray(P_pi @ X1)
            k1[n] += sc.contract(X1, chunk)
            if model.transition:
                kx[n] += sc.contract(X1, chunk, cross=True)
            k2[n] += sc.contract(X2, chunk)
            mc1[n] = sc.mean_vector(X1, chunk)
            mc2[n] = sc.mean_vector(X2, chunk)
        means1.append(mc1)
        means2.append(mc2)
    return k1, kx, k2, np.concatenate(means1, axis=1), np.concatenate(means2, axis=1)


#: Lag sums of at most this many terms are summed directly (the exact float operations of a plain
#: loop); longer ones by FFT convolution, O(H log H) instead of O(H^2).
DIRECT_LAG_SUM_MAX = 256

#: Entries of the buffer of ``P_pi^k`` / ``T~_k`` columns gathered together (2**20: 8 MiB x 2).
POWER_GATHER_ENTRIES = 2 ** 20


def _lag_sums(pairs) -> np.ndarray:
    """``sum_j conv(a_j, u_j)`` along the LAST axis, causal and cut at ``n = u_j.shape[-1]``:
    ``out[..., i] = sum_j sum_{k<=i} a_j[..., k] u_j[..., i-k]`` for ``i < n``.

    The arrays broadcast in their leading axes. Up to :data:`DIRECT_LAG_SUM_MAX` lags the sums are
    formed lag by lag; beyond, by real FFTs on the contiguous last axis (zero-padded to a fast
    length >= 2n - 1, so the circular convolution is the linear one), the products summed in the
    frequency domain and the spectrum of a ``u`` shared by several pairs computed once. The FFT's
    rounding error is of order ``eps log2(n)`` times ``sum_k |a_k| |u_(i-k)|`` (tested against the
    direct sum).
    """
    n = pairs[0][1].shape[-1]
    shape = np.broadcast_shapes(*[x.shape[:-1] for pair in pairs for x in pair])
    if n <= DIRECT_LAG_SUM_MAX:
        out = np.zeros(shape + (n,))
        for a, u in pairs:
            for k in range(min(n, a.shape[-1])):
                out[..., k:] += a[..., k:k + 1] * u[..., :n - k]
        return out
    from scipy import fft as sfft

    nfft = _fft_length(2 * n - 1)
    spec = lambda x: sfft.rfft(x[..., :n], nfft, axis=-1)
    cache, total = {}, 0.0
    for a, u in pairs:
        if id(u) not in cache:
            cache[id(u)] = spec(u)
        total = total + spec(a) * cache[id(u)]
    return np.broadcast_to(sfft.irfft(total, nfft, axis=-1)[..., :n], shape + (n,))


def _fft_length(m: int) -> int:
    """The smallest ``2^k``, ``3 * 2^k`` or ``5 * 2^k`` >= m (fast real FFT lengths)."""
    return min(c << max(0, (-(-m // c) - 1).bit_length()) for c in (1, 3, 5))


def _lag_sum_last(a: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The last term of :func:`_lag_sums` only, ``sum_k a[..., k] u[..., n-1-k]``, in O(n)."""
    n = u.shape[-1]
    m = min(n, a.shape[-1])
    return np.einsum("...k,...k->...", a[..., :m], u[..., n - 1::-1][..., :m])


#: Largest number of stored entries of the sparse powers ``P_pi^k`` and ``T~_k`` together
#: (:func:`_power_columns_sparse`; ~12 bytes each, a few copies live during a product).
FIXED_HORIZON_POWER_MAX_NNZ = 2 * 10 ** 7
#: ... and below this fraction of S^2 (denser powers are cheaper as dense columns).
FIXED_HORIZON_POWER_MAX_DENSITY = 0.125


def _power_columns(model: _Model, sc: "_TabularScores", delta: float, H: int, P_r):
    """Own-state entries of ``P P_pi^k``, ``P_cross P_pi^k``, ``P T_L / delta^L`` (k, L < H).

    Sparse MDPs propagate the powers as sparse matrices (:func:`_power_columns_sparse`) while
    they stay below :data:`FIXED_HORIZON_POWER_MAX_NNZ` entries (and below
    :data:`FIXED_HORIZON_POWER_MAX_DENSITY` S^2); if they fill in, dense columns
    (:func:`_power_columns_dense`) are used up to :data:`DENSE_FACTOR_MAX_STATES` states and a
    larger MDP is refused with a ValueError.
    """
    if model.sparse:
        out = _power_columns_sparse(model, delta, H, P_r)
        if isinstance(out, tuple):
            return out
        if model.S > DENSE_FACTOR_MAX_STATES:
            raise ValueError(
                f"fixed-horizon exact moments of a tabular policy on this sparse MDP (S = "
                f"{model.S}, H = {H}): the powers P_pi^k fill in beyond "
                f"{_power_cap(model.S):.3g} entries at k = {out}, and dense columns "
                f"cost O(H S nnz(P_pi)) = {4.0 * H * model.S * model.P_pi.nnz:.3g} flops; refused "
                f"above {DENSE_FACTOR_MAX_STATES} states (use a shorter horizon, a "
                f"geometric-horizon estimator or Monte Carlo)")
    return _power_columns_dense(model, sc, delta, H, P_r)


def _power_cap(S: int) -> float:
    """Largest stored entries of the sparse powers at S states (see :func:`_power_columns`)."""
    return min(FIXED_HORIZON_POWER_MAX_NNZ, FIXED_HORIZON_POWER_MAX_DENSITY * S * S)


def _own_state_gather(M, S: int, A: int):
    """``f(X)[s, a] = sum_t M(t | s, a) X[t, s]`` for a sparse S x S ``X`` (``M`` is (S*A, S))."""
    M = sp.csr_matrix(M)
    x = np.repeat(np.arange(S * A), np.diff(M.indptr))
    s, t, w = x // A, M.indices, M.data

    def gather(X):
        vals = np.asarray(X[t, s]).ravel()
        return np.bincount(x, weights=w * vals, minlength=S * A).reshape(S, A)
    return gather


def _power_columns_sparse(model: _Model, delta: float, H: int, P_r):
    """:func:`_power_columns` with ``P_pi^k`` and ``T~_k`` as sparse matrices.

    The same recursions, ``E_(k+1) = P_pi E_k`` and ``T~_(k+1) = delta P_pi T~_k + P_r E_(k+1)``
    (sparse products, nothing dropped), gathered at the pattern of ``P`` (``P_cross``) after
    every step. For local kernels the powers stay sparse (a grid: ``O(k^2)`` entries per column).
    Returns ``(e, ex, f)``, or the step ``k`` at which the entries exceeded the cap.
    """
    S, A = model.S, model.A
    cap = _power_cap(S)
    P_pi, P_r = sp.csr_matrix(model.P_pi), sp.csr_matrix(P_r)
    gather = _own_state_gather(model.P, S, A)
    gather_x = _own_state_gather(model.P_cross, S, A) if model.transition else None
    e = np.zeros((S, A, H))
    ex = np.zeros((S, A, H)) if model.transition else e
    f = np.zeros((S, A, H))
    E, T = sp.identity(S, format="csr"), P_r.copy()        # P_pi^0 and T~_0 = P_r
    for k in range(H):
        e[:, :, k], f[:, :, k] = gather(E), gather(T)
        if model.transition:
            ex[:, :, k] = gather_x(E)
        if k + 1 < H:
            E = (P_pi @ E).tocsr()
            T = (delta * (P_pi @ T) + P_r @ E).tocsr()
            if E.nnz + T.nnz > cap:
                return k + 1
    return e, ex, f


def _power_columns_dense(model: _Model, sc: "_TabularScores", delta: float, H: int, P_r):
    """Own-state entries of ``P P_pi^k``, ``P_cross P_pi^k`` and ``P T_L / delta^L`` for k, L < H.

    ``T_L = sum_{k+j=L} delta^(2k+j) P_pi^k P_r P_pi^j`` is propagated scaled,
    ``T~_L = T_L / delta^L = delta P_pi T~_(L-1) + P_r P_pi^L`` (bounded by ``r_max L``, so no
    underflow to subnormal numbers at long horizons). Returns ``e, ex, f~``, each (S, A, H) (lags
    last); ``ex is e`` for rewards on pairs. Two S x S x S products per step; the gathers along
    the rows of P are batched over up to :data:`POWER_GATHER_ENTRIES` columns. O(H S A) memory.
    """
    S, A = model.S, model.A
    P_pi = model.P_pi
    e = np.zeros((S, A, H))
    ex = np.zeros((S, A, H)) if model.transition else e
    f = np.zeros((S, A, H))
    for j0, j1 in sc.chunks:
        m = j1 - j0
        steps = max(1, min(H, POWER_GATHER_ENTRIES // max(1, 2 * S * m)))   # gathered at once
        buf = np.empty((2, steps, S, m))
        E = np.zeros((S, m))
        E[np.arange(j0, j1), np.arange(m)] = 1.0        # columns of P_pi^0
        T = np.asarray(P_r @ E)                          # T~_0 = T_0 = P_r
        for k0 in range(0, H, steps):
            nk = min(steps, H - k0)
            for i in range(nk):
                buf[0, i], buf[1, i] = E, T
                if k0 + i + 1 < H:
                    E = np.asarray(P_pi @ E)
                    T = delta * np.asarray(P_pi @ T) + np.asarray(P_r @ E)
            X = buf[:, :nk].transpose(2, 3, 0, 1).reshape(S, m, 2 * nk)
            sel = model.own_block_gather(j0, j1, X).reshape(m, A, 2, nk)
            e[j0:j1, :, k0:k0 + nk] = sel[:, :, 0]
            f[j0:j1, :, k0:k0 + nk] = sel[:, :, 1]
            if model.transition:
                XE = np.ascontiguousarray(buf[0, :nk].transpose(1, 2, 0))
                ex[j0:j1, :, k0:k0 + nk] = model.own_block_gather(j0, j1, XE, cross=True)
    return e, ex, f


def _row_powers(model: _Model, delta: float, H: int, P_r):
    """``nu_k = rho^T P_pi^k`` and ``tau~_L = rho^T T_L / delta^L`` for k, L < H, each (H, S).

    ``tau~_L = tau~_(L-1) P_pi + delta^L nu_L P_r`` (``T_L`` unrolled from the right, scaled).
    """
    S = model.S
    P_pi = model.P_pi
    left = (lambda x, M: np.asarray(M.T @ x)) if sp.issparse(P_pi) else (lambda x, M: x @ M)
    nu = np.zeros((H, S))
    tau = np.zeros((H, S))
    row = model.rho.copy()
    for k in range(H):
        nu[k] = row
        tau[k] = (left(tau[k - 1], P_pi) if k else 0.0) + delta ** k * left(row, P_r)
        row = left(row, P_pi)
    return nu, tau


def _fixed_horizon_contractions_tabular(model: _Model, sc: "_TabularScores", delta: float, src1,
                                        src2, coef: float, all_horizons: bool = True):
    """Tabular form of :func:`_fixed_horizon_contractions`, by lags (docs/derivations.md, 4).

    Unrolling the recursions, with ``kt_i[m] = psi_x . score_sum(pi src_i[m])``,
    ``e_k(x) = (P P_pi^k)(x, s(x))``, ``ex_k(x) = (P_cross P_pi^k)(x, s(x))`` and
    ``f_L(x) = (P T_L)(x, s(x))``,
    ``T_L = sum_{k+j=L} delta^(2k+j) P_pi^k P_r P_pi^j = delta^2 P_pi T_(L-1) + delta^L P_r P_pi^L``:

    ``k1[n] = sum_{k<n} delta^k e_k kt_1[n-k]`` (``kx`` likewise with ``ex``),
    ``k2[n] = sum_{k<n} delta^(2k) e_k kt_2[n-k] + coef delta sum_{L<=n-2} f_L kt_1[n-1-L]``.

    With ``all_horizons=False`` the means are formed at ``n = H`` only (the other rows are 0).

    These lag sums are causal convolutions (:func:`_lag_sums`); the columns of ``P_pi^k`` and
    ``T_L`` cost two S x S x S products per step (:func:`_power_columns`). In all
    ``O(H S^3 + H log H S A)`` time and ``O(H S A)`` memory.
    """
    H = len(src1) - 1
    S, A = model.S, model.A
    P_r = model.cross_kernel()
    e, ex, f = _power_columns(model, sc, delta, H, P_r)            # (S, A, H): lags last
    pw = delta ** np.arange(H, dtype=np.float64)                 # delta^k (0^0 = 1)
    pw2 = delta ** (2.0 * np.arange(H, dtype=np.float64))        # delta^(2k)
    b1 = sc.blocks(src1)                                         # (H+1, S, A)
    b2 = sc.blocks(src2)
    lags_last = lambda x: np.ascontiguousarray(np.moveaxis(x, 0, -1))
    u1, u2 = lags_last(sc.dot(b1)[1:]), lags_last(sc.dot(b2)[1:])   # kt_i[m], m = 1..H
    # n = k + i with i = n - k in 1..H: out[n - 1] = sum_k a_k kt[1 + (n - 1 - k)]; the f_L term
    # (kt1 index n - 1 - L) is the same convolution delayed by one lag: weights [0, c_0, c_1, ...]
    delayed = lambda x: np.concatenate([np.zeros(x.shape[:-1] + (1,)), x[..., :H - 1]], axis=-1)
    cf = delayed((coef * delta) * (pw * f))
    k1 = np.zeros((H + 1, S, A))
    k2 = np.zeros((H + 1, S, A))
    k1[1:] = np.moveaxis(_lag_sums([(pw * e, u1)]), -1, 0)
    kx = k1
    if model.transition:
        kx = np.zeros((H + 1, S, A))
        kx[1:] = np.moveaxis(_lag_sums([(pw * ex, u1)]), -1, 0)
    k2[1:] = np.moveaxis(_lag_sums([(pw2 * e, u2), (cf, u1)]), -1, 0)
    # means: rho^T X_1^(n) = sum_{k<n} delta^k nu_k B(src1[n-k]) and
    # rho^T X_2^(n) = sum_{k<n} delta^(2k) nu_k B(src2[n-k]) + coef delta sum_{L<=n-2} tau_L B(src1[n-1-L]),
    # tau_L = delta^L tau~_L; B(f) rows are disjoint parameter blocks, so
    # w^T B(f) = (w[:, None] * blocks(f)) flattened.
    nu, tau = _row_powers(model, delta, H, P_r)
    v1, v2 = lags_last(b1[1:]), lags_last(b2[1:])
    a1 = (pw[:, None] * nu).T[:, None, :]                       # (S, 1, H)
    a2 = (pw2[:, None] * nu).T[:, None, :]
    ct = delayed((coef * delta) * (pw[:, None] * tau).T)[:, None, :]
    means1 = np.zeros((H + 1, S, A))
    means2 = np.zeros((H + 1, S, A))
    if all_horizons:
        means1[1:] = np.moveaxis(_lag_sums([(a1, v1)]), -1, 0)
        means2[1:] = np.moveaxis(_lag_sums([(a2, v2), (ct, v1)]), -1, 0)
    else:                           # only n = H is used (the other rows stay 0)
        means1[H] = _lag_sum_last(a1, v1)
        means2[H] = _lag_sum_last(a2, v2) + _lag_sum_last(ct, v1)
    return k1, kx, k2, means1.reshape(H + 1, S * A), means2.reshape(H + 1, S * A)


def _gpomdp_tables(model: _Model, sc, delta: float, H: int, all_horizons: bool = True):
    """Per-horizon exact mean (H+1, d) and second moment (H+1,) of GPOMDP with discount delta.

    ``Z^(n) = ||psi||^2 U^(n) + 2 delta r k1^(n-1) + 2 delta^2 k2^(n-1) + delta^2 K Z^(n-1)``
    (``r k1`` is ``psi . (K_R m_g)`` for rewards on transitions), and ``E||g||^2 = mu_0^T Z^(n)``:
    with ``z^(n) = Pi Z^(n)``, ``z^(n) = Pi src^(n) + delta^2 P_pi z^(n-1)`` and
    ``mu_0^T Z^(n) = mu_0^T src^(n) + delta^2 (P^T mu_0) . z^(n-1)``.
    """
    m1, m2 = _return_tables(model, delta, H)
    _, kx, k2, means, _ = _fixed_horizon_contractions(model, sc, delta, m1, m2, 1.0, all_horizons)
    src = sc.sq_norms * m2[1:] + model.cross(2.0 * delta, kx[:-1]) + 2.0 * delta ** 2 * k2[:-1]
    z = _state_recursion(delta ** 2 * model.P_pi, np.einsum("sa,nsa->ns", model.pi, src))
    w = np.asarray(model.P.T @ model.mu0.ravel()).ravel()          # P^T mu_0 (S,)
    second = np.zeros(H + 1)
    second[1:] = np.einsum("sa,nsa->n", model.mu0, src) + delta ** 2 * (z[:-1] @ w)
    return means, second


def gpomdp_moments_by_horizon(mdp: FiniteMDP, policy: LogLinearPolicy, max_horizon: int,
                              discount: float | None = None):
    r"""Exact mean and second moment of GPOMDP (eq. 7) for every horizon ``H = 0, ..., max_horizon``.

    Backward recursion in the number of steps remaining ``n`` (``docs/derivations.md``, Section 4):
    ``R = r + delta R'``, ``g = psi R + delta g'`` with deterministic continuation.

    Parameters
    ----------
    mdp, policy
    max_horizon : int
        Largest horizon (>= 1).
    discount : float, optional
        Reward discount ``delta`` in [0, 1] (default ``mdp.gamma``); ``delta = gamma^alpha`` gives
        alpha-UGPOMDP conditioned on ``H`` (eq. 12 with a fixed horizon); ``delta = 1`` UGPOMDP.

    Returns
    -------
    means : ndarray, shape (max_horizon + 1, d)
    second_moments : ndarray, shape (max_horizon + 1,)
    """
    model = _Model(mdp, policy)
    H = _check_horizon(max_horizon, mdp.gamma)
    delta = _check_discount(discount, mdp.gamma)
    _check_memory(H, model.S, model.A)
    return _gpomdp_tables(model, _scores(model, policy), delta, H)


def gpomdp_moments(mdp: FiniteMDP, policy: LogLinearPolicy, horizon: int | None = None) -> Moments:
    r"""Exact moments of GPOMDP (eq. 7) = PGT (eq. 8) with a fixed horizon ``H``.

    .. math:: g = \sum_{t<H}\gamma^t r_t \sum_{t'\le t}\psi_{t'}
              = \sum_{t<H}\psi_t \sum_{t'=t}^{H-1}\gamma^{t'} r_{t'}.

    Biased by truncation: ``||E g - G|| <= r_max G gamma^H (sqrt(H+1)/(1-gamma)
    + gamma/(2 sqrt(H+1) (1-gamma)^2))`` with ``G^2 = max_s E||psi||^2`` (``docs/derivations.md``,
    Section 5).

    Parameters
    ----------
    horizon : int, optional
        ``H >= 1``; default ``round(1 / (1 - gamma))``.

    Beyond :func:`rounding_horizon` steps the remaining terms change the moments by less than
    2^-60 of their natural scale (a proven bound), so a longer horizon is computed at that one:
    ``H = 10**9`` costs what ``H ~ 4500`` costs at gamma = 0.99. Memory O(H S A), time
    O(H S^3 + H log H S A) (``docs/derivations.md``, Section 10).

    Returns
    -------
    Moments
        ``expected_length = H``; ``gradient`` is the exact ``G`` so ``bias`` is the truncation bias.
    """
    model = _Model(mdp, policy)
    H = _check_horizon(horizon, mdp.gamma)
    n = min(H, rounding_horizon(model.gamma))      # beyond n the terms are below rounding
    _check_memory(n, model.S, model.A)
    means, second = _gpomdp_tables(model, _scores(model, policy), model.gamma, n, all_horizons=False)
    return Moments(mean=means[n], second_moment=float(second[n]), expected_length=float(H),
                   gradient=policy_gradient(mdp, policy))


def pgt_moments(mdp: FiniteMDP, policy: LogLinearPolicy, horizon: int | None = None) -> Moments:
    """PGT, eq. (8): identical, trajectory by trajectory, to GPOMDP (7); see :func:`gpomdp_moments`."""
    return gpomdp_moments(mdp, policy, horizon)


def _reinforce_tables(model: _Model, sc, H: int):
    """Joint moments of (R, Psi) with n = H steps remaining, averaged over ``mu_0``.

    Returns ``ER[a]``, ``ERPsi[a]`` (d,), ``ERPsi2[a]`` for a = 0, 1, 2. With rewards on
    transitions ``r K f`` becomes ``K_R f`` and ``r^2 K f`` becomes ``K_(R^2) f``
    (``docs/derivations.md``, Section 9).
    """
    S, A, g = model.S, model.A, model.gamma
    A1, A2 = _return_tables(model, g, H)            # E[R], E[R^2] per pair
    # beta_0 = Pi E[Psi] = 0 for every n (sum_a pi(a|s) psi_{s,a} = 0), so its terms vanish;
    # beta_1 = Pi E[R Psi] and beta_2 = Pi E[R^2 Psi] follow the GPOMDP pattern with coef = 2
    k1, kx, k2, mean1, mean2 = _fixed_horizon_contractions(model, sc, g, A1, A2, 2.0,
                                                           all_horizons=False)
    sq = sc.sq_norms
    # state level for n < H (c_a = Pi C_a; Pi (r K f) = P_r Pi f, Pi (r^2 K f) = P_r2 Pi f):
    # c0 = Pi sq + P_pi c0', c1 = Pi s1 + P_r c0' + g P_pi c1',
    # c2 = Pi s2 + P_r2 c0' + 2 g P_r c1' + g^2 P_pi c2'
    P_pi, P_r, P_r2 = model.P_pi, model.cross_kernel(), model.cross_kernel2()
    N = H - 1
    s1 = sq * A1[1:H] + 2.0 * g * k1[:H - 1]
    s2 = sq * A2[1:H] + model.cross(4.0 * g, kx[:H - 1]) + 2.0 * g * g * k2[:H - 1]
    pi_mean = lambda f: np.einsum("sa,nsa->ns", model.pi, f)
    c0 = _state_recursion(P_pi, np.ones((N, 1)) * model.state_mean(sq))
    c1 = _state_recursion(g * P_pi, pi_mean(s1), coupled=((P_r, c0),))
    c2 = _state_recursion(g * g * P_pi, pi_mean(s2), coupled=((P_r2, c0), (2.0 * g * P_r, c1)))
    # the last step (n = H) at the pair level, K C = P c
    KC0, KC1, KC2 = (np.asarray(model.P @ c[N]).reshape(S, A) for c in (c0, c1, c2))
    if model.transition:
        KRC0 = np.asarray(model.P_cross @ c0[N]).reshape(S, A)
        KRC1 = np.asarray(model.P_cross @ c1[N]).reshape(S, A)
        KR2C0 = np.asarray(model.P_cross2 @ c0[N]).reshape(S, A)
    else:
        KRC0, KRC1, KR2C0 = KC0, KC1, model.r * model.r * KC0
    C2 = (sq * A2[H] + model.cross(4.0 * g, kx[H - 1]) + 2.0 * g * g * k2[H - 1] + KR2C0
          + model.cross(2.0 * g, KRC1) + g * g * KC2)
    C1 = sq * A1[H] + 2.0 * g * k1[H - 1] + model.cross(1.0, KRC0) + g * KC1
    C0 = sq + KC0
    mu0 = model.mu0
    d = mean1.shape[1]
    return {
        "ER": np.array([1.0, np.sum(mu0 * A1[H]), np.sum(mu0 * A2[H])]),
        "ERPsi": np.stack([np.zeros(d), mean1[H], mean2[H]]),
        "ERPsi2": np.array([np.sum(mu0 * C0), np.sum(mu0 * C1), np.sum(mu0 * C2)]),
    }


def reinforce_joint_moments(mdp: FiniteMDP, policy: LogLinearPolicy, horizon: int | None = None):
    r"""Joint moments of the discounted return ``R = sum_{t<H} gamma^t r_t`` and ``Psi = sum_{t<H} psi_t``.

    Returns
    -------
    dict
        ``"ER"``: (3,) ``E[R^a]``; ``"ERPsi"``: (3, d) ``E[R^a Psi]``; ``"ERPsi2"``: (3,)
        ``E[R^a ||Psi||^2]``, for a = 0, 1, 2 (``E[Psi] = 0``). REINFORCE (eq. 6) is ``g = R Psi``:
        ``E g = E[R Psi]`` and ``E||g||^2 = E[R^2 ||Psi||^2]``.
    """
    model = _Model(mdp, policy)
    H = _check_horizon(horizon, mdp.gamma)
    _check_memory(H, model.S, model.A)
    return _reinforce_tables(model, _scores(model, policy), H)


def reinforce_moments(mdp: FiniteMDP, policy: LogLinearPolicy, horizon: int | None = None) -> Moments:
    r"""Exact moments of REINFORCE (eq. 6) with a fixed horizon ``H``: ``g = R Psi``.

    .. math:: E[g] = E[R\Psi], \qquad E\|g\|^2 = E[R^2\|\Psi\|^2],

    from the joint backward recursion of :func:`reinforce_joint_moments`. The mean equals GPOMDP's
    (future scores have zero conditional mean), so the truncation bias is the same.

    Returns
    -------
    Moments
        ``expected_length = H``; ``gradient`` is the exact ``G``.
    """
    model = _Model(mdp, policy)
    H = _check_horizon(horizon, mdp.gamma)
    _check_memory(H, model.S, model.A)   # E[R^2 ||Psi||^2] grows with H: no rounding horizon
    jm = _reinforce_tables(model, _scores(model, policy), H)
    return Moments(mean=jm["ERPsi"][1], second_moment=float(jm["ERPsi2"][2]),
                   expected_length=float(H), gradient=policy_gradient(mdp, policy))


# ------------------------------------------------------------------------------- any rule
def _paper_alpha(gamma: float, beta: float, q: float) -> float | None:
    """The alpha of eqs. (12)/(13) whose (beta, 1 - p) are ``(beta, q)`` (to 1e-14), else None."""
    if gamma == 0.0:
        return None
    alpha = 0.0 if beta == 1.0 else math.log(beta) / math.log(gamma)
    if not (0.0 <= alpha < 1.0):
        return None
    hz = geometric_horizon(gamma, alpha)
    # the estimators form beta and 1 - p as exp / expm1 of alpha log gamma, this module by pow:
    # a few ulps apart, far below the 1e-12 to which the two routes agree (tests)
    same = math.isclose(hz.beta, beta, rel_tol=1e-14) and math.isclose(hz.one_minus_p, q,
                                                                       rel_tol=1e-14)
    return alpha if same else None


def _dedicated(mdp: FiniteMDP, policy: LogLinearPolicy, rule):
    """``(moments, scale)`` of the dedicated recursion that computes ``rule``, or None."""
    g, law, beta = mdp.gamma, rule.horizons, float(rule.discount)
    if rule.baseline is not None:
        return None
    if isinstance(law, smp.FixedHorizon) and beta == g and rule.kind in ("tail", "total"):
        fn = gpomdp_moments if rule.kind == "tail" else reinforce_moments
        return fn(mdp, policy, law.horizon), float(rule.scale)
    if rule.kind == "tail" and type(law) is smp.GeometricHorizon:
        alpha = _paper_alpha(g, beta, law.q)
        if alpha is not None:
            return alpha_ugpomdp_moments(mdp, policy, alpha), float(rule.scale)
    if rule.kind == "q" and type(law) is smp.TwoPhaseGeometricHorizon and law.q1 == 1.0 - g:
        alpha = _paper_alpha(g, beta, law.q2)
        if alpha is not None:   # the dedicated moments carry the factor 1/(1 - gamma) of eq. (13)
            return alpha_qpgt_moments(mdp, policy, alpha), float(rule.scale) * (1.0 - g)
    return None


def rule_moments(mdp: FiniteMDP, policy: LogLinearPolicy, rule, engine: str = "auto") -> Moments:
    r"""Exact :class:`Moments` of the estimate a :class:`~upg_theory.sampling.TrajectoryRule` makes.

    Every kind (``tail``, ``total``, ``q``) with any discount :math:`\beta \ge 0`, scale, baseline
    (state or state-action, array or callable) and horizon law (geometric with any continuation,
    fixed, :class:`~upg_theory.sampling.DiscreteHorizon`, and two-phase laws of these for
    ``q``), with rewards on pairs or on transitions. The derivation is in
    ``docs/derivations.md``, Section 12 (:mod:`upg_theory.rule_recursions`).

    Parameters
    ----------
    mdp : FiniteMDP
    policy : SoftmaxPolicy or LogLinearPolicy
    rule : TrajectoryRule
    engine : {"auto", "recursion", "dedicated"}
        ``"recursion"``: the general recursion of :mod:`upg_theory.rule_recursions` for every
        rule. ``"dedicated"``: the paper's own recursions of this module (eqs. 6-9, 11-13
        exactly as the estimators of :func:`upg_theory.estimators.make` define them; a
        ValueError for any other rule). ``"auto"``: dedicated where it applies (it is faster
        at scale, ``benchmarks/bench_rule_moments.py``), else the general recursion.

    Returns
    -------
    Moments
        ``mean``, ``second_moment``, ``expected_length`` (of the rule's horizon law) and
        ``gradient`` (the exact grad J at ``mdp.gamma``, so ``bias`` is the rule's exact bias,
        e.g. of a state-action baseline).

    Raises
    ------
    upg_theory.rule_recursions.InfiniteMomentError
        (a ValueError) when the mean or second moment is infinite, naming the condition
        (geometric continuation ``p`` and discount ``beta`` with ``p beta^2 >= 1``).
    """
    if engine not in ("auto", "recursion", "dedicated"):
        raise ValueError(f"engine is {engine!r}, expected 'auto', 'recursion' or 'dedicated'")
    found = None if engine == "recursion" else _dedicated(mdp, policy, rule)
    if found is not None:
        mom, s = found
        return Moments(mean=s * mom.mean, second_moment=s * s * mom.second_moment,
                       expected_length=float(rule.horizons.mean_length()), gradient=mom.gradient)
    if engine == "dedicated":
        raise ValueError(f"no dedicated recursion computes {rule!r}; use engine='recursion'")
    mean, second = rule_mean_and_second_moment(mdp, policy, rule)
    return Moments(mean=mean, second_moment=second,
                   expected_length=float(rule.horizons.mean_length()),
                   gradient=policy_gradient(mdp, policy))


def enumerate_moments(mdp: FiniteMDP, policy: LogLinearPolicy, estimate, horizons, tol=1e-12,
                      **kwargs):
    """Exact moments of any function of a recorded path: :func:`upg_theory.enumeration.enumerate_moments`."""
    return _enumerate(mdp, policy, estimate, horizons, tol, **kwargs)
