"""The convergence check and PG runs do no exact work per iterate beyond one evaluation (J and
the gradient) and the batch: theta0 is evaluated once for a whole convergence suite."""

from __future__ import annotations

import numpy as np

import tabular_mdps
from tabular_mdps import SoftmaxPolicy, random_mdp
from upg_theory.checks import convergence, pg
from upg_theory.checks._exact import exact_moments
from upg_theory.checks.bound_check import make_estimator


def _counting(monkeypatch):
    """Count the PolicyEvaluations the PG runs build."""
    calls = []

    class Counting(tabular_mdps.PolicyEvaluation):
        def __init__(self, mdp, pol):
            calls.append(np.array(pol.theta))
            super().__init__(mdp, pol)

    monkeypatch.setattr(pg, "PolicyEvaluation", Counting)
    return calls


def test_convergence_suite_evaluates_theta0_once_and_each_later_iterate_once(monkeypatch):
    mdp = random_mdp(4, 2, gamma=0.8, rng=1)
    theta0 = np.random.default_rng(0).standard_normal((4, 2))
    calls = _counting(monkeypatch)
    K, R = 3, 2
    configs = convergence.UNBIASED_CONFIGS[:2]
    res = convergence.convergence_suite(mdp, theta0, configs, rng=0, K=K, R=R, m=2)
    at_theta0 = sum(np.array_equal(np.ravel(t), theta0.ravel()) for t in calls)
    assert at_theta0 == 1
    # every run of both series (the estimator and GPOMDP, same K under batch matching) evaluates
    # its K later iterates once each
    assert len(calls) == 1 + len(configs) * 2 * R * K
    assert res.verdict in ("holds", "violated", "inconclusive")


def test_runs_from_a_shared_start_equal_runs_that_evaluate_it():
    mdp = random_mdp(5, 3, gamma=0.9, rng=2)
    theta0 = np.random.default_rng(3).standard_normal((5, 3))
    start = pg.exact_point(mdp, SoftmaxPolicy(theta0))
    a = pg.run_pg_many(mdp, theta0, "ugpomdp", 0.05, 4, m=2, R=2, rng=7)
    b = pg.run_pg_many(mdp, theta0, "ugpomdp", 0.05, 4, m=2, R=2, rng=7, start=start)
    for x, y in zip(a, b):   # bit for bit: the same evaluation, computed once
        assert np.array_equal(x.J, y.J) and np.array_equal(x.grad_norm_sq, y.grad_norm_sq)
        assert np.array_equal(x.theta_final, y.theta_final)


def test_expected_length_from_the_horizon_law_equals_the_exact_moments():
    mdp = random_mdp(4, 3, gamma=0.8, rng=0)
    theta0 = np.random.default_rng(1).standard_normal((4, 3))
    for name, alpha in convergence.UNBIASED_CONFIGS:
        est = make_estimator(name, alpha)
        law = convergence._expected_length(est, name, mdp, theta0, alpha)
        exact = exact_moments(name, mdp, SoftmaxPolicy(theta0), alpha).expected_length
        assert law == exact     # the same closed form: equal to the last bit on this MDP
