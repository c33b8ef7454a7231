"""Tests of mse_budget's one-pass GPOMDP statistics against the per-horizon exact moments.

``gpomdp_statistics_by_horizon`` reads every horizon of the grid from one recursion to the largest
(``gpomdp_moments_by_horizon``); the reference is what ``mse_budget`` did before, one
``gpomdp_moments`` call per horizon (``estimator_statistics``), each recursion started from scratch.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from tabular_mdps import FiniteMDP, LogLinearPolicy, SoftmaxPolicy, gridworld, policy_gradient, random_mdp
from upg_theory import checks
from upg_theory.exact_moments import rounding_horizon

# the module (``upg_theory.checks.mse_budget`` the attribute is the function of that name)
mb = importlib.import_module("upg_theory.checks.mse_budget")


def _transition_reward_mdp():
    base = random_mdp(5, 3, gamma=0.9, rng=4)
    R = np.random.default_rng(4).uniform(-1.0, 1.0, (5, 3, 5))
    return FiniteMDP(base.P, R, base.rho, base.gamma)


# dense and sparse kernels, rewards on transitions, a log-linear policy, and gamma = 0.99 whose
# grid reaches H = 800 (lag sums by FFT beyond 256 lags)
CASES = {
    "dense_s8a4_g0.95": lambda: (random_mdp(8, 4, gamma=0.95, rng=1), None),
    "gridworld_sparse": lambda: (gridworld(5, slip=0.1, gamma=0.95, sparse=True), None),
    "transition_rewards": lambda: (_transition_reward_mdp(), None),
    "log_linear": lambda: (random_mdp(6, 3, gamma=0.9, rng=5),
                           LogLinearPolicy(np.random.default_rng(6).standard_normal((6, 3, 4)),
                                           np.random.default_rng(7).standard_normal(4))),
    "garnet_g0.99": lambda: (random_mdp(30, 3, gamma=0.99, branching=3, rng=2), None),
}


def _case(name):
    mdp, pol = CASES[name]()
    if pol is None:
        pol = SoftmaxPolicy(np.random.default_rng(0).standard_normal((mdp.n_states, mdp.n_actions)))
    return mdp, pol


@pytest.mark.parametrize("name", sorted(CASES))
def test_one_pass_gpomdp_statistics_equal_per_horizon_moments(name):
    mdp, pol = _case(name)
    hs = mb.default_horizons(mdp.gamma)
    G = policy_gradient(mdp, pol)
    one_pass = mb.gpomdp_statistics_by_horizon(mdp, pol, hs, G)
    assert sorted(one_pass) == sorted(int(h) for h in hs)
    for h in hs:
        ref = mb.estimator_statistics(mdp, pol, "gpomdp", gradient=G, horizon=int(h))
        got = one_pass[int(h)]
        assert got["expected_length"] == ref["expected_length"] == float(h)
        # the same recursion with sums grouped differently (whole-table lag sums and products of
        # other shapes; FFT lag sums beyond 256 lags, error ~ eps log2 H): observed <= 4e-16
        # relative on the second moments, so 1e-12 fails only on a wrong horizon or recursion
        for key in ("second_moment", "variance"):
            assert got[key] == pytest.approx(ref[key], rel=1e-12, abs=1e-300)
        # bias_sq = ||E g - G||^2 is small at long horizons: an error eps ||E g|| in the mean moves
        # it by about 2 ||bias|| eps ||E g||, so the tolerance is relative to ||G||^2 (observed
        # 2.4e-13 relative to bias_sq itself at gamma = 0.99, H = 800)
        assert got["bias_sq"] == pytest.approx(ref["bias_sq"], rel=1e-9, abs=1e-13 * float(G @ G))


def test_one_pass_reads_horizons_beyond_the_rounding_horizon_at_it_with_their_own_length():
    mdp, pol = _case("dense_s8a4_g0.95")
    mdp = mdp.with_gamma(0.5)
    cap = rounding_horizon(0.5)
    one_pass = mb.gpomdp_statistics_by_horizon(mdp, pol, [3, cap, cap + 1, 10 ** 9])
    ref = mb.estimator_statistics(mdp, pol, "gpomdp", horizon=10 ** 9)   # capped the same way
    at_cap = {k: v for k, v in one_pass[cap].items() if k != "expected_length"}
    for h in (cap + 1, 10 ** 9):
        assert one_pass[h]["expected_length"] == float(h)
        assert {k: v for k, v in one_pass[h].items() if k != "expected_length"} == at_cap
    # as in the test above: the same numbers up to grouping of sums
    for key in ("bias_sq", "second_moment", "variance"):
        assert one_pass[10 ** 9][key] == pytest.approx(ref[key], rel=1e-12, abs=1e-300)


def test_one_pass_refuses_empty_or_non_positive_horizons():
    mdp, pol = _case("dense_s8a4_g0.95")
    for bad in ([], [0, 3], [-1]):
        with pytest.raises(ValueError, match="positive integers"):
            mb.gpomdp_statistics_by_horizon(mdp, pol, bad)


def _per_horizon_statistics(mdp, policy, horizons, gradient=None):
    """The former path: one exact ``gpomdp_moments`` per horizon."""
    return {int(h): mb.estimator_statistics(mdp, policy, "gpomdp", gradient=gradient, horizon=int(h))
            for h in horizons}


@pytest.mark.parametrize("name", ["dense_s8a4_g0.95", "gridworld_sparse", "garnet_g0.99"])
def test_mse_budget_with_one_pass_has_the_verdict_and_winners_of_per_horizon_moments(name, monkeypatch):
    mdp, pol = _case(name)
    budgets = [1e2, 1e3, 1e4, 1e5, 1e6]
    new = checks.mse_budget(mdp, pol, budgets)
    monkeypatch.setattr(mb, "gpomdp_statistics_by_horizon", _per_horizon_statistics)
    old = checks.mse_budget(mdp, pol, budgets)
    assert new.verdict == old.verdict
    assert new.detail == old.detail
    keys = ("budget", "gpomdp_best_horizon", "best_overall", "unbiased_beats_reference_gpomdp",
            "unbiased_beats_best_gpomdp")
    assert ([{k: e.get(k) for k in keys} for e in new.numbers["per_budget"]]
            == [{k: e.get(k) for k in keys} for e in old.numbers["per_budget"]])
    assert len(new.rows) == len(old.rows)
    for a, b in zip(new.rows, old.rows):
        assert (a["label"], a["budget"]) == (b["label"], b["budget"])
        # the MSE is bias_sq + variance * H / B: the tolerances of the first test carried through
        assert a["mse"] == pytest.approx(b["mse"], rel=1e-9, abs=1e-13 * new.numbers["grad_norm_sq"])
