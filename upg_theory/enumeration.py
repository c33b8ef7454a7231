r"""Exact moments of *any* function of a trajectory, by enumerating every trajectory (small MDPs).

The oracle of last resort: for an estimate :math:`g = f(\text{path})` -- importance-weighted,
clipped, anything a :class:`~upg_theory.sampling.Path` determines -- and a horizon law,

.. math:: E[g] = \sum_{\text{paths}} P(\text{path})\, f(\text{path}), \qquad
          E\|g\|^2 = \sum_{\text{paths}} P(\text{path})\, \|f(\text{path})\|^2,

summed over every trajectory of positive probability up to a length ``L_max``. A finite-support
law is enumerated whole (exact to rounding). For an unbounded law (geometric) ``L_max`` is the
smallest length whose neglected tail is below ``tol``: the tail mass :math:`P(L > L_{max})`, or,
given a bound ``B(l) >= ||f(path)||`` on paths of length ``l``, the neglected parts
:math:`\sum_{l>L_{max}} P(L=l) B(l)` of the mean and :math:`\sum_{l>L_{max}} P(L=l) B(l)^2` of
the second moment, which are then reported as rigorous error bounds.

Paths are enumerated depth first, sharing prefixes: a trajectory of ``l`` pairs is evaluated once
for every horizon (pair of horizons, for two-phase laws) that gives length ``l``. With rewards on
transitions the next state after the last pair is enumerated too (it sets the last reward).
The number of evaluations is counted before any is made, and more than ``max_paths``
(default :data:`MAX_PATHS`) is refused with the count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tabular_mdps import FiniteMDP, LogLinearPolicy, policy_gradient
from tabular_mdps.evaluation import check_compatible

from .sampling import (DiscreteHorizon, FixedHorizon, GeometricHorizon, HorizonLaw, Path,
                       TwoPhaseGeometricHorizon, TwoPhaseHorizon)

__all__ = ["enumerate_moments", "EnumeratedMoments", "MAX_PATHS", "length_distribution"]

#: Default cap on the number of (path, horizon) evaluations: the enumeration's own cost is about
#: 12 microseconds per evaluation (measured with a constant function on a 2-state MDP), so about
#: 25 s at the cap, plus the user's function's own time (Algorithm 2 in Python: ~70 us a path).
MAX_PATHS = 2_000_000

#: Lengths beyond this are never enumerated (the tail of an unbounded law must vanish before it).
MAX_LENGTH = 100_000


def _phase_pmf(law: HorizonLaw, n: int) -> np.ndarray:
    """``P(H = h)`` for ``h = 1..n`` of a one-phase law (zeros past a finite support)."""
    if isinstance(law, GeometricHorizon):
        h = np.arange(n)
        return law.q * np.exp(h * math.log1p(-law.q)) if law.q < 1 else (h == 0).astype(float)
    if isinstance(law, (FixedHorizon, DiscreteHorizon)):
        surv = np.asarray(law.survival(), dtype=float)
        pmf = surv - np.append(surv[1:], 0.0)
        out = np.zeros(n)
        out[:min(n, pmf.shape[0])] = pmf[:n]
        return out
    raise NotImplementedError(f"enumeration needs a geometric or finite-support law, got {law!r}")


def _support(law: HorizonLaw) -> int | None:
    return None if isinstance(law, GeometricHorizon) else int(law.max_horizon)


def _phases(law: HorizonLaw):
    if isinstance(law, (TwoPhaseHorizon, TwoPhaseGeometricHorizon)):
        return law.first, law.second
    if law.n_phases != 1:
        raise NotImplementedError(f"enumeration needs a one- or two-phase law, got {law!r}")
    return (law,)


def length_distribution(horizons: HorizonLaw, n: int) -> np.ndarray:
    """``table[l-1, h1-1] = P(L = l, H_1 = h1)`` for ``l <= n`` (one column for one phase)."""
    ph = _phases(horizons)
    if len(ph) == 1:
        return _phase_pmf(ph[0], n)[:, None]
    p1, p2 = _phase_pmf(ph[0], n), _phase_pmf(ph[1], n)
    table = np.zeros((n, n))
    for h1 in range(1, n + 1):                 # L = h1 + h2 - 1
        table[h1 - 1:, h1 - 1] = p1[h1 - 1] * p2[:n - h1 + 1]
    return table


def _max_length(horizons, tol: float, bound) -> tuple[int, float, float | None, float | None]:
    """``(L_max, tail mass, mean error bound, second-moment error bound)`` (module doc)."""
    sup = [_support(p) for p in _phases(horizons)]
    if all(s is not None for s in sup):
        return sum(sup) - len(sup) + 1, 0.0, 0.0, 0.0
    n = 64
    while True:
        p_len = length_distribution(horizons, n).sum(axis=1)
        if 1.0 - p_len.sum() <= 1e-300 or n >= MAX_LENGTH:
            break
        n *= 2
    lengths = np.arange(1, n + 1)
    B = np.ones(n) if bound is None else np.array([float(bound(int(l))) for l in lengths])
    if np.any(~np.isfinite(B)) or np.any(B < 0):
        raise ValueError("bound(l) must be a finite, non-negative number for every length l")
    w1, w2 = p_len * B, p_len * B * B
    crit = np.maximum(w1, w2)
    tails = np.cumsum(crit[::-1])[::-1]        # tails[l-1] = sum_{l' >= l}
    ok = np.flatnonzero(np.append(tails[1:], 0.0) <= tol)
    L = int(lengths[ok[0]]) if ok.size else n
    tail_mass = max(0.0, 1.0 - float(p_len[:L].sum()))
    if bound is None:
        return L, tail_mass, None, None
    return L, tail_mass, float(w1[L:].sum()), float(w2[L:].sum())


@dataclass(frozen=True)
class EnumeratedMoments:
    """Moments by enumeration, with what the truncation neglects.

    Attributes
    ----------
    mean, second_moment, expected_length, gradient
        As in :class:`upg_theory.exact_moments.Moments` (``expected_length`` from the law, exact).
    n_paths : int
        Number of (path, horizon) evaluations made.
    max_length : int
        Longest trajectory enumerated.
    tail_mass : float
        ``P(L > max_length)`` (0 for a finite-support law).
    mean_error_bound, second_moment_error_bound : float or None
        Rigorous bounds on what the neglected tail contributes to ``||E g||`` and ``E||g||^2``
        (given ``bound``); None when no bound on the function was given.
    """

    mean: np.ndarray
    second_moment: float
    expected_length: float
    gradient: np.ndarray
    n_paths: int
    max_length: int
    tail_mass: float
    mean_error_bound: float | None
    second_moment_error_bound: float | None

    @property
    def bias(self) -> np.ndarray:
        """``E[g] - grad J``."""
        return self.mean - self.gradient

    @property
    def variance(self) -> float:
        return max(float(self.second_moment - self.mean @ self.mean), 0.0)


class _Tree:
    """The trajectory tree: children of a pair (next state, next action) with probabilities."""

    def __init__(self, mdp: FiniteMDP, policy):
        S, A = mdp.n_states, mdp.n_actions
        P = mdp.P_matrix.toarray() if mdp.is_sparse else np.asarray(mdp.P_matrix)
        pi = np.asarray(policy.probs, dtype=float)
        self.A, self.pi, self.P = A, pi, P
        self.R = None if mdp.R is None else (
            mdp.R.toarray() if mdp.is_sparse else np.asarray(mdp.R).reshape(S * A, S))
        self.r = np.asarray(mdp.r, dtype=float).ravel()
        self.next_states = [np.flatnonzero(P[x] > 0) for x in range(S * A)]
        self.actions = [np.flatnonzero(pi[s] > 0) for s in range(S)]
        rho = np.asarray(mdp.rho, dtype=float)
        self.starts = [(s * A + a, rho[s] * pi[s, a]) for s in np.flatnonzero(rho > 0)
                       for a in self.actions[s]]

    def count(self, L: int, per_length: np.ndarray) -> int:
        """Evaluations needed: paths of each length times the horizons giving that length."""
        S, A = self.pi.shape
        c = np.zeros(S * A)
        for x, _ in self.starts:
            c[x] = 1.0
        total = 0.0
        for l in range(1, L + 1):
            leaves = sum(c[x] * len(self.next_states[x]) for x in np.flatnonzero(c)) \
                if self.R is not None else c.sum()
            total += leaves * per_length[l - 1]
            if total > 1e18:
                return int(1e18)
            nxt = np.zeros(S * A)
            for x in np.flatnonzero(c):
                for s2 in self.next_states[x]:
                    nxt[s2 * A + self.actions[s2]] += c[x]
            c = nxt
        return int(total)


def _evaluate(tree, estimate, policy, xs, rews, l, probs_len, acc):
    """Add every horizon of length ``l`` of the path ``xs[:l]`` to the accumulators."""
    splits = acc["splits"][l - 1]
    if not splits:
        return
    x = np.array(xs[:l])
    states, actions = np.divmod(x, tree.A)
    rewards = np.array(rews[:l], dtype=float)
    one_phase = probs_len.shape[1] == 1
    for h1, prob in splits:
        w = acc["p"] * prob
        hz = (l,) if one_phase else (h1 + 1, l - h1)
        g = np.asarray(estimate(Path(states=states, actions=actions, rewards=rewards,
                                     horizons=hz), policy), dtype=float).ravel()
        if acc["mean"] is None:
            acc["mean"] = np.zeros_like(g)
        acc["mean"] += w * g
        acc["second"] += w * float(g @ g)
        acc["n"] += 1


def _with_fixed_scores(policy):
    """A copy of ``policy`` (same class) whose ``scores`` array is computed once, read-only.

    The estimate is called once per path; the literal algorithms read ``policy.scores``, which a
    :class:`~tabular_mdps.SoftmaxPolicy` otherwise builds anew, (S, A, S*A), on every access.
    """
    scores = np.asarray(policy.scores)
    scores.setflags(write=False)
    cls = type(policy)
    fixed = type(cls.__name__, (cls,), {"scores": property(lambda self: scores),
                                        "__doc__": cls.__doc__})
    out = object.__new__(fixed)
    out.__dict__.update(policy.__dict__)
    return out


def _walk(tree, estimate, policy, L: int, probs_len) -> dict:
    """Depth-first enumeration of every path of at most ``L`` pairs (explicit stack).

    A stack entry ``(t, x, p, r)`` is the pair ``x`` at step ``t`` reached with probability ``p``,
    ``r`` being the reward of step ``t - 1`` (set by the next state it led to).
    """
    acc = {"mean": None, "second": 0.0, "n": 0, "p": 1.0,
           "splits": [[(int(h1), float(row[h1])) for h1 in np.flatnonzero(row > 0)]
                      for row in probs_len]}
    xs, rews = [0] * L, [0.0] * L
    stack = [(0, x, p, 0.0) for x, p in reversed(tree.starts)]
    while stack:
        t, x, p, r_prev = stack.pop()
        xs[t] = x
        if t:
            rews[t - 1] = r_prev
        nexts = tree.next_states[x]
        if tree.R is None:
            rews[t] = tree.r[x]
            acc["p"] = p
            _evaluate(tree, estimate, policy, xs, rews, t + 1, probs_len, acc)
        else:
            for s2 in nexts:
                rews[t] = tree.R[x, s2]
                acc["p"] = p * tree.P[x, s2]
                _evaluate(tree, estimate, policy, xs, rews, t + 1, probs_len, acc)
        if t + 1 >= L:
            continue
        children = []
        for s2 in nexts:
            q = p * tree.P[x, s2]
            r_t = tree.r[x] if tree.R is None else tree.R[x, s2]
            children += [(t + 1, s2 * tree.A + a2, q * tree.pi[s2, a2], r_t)
                         for a2 in tree.actions[s2]]
        stack.extend(reversed(children))
    return acc


def enumerate_moments(mdp: FiniteMDP, policy: LogLinearPolicy, estimate, horizons: HorizonLaw,
                      tol: float = 1e-12, *, bound=None, max_paths: int = MAX_PATHS
                      ) -> EnumeratedMoments:
    """Exact mean and ``E||g||^2`` of ``g = estimate(path, policy)`` by enumerating trajectories.

    Parameters
    ----------
    mdp : FiniteMDP
        Small: every trajectory of positive probability up to ``max_length`` is visited.
    policy : SoftmaxPolicy or LogLinearPolicy
    estimate : callable ``(path, policy) -> array (d,)``
        Any function of a recorded :class:`~upg_theory.sampling.Path` (its ``horizons`` are
        ``(H,)`` or ``(H1, H2)`` as the sampler records them). It receives a copy of ``policy``
        of the same class whose ``scores`` are computed once.
    horizons : HorizonLaw
        One-phase (geometric, fixed, discrete) or two-phase law of such laws.
    tol : float
        Largest neglected tail (module doc): the tail mass, or with ``bound`` the neglected part
        of the mean and of the second moment.
    bound : float or callable ``l -> float``, optional
        An upper bound on ``||estimate(path)||`` for paths of ``l`` pairs; makes the reported
        error bounds rigorous.
    max_paths : int
        Refuse, before enumerating, when more evaluations would be needed.

    Returns
    -------
    EnumeratedMoments

    Raises
    ------
    ValueError
        When more than ``max_paths`` evaluations would be needed (the count is given).
    """
    check_compatible(mdp, policy)
    if not (0.0 < float(tol) < 1.0):
        raise ValueError(f"tol is {tol!r}, expected 0 < tol < 1")
    bnd = bound if bound is None or callable(bound) else (lambda l, c=float(bound): c)
    L, tail, e1, e2 = _max_length(horizons, float(tol), bnd)
    probs_len = length_distribution(horizons, L)
    tree = _Tree(mdp, policy)
    need = tree.count(L, (probs_len > 0).sum(axis=1))
    if need > max_paths:
        raise ValueError(f"enumeration needs {need:.3g} path evaluations up to length {L}, above "
                         f"max_paths = {max_paths}; use a smaller MDP, a larger tol or Monte Carlo")
    acc = _walk(tree, estimate, _with_fixed_scores(policy), L, probs_len)
    d = policy.n_params
    mean = acc["mean"] if acc["mean"] is not None else np.zeros(d)
    return EnumeratedMoments(mean=mean, second_moment=float(acc["second"]),
                             expected_length=float(horizons.mean_length()),
                             gradient=policy_gradient(mdp, policy), n_paths=int(acc["n"]),
                             max_length=L, tail_mass=tail, mean_error_bound=e1,
                             second_moment_error_bound=e2)
