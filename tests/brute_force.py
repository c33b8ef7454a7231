"""Exact references by enumerating every trajectory of a tiny MDP (no recursion, no solve).

Each trajectory ``(s_0, a_0, ..., s_{k-1}, a_{k-1})`` of positive probability is listed with its
probability ``rho(s_0) pi(a_0|s_0) prod_t P(s_{t+1}|s_t, a_t) pi(a_{t+1}|s_{t+1})``, and each
estimator is evaluated on it by its printed formula:

* REINFORCE, eq. (6): ``(sum_t gamma^t r_t) (sum_t psi_t)``;
* GPOMDP, eq. (7) (UGPOMDP eq. (11) and alpha-UGPOMDP eq. (12) with discount ``gamma^alpha``):
  ``sum_t delta^t r_t sum_{t' <= t} psi_{t'}``;
* PGT, eq. (8): ``sum_t psi_t sum_{t' >= t} delta^{t'} r_{t'}``;
* alpha-QPGT, eq. (13) as run by Algorithm 7 (Q-PGT, eq. (9) / Algorithm 4, for alpha = 0):
  ``(1/(1-gamma)) psi_{H_1-1} sum_{t=H_1-1}^{H_1+H_2-2} gamma^(alpha (t-H_1+1)) r_t``.

Rewards on transitions ``R(s, a, s')`` (``mdp.has_transition_rewards``): the reward of pair ``t``
is ``R(s_t, a_t, s_{t+1})``, and the state ``s_k`` after the last pair is drawn too (the reward of
the last pair depends on it), so every trajectory is also expanded over ``s_k ~ P(.|s_{k-1},
a_{k-1})`` with that probability (``Trajectories.next_states``). The estimators' printed formulas
are then evaluated on the realised rewards; nothing else changes.

Fixed horizons are enumerated exactly. Geometric horizons are enumerated up to a depth ``D`` (all
trajectories and all horizons with at most ``D`` pairs); the neglected part is bounded explicitly
(:class:`Reference` carries the bounds), using only ``r_max``, the score norms and the horizon law:

* alpha-UGPOMDP, horizon ``k``: ``||g|| <= r_max psi_max sum_{t<k} beta^t (t+1)`` and, by
  Cauchy-Schwarz and the martingale property of the score sums,
  ``E||g||^2 <= r_max^2 G^2 (sum_{t<k} beta^t) sum_{t<k} beta^t (t+1)`` with
  ``G^2 = max_s E_{a~pi} ||psi||^2``; the smaller of the two bounds is used for each ``k``.
* alpha-QPGT, horizons ``(h_1, h_2)``: ``E||g||^2 <= G^2 r_max^2 s_{h_2}^2 / (1-gamma)^2`` with
  ``s_j = sum_{i<j} beta^i``.

The mean's neglected part is bounded by ``sum P(horizon) sqrt(bound on E||g||^2)`` (Jensen).
Infinite tail sums are summed far out and the remainder beyond is bounded by a geometric series.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectories", "Reference", "enumerate_trajectories", "realised_rewards",
           "reinforce_estimate",
           "gpomdp_estimate", "pgt_estimate", "qpgt_estimate", "fixed_horizon_reference",
           "alpha_ugpomdp_reference", "alpha_qpgt_reference", "score_constants"]

_BATCH = 2 ** 14


class _FrozenPolicy:
    """A policy's probabilities and scores evaluated once (the score arrays are rebuilt per access
    on the policy objects)."""

    def __init__(self, policy):
        self.probs = np.asarray(policy.probs, dtype=float)
        self.scores = np.asarray(policy.scores, dtype=float)


@dataclass(frozen=True)
class Trajectories:
    """All trajectories of one length ``k`` with positive probability."""

    states: np.ndarray   # (n, k) int
    actions: np.ndarray  # (n, k) int
    prob: np.ndarray     # (n,)
    next_states: np.ndarray | None = None   # (n,) state after the last pair (transition rewards)


@dataclass(frozen=True)
class Reference:
    """Enumerated partial moments and explicit bounds on what the enumeration leaves out.

    ``mean`` and ``second_moment`` sum over all horizons with at most ``depth`` pairs. Then
    ``second_moment <= E||g||^2 <= second_moment + tail_second_bound`` and
    ``||E g - mean|| <= tail_mean_bound``.
    """

    mean: np.ndarray
    second_moment: float
    tail_mass: float
    tail_mean_bound: float
    tail_second_bound: float


def _pair_kernel(mdp, policy) -> np.ndarray:
    """``T[(s,a), (s',a')] = P(s'|s,a) pi(a'|s')`` by explicit loops (independent of the package)."""
    S, A = mdp.n_states, mdp.n_actions
    P = np.asarray(mdp.to_dense().P)
    pi = np.asarray(policy.probs, dtype=float)
    T = np.zeros((S * A, S * A))
    for s in range(S):
        for a in range(A):
            for s2 in range(S):
                for a2 in range(A):
                    T[s * A + a, s2 * A + a2] = P[s, a, s2] * pi[s2, a2]
    return T


def _with_next_state(mdp, traj: Trajectories) -> Trajectories:
    """Expand every trajectory over the state drawn after its last pair, by explicit loops."""
    S = mdp.n_states
    P = np.asarray(mdp.to_dense().P)
    s_last, a_last = traj.states[:, -1], traj.actions[:, -1]
    rows, nxt, prob = [], [], []
    for s2 in range(S):
        p = traj.prob * P[s_last, a_last, s2]
        keep = np.flatnonzero(p > 0)
        rows.append(keep)
        nxt.append(np.full(keep.size, s2, dtype=traj.states.dtype))
        prob.append(p[keep])
    rows = np.concatenate(rows)
    return Trajectories(traj.states[rows], traj.actions[rows], np.concatenate(prob),
                        np.concatenate(nxt))


def enumerate_trajectories(mdp, policy, max_length: int, next_state=None):
    """Trajectories of every length ``1, ..., max_length``, as a list of :class:`Trajectories`.

    ``next_state`` (default: ``mdp.has_transition_rewards``) also enumerates the state after the
    last pair, which the reward of the last pair depends on for rewards on transitions.
    """
    if next_state is None:
        next_state = bool(getattr(mdp, "has_transition_rewards", False))
    S, A = mdp.n_states, mdp.n_actions
    pi = np.asarray(policy.probs, dtype=float)
    T = _pair_kernel(mdp, policy)
    start = np.array([mdp.rho[s] * pi[s, a] for s in range(S) for a in range(A)])
    keep = start > 0
    dtype = np.int16 if S * A < 2 ** 15 else np.int64      # compact paths: 4^D rows at depth D
    paths = np.flatnonzero(keep).astype(dtype)[:, None]
    prob = start[keep]
    out = []
    for k in range(1, max_length + 1):
        traj = Trajectories(paths // A, paths % A, prob)
        out.append(_with_next_state(mdp, traj) if next_state else traj)
        if k == max_length:
            break
        last = paths[:, -1]
        n = len(paths)
        nxt = np.tile(np.arange(S * A, dtype=dtype), n)
        rep = np.repeat(np.arange(n), S * A)
        p_new = prob[rep] * T[last[rep], nxt]
        keep = p_new > 0
        paths = np.concatenate([paths[rep[keep]], nxt[keep, None]], axis=1)
        prob = p_new[keep]
    return out


def _batches(traj: Trajectories):
    n = len(traj.prob)
    for i in range(0, n, _BATCH):
        ns = None if traj.next_states is None else traj.next_states[i:i + _BATCH]
        yield traj.states[i:i + _BATCH], traj.actions[i:i + _BATCH], ns, traj.prob[i:i + _BATCH]


def realised_rewards(states, actions, mdp, next_states=None) -> np.ndarray:
    """``r_t`` of each row, (n, k): ``r(s_t, a_t)``, or ``R(s_t, a_t, s_{t+1})`` for rewards on
    transitions, with ``s_k = next_states`` after the last pair."""
    if not getattr(mdp, "has_transition_rewards", False):
        return mdp.r[states, actions]
    if next_states is None:
        raise ValueError("rewards on transitions need the state after the last pair")
    R = mdp.to_dense().R
    succ = np.concatenate([states[:, 1:], np.asarray(next_states)[:, None]], axis=1)
    return R[states, actions, succ]


def reinforce_estimate(states, actions, mdp, policy, discount: float, next_states=None) -> np.ndarray:
    """Eq. (6) for each row: ``(sum_t delta^t r_t) * sum_t psi_t``, shape (n, d)."""
    k = states.shape[1]
    r = realised_rewards(states, actions, mdp, next_states)
    psi = policy.scores[states, actions]
    ret = r @ discount ** np.arange(k)
    return ret[:, None] * psi.sum(axis=1)


def gpomdp_estimate(states, actions, mdp, policy, discount: float, next_states=None) -> np.ndarray:
    """Eq. (7) / (11) / (12) for each row: ``sum_t delta^t r_t sum_{t'<=t} psi_{t'}``, (n, d)."""
    k = states.shape[1]
    r = realised_rewards(states, actions, mdp, next_states)
    psi = policy.scores[states, actions]
    v = np.cumsum(psi, axis=1)
    w = r * discount ** np.arange(k)
    return np.einsum("nt,ntd->nd", w, v)


def pgt_estimate(states, actions, mdp, policy, discount: float, next_states=None) -> np.ndarray:
    """Eq. (8) / (23) for each row: ``sum_t psi_t sum_{t'>=t} delta^{t'} r_{t'}``, (n, d)."""
    k = states.shape[1]
    r = realised_rewards(states, actions, mdp, next_states) * discount ** np.arange(k)
    psi = policy.scores[states, actions]
    tail = np.cumsum(r[:, ::-1], axis=1)[:, ::-1]
    return np.einsum("nt,ntd->nd", tail, psi)


def qpgt_estimate(states, actions, mdp, policy, h1: int, gamma: float, beta: float,
                  next_states=None) -> np.ndarray:
    """Eq. (13) as in Algorithm 7 for rows of length ``h1 + h2 - 1``, (n, d).

    ``(1/(1-gamma)) psi_{h1-1} sum_{t=h1-1}^{k-1} beta^(t-(h1-1)) r_t``.
    """
    k = states.shape[1]
    j = h1 - 1
    r = realised_rewards(states, actions, mdp, next_states)[:, j:]
    q_hat = r @ beta ** np.arange(k - j)
    psi = policy.scores[states[:, j], actions[:, j]]
    return q_hat[:, None] * psi / (1.0 - gamma)


def _moments_of(traj: Trajectories, fn):
    mean = 0.0
    second = 0.0
    for s, a, ns, w in _batches(traj):
        g = fn(s, a, ns)
        mean = mean + w @ g
        second += float(w @ np.einsum("nd,nd->n", g, g))
    return np.asarray(mean), second


def fixed_horizon_reference(mdp, policy, horizon: int, estimator: str, discount=None):
    """Exact ``(E g, E||g||^2)`` of a fixed-horizon estimator by full enumeration.

    ``estimator`` is ``"reinforce"``, ``"gpomdp"`` or ``"pgt"``; ``discount`` defaults to gamma.
    """
    policy = _FrozenPolicy(policy)
    delta = mdp.gamma if discount is None else discount
    fn = {"reinforce": reinforce_estimate, "gpomdp": gpomdp_estimate, "pgt": pgt_estimate}[estimator]
    traj = enumerate_trajectories(mdp, policy, horizon)[-1]
    return _moments_of(traj, lambda s, a, ns: fn(s, a, mdp, policy, delta, ns))


def score_constants(policy):
    """``(psi_max, G2)``: ``max ||psi_{s,a}||`` over pairs with ``pi > 0`` and ``max_s E_a ||psi||^2``."""
    pi = np.asarray(policy.probs, dtype=float)
    sq = np.einsum("sad,sad->sa", policy.scores, policy.scores)
    return float(np.sqrt(np.max(sq[pi > 0]))), float(np.max(np.sum(pi * sq, axis=1)))


def _tail_sum(term, start: int, p: float, power: int, envelope: float) -> float:
    """``sum_{k >= start} term(k)`` for ``0 <= term(k) <= envelope * p^(k-1) * k^power``.

    Sums exactly up to ``k_max`` and bounds the rest by a geometric series of the envelope.
    """
    if p == 0.0:
        return float(np.sum(term(np.arange(start, start + 1))))
    k_max = start + 4000
    ks = np.arange(start, k_max)
    head = float(np.sum(term(ks)))
    ratio = p * ((k_max + 1) / k_max) ** power
    if ratio >= 1.0:
        raise ValueError("tail envelope does not contract; increase k_max")
    rest = envelope * p ** (k_max - 1) * float(k_max) ** power / (1.0 - ratio)
    return head + rest


def alpha_ugpomdp_reference(mdp, policy, alpha: float, depth: int, trajectories=None) -> Reference:
    """Partial moments of alpha-UGPOMDP (eq. 12) over horizons ``H <= depth``, and tail bounds.

    ``P(H = k) = (1 - p) p^(k-1)`` with ``p = gamma^(1-alpha)``; discount ``beta = gamma^alpha``.
    """
    policy = _FrozenPolicy(policy)
    gamma = mdp.gamma
    p = gamma ** (1.0 - alpha)
    beta = gamma ** alpha
    trajs = trajectories or enumerate_trajectories(mdp, policy, depth)
    mean = 0.0
    second = 0.0
    for k in range(1, depth + 1):
        w_h = (1.0 - p) * p ** (k - 1)
        m_k, s_k = _moments_of(trajs[k - 1],
                               lambda s, a, ns: gpomdp_estimate(s, a, mdp, policy, beta, ns))
        mean = mean + w_h * m_k
        second += w_h * s_k
    psi_max, G2 = score_constants(policy)
    r_max = float(mdp.r_max)   # max |R(s, a, s')| for rewards on transitions

    def bound_sq(k):
        k = np.asarray(k, dtype=float)
        # sum_{t<k} beta^t and sum_{t<k} beta^t (t+1), in closed form for beta = 1
        t = np.arange(int(np.max(k)))
        c0 = np.cumsum(beta ** t)[k.astype(int) - 1]
        c1 = np.cumsum(beta ** t * (t + 1))[k.astype(int) - 1]
        sup = (r_max * psi_max * c1) ** 2
        exp = r_max ** 2 * G2 * c0 * c1
        return np.minimum(sup, exp)

    env = (r_max * psi_max) ** 2 / 4.0       # ||g||^2 <= (r psi k(k+1)/2)^2 <= env * (k+1)^4
    pmf = lambda k: (1.0 - p) * p ** (np.asarray(k, dtype=float) - 1)
    tail_second = _tail_sum(lambda k: pmf(k) * bound_sq(k), depth + 1, p, 4, env * 16.0)
    tail_mean = _tail_sum(lambda k: pmf(k) * np.sqrt(bound_sq(k)), depth + 1, p, 2,
                          r_max * psi_max * 2.0)
    return Reference(mean=np.asarray(mean), second_moment=second, tail_mass=p ** depth,
                     tail_mean_bound=tail_mean, tail_second_bound=tail_second)


def alpha_qpgt_reference(mdp, policy, alpha: float, depth: int, trajectories=None) -> Reference:
    """Partial moments of alpha-QPGT (eq. 13, Alg. 7) over ``H_1 + H_2 - 1 <= depth``, and bounds.

    ``H_1 - 1 ~ Geom(1 - gamma)``, ``H_2 - 1 ~ Geom(1 - p)``, ``p = gamma^(1-alpha)``, independent.
    """
    policy = _FrozenPolicy(policy)
    gamma = mdp.gamma
    p = gamma ** (1.0 - alpha)
    beta = gamma ** alpha
    trajs = trajectories or enumerate_trajectories(mdp, policy, depth)
    mean = 0.0
    second = 0.0
    for L in range(1, depth + 1):
        for s, a, ns, w in _batches(trajs[L - 1]):
            for h1 in range(1, L + 1):
                h2 = L - h1 + 1
                w_h = (1.0 - gamma) * gamma ** (h1 - 1) * (1.0 - p) * p ** (h2 - 1)
                g = qpgt_estimate(s, a, mdp, policy, h1, gamma, beta, ns)
                mean = mean + w_h * (w @ g)
                second += w_h * float(w @ np.einsum("nd,nd->n", g, g))
    psi_max, G2 = score_constants(policy)
    r_max = float(mdp.r_max)   # max |R(s, a, s')| for rewards on transitions
    scale = r_max ** 2 * G2 / (1.0 - gamma) ** 2

    def s_of(h2):
        h2 = np.asarray(h2, dtype=float)
        return h2 if beta == 1.0 else (1.0 - beta ** h2) / (1.0 - beta)

    def weight(h2):
        # P(H_2 = h2) P(H_1 > depth + 1 - h2), with P(H_1 > n) = gamma^n for n >= 0
        h2 = np.asarray(h2, dtype=float)
        n = np.maximum(depth + 1 - h2, 0.0)
        return (1.0 - p) * p ** (h2 - 1) * gamma ** n

    tail_second = _tail_sum(lambda h2: weight(h2) * scale * s_of(h2) ** 2, 1, p, 2, scale)
    tail_mean = _tail_sum(lambda h2: weight(h2) * np.sqrt(scale) * s_of(h2), 1, p, 1,
                          np.sqrt(scale))
    # P(H_1 + H_2 - 1 > depth)
    tail_mass = _tail_sum(lambda h2: weight(h2), 1, p, 0, 1.0)
    return Reference(mean=np.asarray(mean), second_moment=second, tail_mass=tail_mass,
                     tail_mean_bound=tail_mean, tail_second_bound=tail_second)
