"""The rewritten checks of the audit agree with an independent numerical computation.

* Q-PGT (Algorithm 4) is unbiased: its exact expectation, by truncated enumeration of H1 in numpy,
  equals the gradient of J by central finite differences -- and dropping the printed factor
  1/(1-gamma) is detected;
* the Q-hat of Algorithm 7 is unbiased for Q: seeded Monte Carlo of the printed sampler against Q
  from the Bellman equation, with a power check (discounting by gamma instead of gamma^alpha is
  rejected);
* the audit's findings for both are ``holds``.
"""

from __future__ import annotations

import numpy as np
import pytest

from proofs_check import run_all

R = np.array([[1.0, -0.5], [1.0 / 3.0, 2.0]])   # r(s, a) of the instance in proofs_check.lemmas12


def _policy(theta):
    e = np.exp(theta - theta.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def _j(theta, gamma):
    """J = V(s_0 = 0) with s_(t+1) = a_t: V = (I - gamma P_pi)^-1 r_pi, P_pi[s, s'] = pi(s'|s)."""
    pi = _policy(theta)
    return np.linalg.solve(np.eye(2) - gamma * pi, (pi * R).sum(axis=1))[0]


def _qpgt_mean(theta, gamma, factor):
    """E of Q(s, a) grad log pi(a|s) * factor at (s, a) = (s_(H1-1), a_(H1-1)), Pr(H1 - 1 = k) = (1-g) g^k."""
    pi = _policy(theta)
    V = np.linalg.solve(np.eye(2) - gamma * pi, (pi * R).sum(axis=1))
    Q = R + gamma * V[None, :]                      # action a leads to state a
    law, dist = np.zeros(2), np.array([1.0, 0.0])
    for k in range(4000):                           # gamma^4000 < 1e-180 at gamma = 0.9
        law += (1 - gamma) * gamma**k * dist
        dist = dist @ pi
    grad = np.zeros((2, 2))
    for s in range(2):
        for a in range(2):
            score = -pi[s].copy()
            score[a] += 1.0
            grad[s] += law[s] * pi[s, a] * Q[s, a] * score * factor
    return grad.ravel()


def test_qpgt_expectation_equals_the_finite_difference_gradient():
    gamma = 0.9
    theta = np.random.default_rng(3).normal(size=(2, 2))
    h = 1e-6
    fd = np.array([(_j(theta + h * e, gamma) - _j(theta - h * e, gamma)) / (2 * h)
                   for e in np.eye(4).reshape(4, 2, 2)])
    mean = _qpgt_mean(theta, gamma, 1 / (1 - gamma))
    # central differences: O(h^2) = 1e-12 truncation, O(eps/h) ~ 1e-10 rounding on values ~10
    assert np.abs(mean - fd).max() < 1e-8
    # power: the same computation without the printed 1/(1 - gamma) misses by a factor 10
    assert np.abs(_qpgt_mean(theta, gamma, 1.0) - fd).max() > 1e-2
    [f] = run_all(prefix="lemma1.qpgt_unbiased")
    assert f.status == "holds"


M = np.array([[1 / 3, 2 / 3], [3 / 4, 1 / 4]])   # the state-action chain of lemma2.qhat_unbiased
R_PAIR = np.array([1.0, -2.0])


def _qhat_samples(rng, n, gamma, alpha, disc):
    """n draws of Q-hat(s_0 = 0) = sum_(t < H2) disc^t r_t with H2 - 1 ~ Geom(1 - gamma^(1-alpha))."""
    h = rng.geometric(1 - gamma ** (1 - alpha), size=n)
    out = np.empty(n)
    for i in range(n):
        s, total = 0, 0.0
        for t in range(h[i]):
            total += disc**t * R_PAIR[s]
            s = rng.choice(2, p=M[s])
        out[i] = total
    return out


def test_qhat_is_unbiased_for_q_by_monte_carlo_and_a_wrong_discount_is_rejected():
    gamma, alpha, n = 0.8, 0.5, 20000
    q = np.linalg.solve(np.eye(2) - gamma * M, R_PAIR)[0]
    rng_ok, rng_bad = (np.random.default_rng(s) for s in np.random.SeedSequence(11).spawn(2))
    ok = _qhat_samples(rng_ok, n, gamma, alpha, gamma**alpha)
    bad = _qhat_samples(rng_bad, n, gamma, alpha, gamma)    # discounting by gamma: biased
    z_ok = (ok.mean() - q) / (ok.std(ddof=1) / np.sqrt(n))
    z_bad = (bad.mean() - q) / (bad.std(ddof=1) / np.sqrt(n))
    # two z-tests at |z| > 3.29 (two-sided 1e-3 each): family-wise error rate <= 2e-3; the biased
    # sampler's exact mean (I - gamma^(3/2) M)^-1 r = -0.36 is 0.64 above Q = -1, about 65 standard
    # errors at n = 20000, so the power check cannot miss
    assert abs(z_ok) < 3.29, z_ok
    assert abs(z_bad) > 3.29, z_bad
    [f] = run_all(prefix="lemma2.qhat_unbiased")
    assert f.status == "holds"


@pytest.mark.parametrize("finding_id", ["theorem8.part4.eq44", "corollary3.eq50"])
def test_rewritten_checks_hold_without_a_tautology(finding_id):
    [f] = run_all(prefix=finding_id)
    assert f.status == "holds"
    # eq. (44) is decided as an inequality on an instance, eq. (50) with K solved, not copied
    assert ("instance" in f.headline) if finding_id.endswith("eq44") else ("K solved by sympy" in f.method)
