r"""How often a trajectory's score reaches each parameter: the exact law behind a testable mean.

A Monte Carlo mean of coordinate :math:`j` of an estimator is driven by the trajectories whose
score terms :math:`\nabla_\theta \log\pi(a_t|s_t)` give :math:`\theta_j` one of its rare values
(e.g. the action of probability 7e-5 at a state visited by every trajectory). When the exact
expected number of such draws in a sample, :math:`n\,v_j`, is small, the sample mean of that
coordinate rests on a handful of (often large) terms: the central limit
theorem behind a z-test does not hold, and the sample's own standard error is too small exactly
when the rare terms are missing. :func:`expected_score_visits` gives :math:`v_j` from the exact
state law, independently of any sample, so that a sampler that never visits a state it should visit
is still caught (its coordinates stay tested).

For the horizon laws of the estimators (Algorithms 2-7 and eqs. 6-8):

* fixed horizon ``H`` (REINFORCE, GPOMDP, PGT): :math:`v = \sum_{t<H} \mu_t`, with
  :math:`\mu_t = \rho^\top P_\pi^t`;
* ``H - 1 ~ Geom(q)`` with a score at every step (UGPOMDP, alpha-UGPOMDP):
  :math:`v = \sum_t (1-q)^t \mu_t = \rho^\top (I - (1-q) P_\pi)^{-1}`;
* two phases, a single score at :math:`\tau = H_1 - 1` (Q-PGT, alpha-QPGT, RPG):
  :math:`P(s_\tau = s) = q_1\, \rho^\top (I - (1-q_1) P_\pi)^{-1}` (the discounted visitation).

The state values are mapped to coordinates through the score's own law at each state: at state
:math:`s` coordinate :math:`j` receives :math:`\psi(s, a)_j` with probability :math:`\pi(a|s)`.
What the central limit theorem needs is enough draws of the *minority* values: with
:math:`m_{s,j} = 1 - \max_x \pi(\{a: \psi(s,a)_j = x\}|s)` (for the tabular softmax
:math:`\min(\pi(a|s), 1 - \pi(a|s))` at :math:`j = (s, a)`: the rare event is drawing
:math:`a` itself when :math:`\pi(a|s) \approx 0`), the expected number of such draws per
trajectory is at most :math:`v_j = \sum_s v_s\, m_{s,j}`. A coordinate whose score is constant at
a state (then zero, as :math:`E_\pi \psi = 0`) gets nothing from that state.
"""

from __future__ import annotations

import numpy as np

from tabular_mdps import FiniteMDP, LogLinearPolicy, resolvent
from tabular_mdps.evaluation import state_kernel

from .sampling import (DiscreteHorizon, FixedHorizon, GeometricHorizon, TrajectoryRule,
                       TwoPhaseGeometricHorizon, TwoPhaseHorizon)

__all__ = ["state_score_visits", "minority_mass", "expected_score_visits"]


def _discounted_visits(mdp: FiniteMDP, pi: np.ndarray, c: float) -> np.ndarray:
    """:math:`\\rho^\\top (I - c P_\\pi)^{-1}` by one transposed solve."""
    return np.asarray(resolvent(state_kernel(mdp, pi), c).solve(mdp.rho, transpose=True))


def state_score_visits(rule: TrajectoryRule, mdp: FiniteMDP, pi: np.ndarray) -> np.ndarray:
    """Exact expected number of score terms at each state per trajectory, shape (S,).

    Parameters
    ----------
    rule : TrajectoryRule
        The estimator's trajectory rule (``estimator.rule(mdp)``).
    mdp : FiniteMDP
    pi : ndarray, shape (S, A)
        Action probabilities of the policy.
    """
    law = rule.horizons
    if rule.kind == "q":
        if not isinstance(law, (TwoPhaseGeometricHorizon, TwoPhaseHorizon)):
            raise ValueError(f"a 'q' rule needs a two-phase horizon law, got {law!r}")
        return _start_visits(mdp, pi, law.first)
    if isinstance(law, GeometricHorizon):
        return _discounted_visits(mdp, pi, 1.0 - float(law.q))
    if isinstance(law, (FixedHorizon, DiscreteHorizon)):
        return _survival_visits(mdp, pi, np.asarray(law.survival(), dtype=np.float64))
    raise ValueError(f"no visit law for horizons {law!r}")


def _survival_visits(mdp: FiniteMDP, pi: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``sum_t weights[t] mu_t``: ``weights = P(L > t)`` gives the visits of a finite law."""
    K = state_kernel(mdp, pi)
    mu, total = np.asarray(mdp.rho, dtype=np.float64), np.zeros(mdp.n_states)
    for t, w in enumerate(weights):
        total += w * mu
        if t + 1 < weights.shape[0]:
            mu = np.asarray(K.T @ mu).ravel()
    return total


def _start_visits(mdp: FiniteMDP, pi: np.ndarray, first) -> np.ndarray:
    """The law of the state at ``tau = H_1 - 1`` (one score term, Algorithms 4 and 7)."""
    if isinstance(first, GeometricHorizon):
        q1 = float(first.q)
        return q1 * _discounted_visits(mdp, pi, 1.0 - q1)
    surv = np.asarray(first.survival(), dtype=np.float64)
    return _survival_visits(mdp, pi, surv - np.append(surv[1:], 0.0))


def minority_mass(pi: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """``m[s, j] = 1 - max_x pi({a: psi(s, a)_j = x} | s)``, shape (S, d) (see the module notes).

    Score values within 1e-12 relative (1e-15 absolute) count as equal: a rounding difference is
    not a distinct outcome.
    """
    S, A, d = scores.shape
    m = np.empty((S, d))
    for s in range(S):
        psi = scores[s]                                            # (A, d)
        same = np.isclose(psi[:, None, :], psi[None, :, :], rtol=1e-12, atol=1e-15)   # (A, A, d)
        mass = np.einsum("abj,b->aj", same, pi[s])                 # pi of the value of each a
        m[s] = np.clip(1.0 - mass.max(axis=0), 0.0, 1.0)
    return m


def expected_score_visits(estimator, mdp: FiniteMDP, policy: LogLinearPolicy) -> np.ndarray | None:
    """Expected minority-value score draws per trajectory for each coordinate, shape (d,).

    None for an estimator without a trajectory rule. See the module notes for the laws.
    """
    rule_of = getattr(estimator, "rule", None)
    if rule_of is None:
        return None
    pi = np.asarray(policy.probs, dtype=np.float64)
    v = state_score_visits(rule_of(mdp), mdp, pi)
    return np.asarray(v @ minority_mass(pi, np.asarray(policy.scores, dtype=np.float64)))
