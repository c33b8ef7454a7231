r"""How often a trajectory's score reaches each parameter: the exact law behind a testable mean.

A Monte Carlo mean of coordinate :math:`j` of an estimator is a sum over the trajectories whose
score terms :math:`\nabla_\theta \log\pi(a_t|s_t)` touch :math:`\theta_j`. When the exact expected
number of such trajectories in a sample, :math:`n\,v_j`, is small, the sample mean of that
coordinate is a compound-Poisson sum of a handful of (often large) terms: the central limit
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

The state values are mapped to coordinates by a union bound: :math:`v_j = \sum_s v_s\,
1[\exists a: \psi(s, a)_j \ne 0]`, an upper bound on the probability that the trajectory's
estimate has a nonzero coordinate :math:`j` (equal to it for the tabular softmax, where only
:math:`\theta_{s,\cdot}` is touched at state :math:`s`).
"""

from __future__ import annotations

import numpy as np

from tabular_mdps import FiniteMDP, LogLinearPolicy, resolvent
from tabular_mdps.evaluation import state_kernel

from .sampling import FixedHorizon, GeometricHorizon, TrajectoryRule, TwoPhaseGeometricHorizon

__all__ = ["state_score_visits", "expected_score_visits"]


def _discounted_visits(mdp: FiniteMDP, pi: np.ndarray, c: float) -> np.ndarray:
    """:math:`\\rho^\\top (I - c P_\\pi)^{-1}` by one transposed solve."""
    return np.asarray(resolvent(state_kernel(mdp, pi), c).solve(mdp.rho, transpose=True))


def _fixed_visits(mdp: FiniteMDP, pi: np.ndarray, horizon: int) -> np.ndarray:
    K = state_kernel(mdp, pi)
    mu, total = np.asarray(mdp.rho, dtype=np.float64), np.zeros(mdp.n_states)
    for _ in range(horizon):
        total += mu
        mu = np.asarray(K.T @ mu).ravel()
    return total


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
        if not isinstance(law, TwoPhaseGeometricHorizon):
            raise ValueError(f"a 'q' rule needs a two-phase horizon law, got {law!r}")
        q1 = float(law.q1)
        return q1 * _discounted_visits(mdp, pi, 1.0 - q1)
    if isinstance(law, FixedHorizon):
        return _fixed_visits(mdp, pi, law.horizon)
    if isinstance(law, GeometricHorizon):
        return _discounted_visits(mdp, pi, 1.0 - float(law.q))
    raise ValueError(f"no visit law for horizons {law!r}")


def expected_score_visits(estimator, mdp: FiniteMDP, policy: LogLinearPolicy) -> np.ndarray | None:
    """Upper bound per coordinate on P(the estimate's coordinate j is nonzero), shape (d,).

    None for an estimator without a trajectory rule. See the module notes for the laws.
    """
    rule_of = getattr(estimator, "rule", None)
    if rule_of is None:
        return None
    pi = np.asarray(policy.probs, dtype=np.float64)
    v = state_score_visits(rule_of(mdp), mdp, pi)
    touched = np.any(np.asarray(policy.scores) != 0.0, axis=1)      # (S, d)
    return np.asarray(touched.T.astype(np.float64) @ v)
