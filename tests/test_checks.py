"""Tests of upg_theory.checks: each check's verdict on instances where the answer is known.

Expected values are computed here independently of the code under test: hand derivations for
one-state MDPs with constant rewards (summed as plain series), full trajectory enumeration
(``tests/brute_force.py``), enumeration of all deterministic policies for J*, and explicit loops.
Every check is also run against a deliberately wrong bound (nu/10, L/100, rhs/100, nu/2) and must
report it violated (power checks).  Monte Carlo parts are seeded; their family-wise error rates
are stated where they are used.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import brute_force as bf
from tabular_mdps import (FiniteMDP, SoftmaxPolicy, els_constants, evaluate, load_mdp, load_theta,
                          policy_gradient, random_mdp)
from upg_theory import checks
from upg_theory import exact_moments as em
from upg_theory.checks.instances import single_state_mdp

# ----------------------------------------------------------------------------------- helpers


def _series_sum(term, n_terms=20000):
    """Plain float sum of ``term(k)`` for k = 0..n_terms-1 (geometric tails below 1e-40 here)."""
    k = np.arange(n_terms, dtype=np.float64)
    return float(np.sum(term(k)))


def _hand_ugpomdp_single_state(gamma, G2, c):
    """E||g||^2 of UGPOMDP on one state with constant reward c.

    g = c sum_{t'<H} (H - t') psi_{t'} with i.i.d. centred scores (E||psi||^2 = G2) independent
    of H, so E||g||^2 = c^2 G2 E[sum_{j=1}^H j^2] = c^2 G2 sum_{j>=1} j^2 P(H >= j), and
    P(H >= j) = gamma^(j-1) for H - 1 ~ Geom(1 - gamma).
    """
    return c * c * G2 * _series_sum(lambda k: (k + 1) ** 2 * gamma ** k)


def _hand_qpgt_single_state(gamma, G2, c):
    """E||g||^2 of Q-PGT on one state with constant reward c: Q-hat = c H_2, so
    E||g||^2 = G2 c^2 E[H_2^2] / (1-gamma)^2 with P(H_2 = k+1) = (1-gamma) gamma^k."""
    return G2 * c * c * _series_sum(lambda k: (1 - gamma) * gamma ** k * (k + 1) ** 2) / (1 - gamma) ** 2


def _best_deterministic_J(mdp):
    """J* by enumerating all A^S deterministic policies (exact solves, no LP)."""
    S, A = mdp.n_states, mdp.n_actions
    P = np.asarray(mdp.P)
    best = -np.inf
    for pol in itertools.product(range(A), repeat=S):
        idx = np.arange(S), np.array(pol)
        V = np.linalg.solve(np.eye(S) - mdp.gamma * P[idx], mdp.r[idx])
        best = max(best, float(mdp.rho @ V))
    return best


@pytest.fixture(scope="module")
def small_mdp():
    return random_mdp(2, 2, gamma=0.5, rng=3)


# ----------------------------------------------------------------------------------- result


def test_check_result_to_dict_is_strict_json():
    res = checks.CheckResult(name="x", inputs={"a": np.float64(1.0)},
                             numbers={"v": np.arange(3), "inf": float("inf"), "b": np.bool_(True)},
                             verdict=checks.HOLDS, rows=[{"k": np.int64(2)}])
    text = json.dumps(res.to_dict(), allow_nan=False)  # raises on NaN/inf or numpy types
    back = json.loads(text)
    assert back["numbers"]["v"] == [0, 1, 2] and back["numbers"]["inf"] == "inf"
    assert back["rows"] == [{"k": 2}] and back["verdict"] == "holds"


def test_check_result_rejects_unknown_verdict():
    with pytest.raises(ValueError, match="verdict"):
        checks.CheckResult(name="x", inputs={}, numbers={}, verdict="fine")


def test_combine_verdicts_reports_the_worst():
    assert checks.combine_verdicts(["holds", "inconclusive", "holds"]) == "inconclusive"
    assert checks.combine_verdicts(["holds", "violated", "mc_disagrees"]) == "violated"
    assert checks.combine_verdicts(["no_counterexample", "counterexample"]) == "counterexample"
    assert checks.combine_verdicts([]) == "not_applicable"


# ------------------------------------------------------------------ check 1: eq. (29) bounds


def test_theorem8_exact_second_moments_below_nu_on_default_suite():
    instances = checks.default_instances(rng=0)
    res = checks.second_moment_suite(instances)
    assert res.verdict == checks.HOLDS, res.detail
    # 1e-9: the exact moments are accurate to ~1e-12 relative (see bound_check.DEFAULT_RTOL) and
    # several instances attain a bound exactly
    assert max(r["ratio"] for r in res.rows) <= 1.0 + 1e-9
    # the suite covers what the claim is about: near-deterministic policies, gamma up to 0.99,
    # every geometric-horizon estimator and the whole alpha grid
    assert max(i.describe()["logit_range"] for i in instances) > 10.0
    assert max(r["gamma"] for r in res.rows) == 0.99
    assert {r["estimator"] for r in res.rows} == set(checks.GEOMETRIC_ESTIMATORS)
    assert {r["alpha"] for r in res.rows if r["estimator"] == "alpha_qpgt"} == set(checks.DEFAULT_ALPHAS)


def test_theorem8_monte_carlo_intervals_cover_exact_values():
    # Family-wise error 1e-3 over all intervals of the suite (Bonferroni inside the suite), so a
    # correct sampler fails this test with probability <= 1e-3 (normal approximation); seeded.
    instances = [inst for inst in checks.default_instances(rng=1) if inst.mdp.gamma <= 0.5][:4]
    res = checks.second_moment_suite(instances, n_mc=4000, rng=7, fwer=1e-3, mc_max_length=10.0)
    mc_rows = [r for r in res.rows if "mc_covers_exact" in r]
    assert len(mc_rows) >= 10
    assert all(r["mc_covers_exact"] for r in mc_rows)
    assert res.verdict == checks.HOLDS
    assert all(r["mc_verdict"] != checks.VIOLATED for r in mc_rows)
    # Bonferroni level 1 - fwer / n_intervals; default approx rel 1e-6 is far below the 1e-3/n step
    assert res.numbers["interval_level"] == pytest.approx(1.0 - 1e-3 / len(mc_rows))
    # Power: the same intervals are narrow enough to reject a second moment wrong by a factor 2
    # (seeded run; the widest interval observed is [0.59, 1.91] times the exact value)
    assert all(0.5 * r["exact_second_moment"] < r["ci_low"] and r["ci_high"] < 2.0 * r["exact_second_moment"]
               for r in mc_rows)


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.9])
def test_ugpomdp_second_moment_on_single_state_matches_hand_computation(gamma):
    A = 3
    mdp, pol = single_state_mdp(A, gamma, r=0.7), SoftmaxPolicy(np.zeros((1, A)))
    res = checks.second_moment_check(mdp, pol, "ugpomdp")
    G2 = 1.0 - 1.0 / A          # uniform policy: E||e_a - pi||^2 = 1 - 1/A
    hand = _hand_ugpomdp_single_state(gamma, G2, 0.7)
    # 1e-12: both sides are sums of positive terms of size <= 1e3 (no cancellation)
    assert res.numbers["exact_second_moment"] == pytest.approx(hand, rel=1e-12)
    # nu = 3 G2 r^2 / (1-gamma)^3 (eq. 29): a few correctly rounded operations, 1e-14
    assert res.numbers["nu"] == pytest.approx(3.0 * G2 * 0.49 / (1 - gamma) ** 3, rel=1e-14)
    # sum_k (k+1)^2 g^k = (1+g)/(1-g)^3, so the ratio is (1+g)/3 by hand; 1e-12 as for E||g||^2
    assert res.numbers["ratio"] == pytest.approx((1 + gamma) / 3, rel=1e-12)
    assert res.verdict == checks.HOLDS


def test_second_moment_check_reports_bound_over_10_as_violated():
    # Q-PGT on one state with a constant reward attains the unrelaxed bound; ratio to the printed
    # nu is (1+gamma)/2 = 0.75, so nu/10 is exceeded by the exact value and, with n = 20000, by
    # the whole Monte Carlo interval (its half-width is a few percent of the estimate).
    mdp, pol = single_state_mdp(2, 0.5), SoftmaxPolicy(np.zeros((1, 2)))
    hand = _hand_qpgt_single_state(0.5, 0.5, 1.0)
    ok = checks.second_moment_check(mdp, pol, "qpgt", n_mc=20000, rng=0)
    assert ok.verdict == checks.HOLDS
    assert ok.numbers["exact_second_moment"] == pytest.approx(hand, rel=1e-12)  # sum of positive terms
    bad = checks.second_moment_check(mdp, pol, "qpgt", n_mc=20000, rng=0, bound_scale=0.1)
    assert bad.verdict == checks.VIOLATED
    assert bad.numbers["exact_verdict"] == checks.VIOLATED
    assert bad.numbers["mc_verdict"] == checks.VIOLATED


def test_second_moment_check_rare_actions_give_inconclusive_not_mc_disagrees():
    # action probability ~ 2e-9: 2000 draws see the rare action with probability ~4e-6, whose
    # contribution dominates E||g||^2; the check must not blame the sampler
    mdp, pol = single_state_mdp(2, 0.0, r=[[1.0, -1.0]]), SoftmaxPolicy(np.array([[10.0, -10.0]]))
    res = checks.second_moment_check(mdp, pol, "ugpomdp", n_mc=2000, rng=0)
    assert res.numbers["mc_reliable"] is False
    assert res.verdict in (checks.HOLDS, checks.INCONCLUSIVE)


def test_second_moment_check_rejects_bad_alpha_and_estimator():
    mdp, pol = single_state_mdp(2, 0.5), SoftmaxPolicy(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="alpha"):
        checks.second_moment_check(mdp, pol, "alpha_ugpomdp", alpha=1.0)
    with pytest.raises(ValueError, match="estimator"):
        checks.second_moment_check(mdp, pol, "gpomdp")
    with pytest.raises(ValueError, match="bound_scale"):
        checks.second_moment_check(mdp, pol, "ugpomdp", bound_scale=0.0)


# ------------------------------------------------------------------ check 2: tightness


def test_tightness_search_reaches_hand_computed_single_state_ratio():
    gamma = 0.9
    res = checks.tightness_search("ugpomdp", gammas=(gamma,), budget_seconds=1.0, rng=0,
                                  sizes=((1, 2), (2, 2)))
    # independent lower bound: one state, constant reward (hand computation above)
    lower = _hand_ugpomdp_single_state(gamma, 0.5, 1.0) / (3.0 * 0.5 / (1 - gamma) ** 3)
    # series of 20000 positive terms vs the closed form (1+g)/3: summation rounding ~1e-13
    assert lower == pytest.approx((1 + gamma) / 3, rel=1e-12)
    # the search evaluates the same instance with exact solves (~1e-13 relative): slack 1e-12
    assert res.numbers["max_ratio"] >= lower * (1 - 1e-12)
    assert res.numbers["max_ratio"] <= 1.0
    assert res.verdict == checks.NO_COUNTEREXAMPLE


def test_tightness_numerical_search_runs_and_respects_bounds():
    # one local optimisation (generous time limit, so the count is deterministic)
    res = checks.tightness_search("qpgt", gammas=(0.5,), budget_seconds=120.0, rng=3, sizes=((2, 2),),
                                  maxiter=15, max_searches=1)
    assert res.numbers["n_numerical_searches"] == 1
    found = [r for r in res.rows if r["source"].startswith("L-BFGS-B")]
    # 1e-9: rounding of the exact solves (bound_check.DEFAULT_RTOL), as for the default suite
    assert found and all(0.0 <= r["ratio"] <= 1.0 + 1e-9 for r in found)
    best = res.numbers["best_instance"]
    # rewards clipped to [-1, 1]; kernel rows are softmaxes, summing to 1 up to rounding
    assert np.max(np.abs(best["r"])) <= 1.0 and np.allclose(best["P"].sum(axis=2), 1.0, rtol=0, atol=1e-12)


def test_alpha_qpgt_bound_is_attained_by_constant_reward():
    # (35)-(44) are equalities for one state with a constant reward: E||g||^2 = nu exactly
    res = checks.tightness_search("alpha_qpgt", 0.5, gammas=(0.5,), budget_seconds=0.0, rng=0)
    # 1e-9: rounding of the exact solves (DEFAULT_RTOL)
    assert res.numbers["max_ratio"] == pytest.approx(1.0, abs=1e-9)
    assert res.verdict == checks.NO_COUNTEREXAMPLE


def test_tightness_search_flags_halved_bound_and_saves_instance(tmp_path):
    res = checks.tightness_search("alpha_qpgt", 0.5, gammas=(0.5,), budget_seconds=0.0, rng=0,
                                  out_dir=tmp_path, bound_scale=0.5)
    assert res.verdict == checks.COUNTEREXAMPLE
    path = res.numbers["saved_to"]
    mdp = load_mdp(path)                                   # reads with allow_pickle=False
    theta = load_theta(path.replace(".npz", ".theta.npy"), mdp.n_states, mdp.n_actions)
    stored = res.numbers["max_ratio"]
    pol = SoftmaxPolicy(theta)
    E = em.alpha_qpgt_moments(mdp, pol, 0.5).second_moment
    G2, _ = els_constants(pol)
    x = mdp.gamma ** 0.5
    # eq. (44) by hand: nu = G2 r^2 (1+gamma) / ((1-gamma)^3 (1 - gamma x)), halved
    nu_half = 0.5 * G2 * mdp.r_max ** 2 * (1 + mdp.gamma) / ((1 - mdp.gamma) ** 3 * (1 - mdp.gamma * x))
    # the instance is saved and reloaded (npz, exact float64) and re-solved: only rounding of the
    # solves (~1e-12 relative, DEFAULT_RTOL 1e-9) separates the two ratios
    assert E / nu_half == pytest.approx(stored, rel=1e-9)
    assert stored > 1.0


def test_best_reward_vertex_maximises_quadratic_over_box():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((6, 6))
    M = X @ X.T
    r, val = checks.best_reward_vertex(M)
    brute = max(float(np.array(v) @ M @ np.array(v)) for v in itertools.product([-1.0, 1.0], repeat=6))
    assert val == pytest.approx(brute, rel=1e-13)  # same 64 numbers, different summation order
    assert set(np.abs(r)) == {1.0}
    box = rng.uniform(-1, 1, size=(5000, 6))
    assert np.max(np.einsum("ki,ij,kj->k", box, M, box)) <= val
    # above the enumeration limit: a vertex at least as good as random vertices
    Y = rng.standard_normal((20, 20))
    M2 = Y @ Y.T
    r2, val2 = checks.best_reward_vertex(M2, rng=1)
    R = rng.choice([-1.0, 1.0], size=(500, 20))
    assert val2 >= np.max(np.einsum("ki,ij,kj->k", R, M2, R)) and set(np.abs(r2)) == {1.0}


@pytest.mark.parametrize("estimator,alpha", [("ugpomdp", None), ("alpha_ugpomdp", 0.5), ("qpgt", None)])
def test_reward_quadratic_form_reproduces_exact_second_moment(estimator, alpha):
    mdp = random_mdp(2, 2, gamma=0.7, rng=5)
    pol = SoftmaxPolicy(np.random.default_rng(6).standard_normal((2, 2)))
    M = checks.reward_quadratic_form(mdp, pol, estimator, alpha)
    fn = {"ugpomdp": lambda m, p: em.alpha_ugpomdp_moments(m, p, 0.0),
          "alpha_ugpomdp": lambda m, p: em.alpha_ugpomdp_moments(m, p, 0.5),
          "qpgt": lambda m, p: em.alpha_qpgt_moments(m, p, 0.0)}[estimator]
    for seed in range(3):
        r = np.random.default_rng(seed).uniform(-1, 1, size=4)
        direct = fn(FiniteMDP(mdp.P, r.reshape(2, 2), mdp.rho, mdp.gamma), pol).second_moment
        # 1e-10: polarisation subtracts second moments of size ~1e2, losing a few digits
        assert float(r @ M @ r) == pytest.approx(direct, rel=1e-10)
    assert np.min(np.linalg.eigvalsh(M)) >= -1e-10 * np.max(np.abs(M))  # PSD up to rounding


@pytest.mark.parametrize("gamma", [0.0, 0.3, 0.9])
@pytest.mark.parametrize("alpha", [0.0, 0.5, 0.9])
def test_constant_reward_ratio_of_alpha_ugpomdp_matches_direct_series(gamma, alpha):
    # g = c sum_{t'<H} psi_{t'} sum_{t=t'}^{H-1} x^t, x = gamma^alpha, H-1 ~ Geom(1-p),
    # p = gamma^(1-alpha): E||g||^2 / (G2 c^2) = sum_k P(H=k+1) sum_{t'<=k} (sum_{t=t'}^k x^t)^2
    x = gamma ** alpha if gamma > 0 else (1.0 if alpha == 0 else 0.0)
    p = gamma ** (1 - alpha) if gamma > 0 else 0.0
    K = 8000  # p <= 0.9^0.1: p^8000 < 1e-30
    total = 0.0
    pw = x ** np.arange(K)
    for k in range(K):
        tails = np.cumsum(pw[: k + 1][::-1])           # sum_{t=t'}^k x^t for t' = k..0
        total += (1 - p) * p ** k * float(np.sum(tails ** 2))
        if p ** k < 1e-18:
            break
    a = alpha if alpha > 0 else 0.0
    nu = float(checks.bound_check.bound_value("alpha_ugpomdp", gamma, a, 1.0, 1.0))
    # 1e-10: truncation at p^k < 1e-18 and float summation of positive terms
    assert checks.constant_reward_ratio("alpha_ugpomdp", gamma, a) == pytest.approx(total / nu, rel=1e-10)
    # the ratio is a quotient of closed forms accurate to ~1e-14 (test_bounds RTOL_STABLE): 1e-12
    assert checks.constant_reward_ratio("alpha_ugpomdp", gamma, a) <= 1.0 + 1e-12
    # the proof chain of Part III is an equality chain here: 1 up to ~45 ulp (RTOL_STABLE)
    assert checks.proof_chain_ratio_bound("alpha_ugpomdp", gamma, a) == pytest.approx(1.0, rel=1e-14)


def test_ratio_analysis_printed_bounds_closed_forms():
    # hand closed forms: sum (k+1)^2 g^k = (1+g)/(1-g)^3 against nu = 3/(1-g)^3 (UGPOMDP), and
    # E[H^2] = (1+g)/(1-g)^2 against 2/(1-g)^2 (Q-PGT, RPG); the code's ratios are quotients of
    # stable forms (~1e-14), and at g = 0.99 the reference's (1-g) powers cancel exactly: 1e-12
    for g in (0.0, 0.5, 0.99):
        assert checks.constant_reward_ratio("ugpomdp", g) == pytest.approx((1 + g) / 3, rel=1e-12)
        assert checks.proof_chain_ratio_bound("ugpomdp", g) == pytest.approx((1 + 2 * g) / 3, rel=1e-12)
        assert checks.constant_reward_ratio("qpgt", g) == pytest.approx((1 + g) / 2, rel=1e-12)
        assert checks.constant_reward_ratio("rpg", g) == pytest.approx((1 + g) / 2, rel=1e-12)
    # gamma -> 1: (1+g)(1-g) / ((1-g)(1+2g) + g^2 (1 - g^alpha)) -> 2/(3+alpha); the deviation at
    # 1 - g = 1e-6 is O(1e-6)
    for a in (0.0, 0.5, 0.9):
        near = checks.constant_reward_ratio("alpha_ugpomdp", 1 - 1e-6, a)
        assert near == pytest.approx(2 / (3 + a), rel=1e-5)
        assert checks.ratio_analysis("alpha_ugpomdp", a)["limit_gamma_to_1"]["lower"] == pytest.approx(near, rel=1e-5)


# ------------------------------------------------------------------ check 3: Lemma 3


def test_lemma3_holds_on_default_suite():
    res = checks.smoothness_suite(rng=0, n_policies=2)
    assert res.verdict == checks.HOLDS, res.detail
    # complex-step Hessian, exact to rounding (~1e-13 relative); 1e-9 tolerates the bound being
    # attained (ratio -> 1 for near-deterministic two-action bandits, see the next test)
    assert 0.0 < res.numbers["worst_ratio"] <= 1.0 + 1e-9


@pytest.mark.parametrize("z", [0.3, 2.0, 8.0])
def test_lemma3_two_action_bandit_ratio_is_one_minus_two_pi(z):
    # gamma = 0, one state, r = (1, -1): J = 2 s - 1 with s = sigmoid(theta_0 - theta_1), the
    # Hessian is J''(z) [[1, -1], [-1, 1]] with norm 2 |J''| = 4 s (1-s) |1-2s|, and
    # G^2 = F = 2 s (1-s), so ||hess J|| / L = |1 - 2 s| -> 1 as the policy becomes deterministic
    mdp = single_state_mdp(2, 0.0, r=[[1.0, -1.0]])
    res = checks.smoothness_check(mdp, SoftmaxPolicy(np.array([[z, 0.0]])))
    s = 1.0 / (1.0 + np.exp(-z))
    # complex-step Hessian (no subtractive cancellation) vs the hand formula: ~1e-14 relative
    # except |1 - 2 s| at z = 0.3 (0.15, losing one digit); 1e-10 and 1e-9 (ratio: L adds G2, F)
    assert res.numbers["hessian_norm"] == pytest.approx(4 * s * (1 - s) * abs(1 - 2 * s), rel=1e-10)
    assert res.numbers["ratio"] == pytest.approx(abs(1 - 2 * s), rel=1e-9)
    assert res.verdict == checks.HOLDS


def test_smoothness_check_flags_L_over_100():
    mdp = single_state_mdp(2, 0.0, r=[[1.0, -1.0]])
    res = checks.smoothness_check(mdp, SoftmaxPolicy(np.array([[2.0, 0.0]])), bound_scale=0.01)
    assert res.verdict == checks.VIOLATED
    suite = checks.smoothness_suite(rng=0, n_policies=1, bound_scale=0.01)
    assert suite.verdict == checks.VIOLATED and suite.numbers["n_violated"] >= 1


def _smoothness_rows(n_policies, own_theta, seed=0):
    from upg_theory.checks.instances import Instance

    mdp = random_mdp(3, 2, gamma=0.7, rng=11)
    return mdp, checks.smoothness_suite([Instance("m", mdp, own_theta)], n_policies=n_policies, rng=seed)


def _same_policy_pairs(rows):
    """Pairs of rows with identical (||hess J||, G^2, F): the same policy checked twice."""
    keys = [(r["hessian_norm"], r["G2"], r["F"]) for r in rows]
    return [(i, j) for i, j in itertools.combinations(range(len(keys)), 2) if keys[i] == keys[j]]


def _is_uniform_row(mdp, r):
    """The row of the uniform policy: its Hessian norm and constants equal those at theta = 0."""
    ref = checks.smoothness_check(mdp, SoftmaxPolicy(np.zeros((3, 2)))).numbers
    # the same policy gives the same numbers up to the rounding of exp(0 * z) == 1 (exact)
    return (r["hessian_norm"], r["G2"], r["F"]) == (ref["hessian_norm"], ref["G2"], ref["F"])


@pytest.mark.parametrize("n_policies", [2, 6, 9])
def test_lemma3_suite_checks_distinct_policies_uniform_at_most_once(n_policies):
    # the default scales (0, 1, 5, 10) used to be cycled, so n_policies > 4 re-tested scale 0,
    # which is the uniform policy whatever the draw
    theta = np.random.default_rng(5).standard_normal((3, 2))
    mdp, res = _smoothness_rows(n_policies, theta)
    assert res.numbers["n_checked"] == n_policies + 1
    assert _same_policy_pairs(res.rows) == []
    assert sum(_is_uniform_row(mdp, r) for r in res.rows) == 1
    scales = [r["logit_scale"] for r in res.rows]
    assert scales[0] is None and scales.count(0.0) == 1


def test_lemma3_suite_skips_the_uniform_extra_policy_when_the_own_policy_is_uniform():
    mdp, res = _smoothness_rows(4, np.zeros((3, 2)))
    assert res.numbers["n_checked"] == 5
    assert _same_policy_pairs(res.rows) == []
    assert sum(_is_uniform_row(mdp, r) for r in res.rows) == 1  # the MDP's own policy


# ------------------------------------------------------------------ check 4: Corollary 2


class _ExactGradient:
    """A deterministic 'estimator' returning the exact gradient for each of the n rows."""

    name, params, unbiased = "exact", {}, True

    def sample(self, mdp, policy, n, rng=None):
        from upg_theory.estimators import Sample

        G = policy_gradient(mdp, policy)
        return Sample(grads=np.tile(G, (n, 1)), lengths=np.ones(n, dtype=int))


def test_pg_loop_follows_eq10(small_mdp):
    eta, K = 0.3, 5
    run = checks.run_pg(small_mdp, np.zeros((2, 2)), _ExactGradient(), eta, K, m=3, rng=0)
    theta = np.zeros((2, 2))
    for k in range(K + 1):
        pol = SoftmaxPolicy(theta)
        G = policy_gradient(small_mdp, pol)
        # same solves on the same theta up to the rounding of the parameter updates: 1e-13
        assert run.J[k] == pytest.approx(evaluate(small_mdp, pol).J, rel=1e-13)
        assert run.grad_norm_sq[k] == pytest.approx(G @ G, rel=1e-13)
        if k < K:
            theta = theta + eta * G.reshape(2, 2)
    # the same floating-point operations in the same order: equal to rounding
    assert np.allclose(run.theta_final, theta, rtol=1e-13, atol=0) and run.n_transitions == 3 * K


def test_pg_runs_are_reproducible_from_seed(small_mdp):
    a = checks.run_pg_many(small_mdp, np.zeros((2, 2)), "ugpomdp", 0.1, 5, m=2, R=3, rng=11)
    b = checks.run_pg_many(small_mdp, np.zeros((2, 2)), "ugpomdp", 0.1, 5, m=2, R=3, rng=11)
    assert all(np.array_equal(x.J, y.J) for x, y in zip(a, b))
    assert not np.array_equal(a[0].J, a[1].J)  # independent streams


def test_corollary2_bound_holds_and_rhs_over_100_is_flagged(small_mdp):
    J_star = _best_deterministic_J(small_mdp)
    # policy iteration ends on an optimal deterministic policy, evaluated by one 2x2 solve as here:
    # the two differ only by the rounding of those solves
    assert checks.convergence.optimal_J(small_mdp) == pytest.approx(J_star, rel=1e-13, abs=1e-13)
    assert checks.convergence.optimal_J(small_mdp, "lp") == pytest.approx(J_star, abs=1e-8)  # LP tolerance
    # 99% t interval per estimator; 2 estimators -> family-wise error <= 2%, seeded
    for est, a in (("ugpomdp", None), ("rpg", None)):
        res = checks.convergence_check(small_mdp, np.zeros((2, 2)), est, a, m=8, K=40, R=4, rng=1,
                                       J_star=J_star, compare_gpomdp=False)
        assert res.verdict == checks.HOLDS, res.detail
        assert 0.0 < res.numbers["eta"] < res.numbers["eta_max"]
        bad = checks.convergence_check(small_mdp, np.zeros((2, 2)), est, a, m=8, K=40, R=4, rng=1,
                                       J_star=J_star, compare_gpomdp=False, bound_scale=0.01)
        assert bad.verdict == checks.VIOLATED, bad.detail


def test_convergence_suite_solves_for_J_star_once_by_policy_iteration(small_mdp, monkeypatch):
    import tabular_mdps

    calls = []
    real = tabular_mdps.optimal_value

    def counting(mdp, method="lp", **kw):
        calls.append(method)
        return real(mdp, method=method, **kw)

    monkeypatch.setattr(tabular_mdps, "optimal_value", counting)
    configs = (("ugpomdp", None), ("rpg", None))
    res = checks.convergence_suite(small_mdp, np.zeros((2, 2)), configs, rng=0, m=2, K=3, R=2,
                                   compare_gpomdp=False)
    assert calls == ["pi"]
    J_star = _best_deterministic_J(small_mdp)
    # exact solves on both sides (see test_corollary2_bound_holds_and_rhs_over_100_is_flagged)
    assert all(row["J_star"] == pytest.approx(J_star, rel=1e-13, abs=1e-13) for row in res.rows)
    assert "J_star" not in res.inputs


def test_convergence_gpomdp_comparison_uses_same_transition_budget(small_mdp):
    res = checks.convergence_check(small_mdp, np.zeros((2, 2)), "qpgt", m=6, K=10, R=2, rng=0)
    gp, budget = res.numbers["gpomdp"], res.numbers["expected_transitions"]
    H = gp["horizon"]
    assert H == round(1 / (1 - small_mdp.gamma))
    # Q-PGT visits 1/(1-gamma) + 1/(1-gamma) - 1 pairs on average (Algorithm 4)
    # closed form 3 at gamma = 0.5, computed with expm1/log in the code: ~1 ulp, 1e-14
    assert res.numbers["expected_length"] == pytest.approx(2 / (1 - 0.5) - 1, rel=1e-14)
    # the batch size is rounded, so the budgets agree to within half a trajectory per iteration
    assert abs(gp["expected_transitions"] - budget) <= 0.5 * H * gp["K"]
    assert gp["verdict"] == checks.NOT_APPLICABLE


def test_convergence_rejects_step_outside_corollary2_interval(small_mdp):
    res = checks.convergence_check(small_mdp, np.zeros((2, 2)), "ugpomdp", m=4, K=2, R=2, rng=0,
                                   compare_gpomdp=False)
    with pytest.raises(ValueError, match="eta"):
        checks.convergence_check(small_mdp, np.zeros((2, 2)), "ugpomdp", m=4, K=2, R=2,
                                 eta=1.01 * res.numbers["eta_max"], compare_gpomdp=False)
    with pytest.raises(ValueError, match="biased"):
        checks.convergence_check(small_mdp, np.zeros((2, 2)), "gpomdp", m=4, K=2, R=2)


# ------------------------------------------------------------------ check 5: MSE at a budget


def test_mse_budget_gpomdp_optimal_horizon_is_interior_for_moderate_budget():
    mdp = random_mdp(3, 2, gamma=0.8, rng=0)
    pol = SoftmaxPolicy(np.random.default_rng(1).standard_normal((3, 2)))
    res = checks.mse_budget(mdp, pol, [1e4], horizons=range(1, 41))
    entry = res.numbers["per_budget"][0]
    assert entry["gpomdp_best_horizon_interior"] and 1 < entry["gpomdp_best_horizon"] < 40
    rows = [r for r in res.rows if r["estimator"] == "gpomdp"]
    mses = [r["mse"] for r in sorted(rows, key=lambda r: r["horizon"])]
    # interior minimum: the curve goes down, then up
    assert mses[0] > entry["gpomdp_best_mse"] < mses[-1]


def test_mse_of_ugpomdp_equals_variance_times_expected_horizon_over_budget():
    gamma, B = 0.3, 5000.0
    # (a) constant reward on one state: grad J = 0, variance = E||g||^2 (hand computation)
    mdp, pol = single_state_mdp(2, gamma), SoftmaxPolicy(np.zeros((1, 2)))
    row = next(r for r in checks.mse_budget(mdp, pol, [B], horizons=[1, 2]).rows if r["estimator"] == "ugpomdp")
    hand = _hand_ugpomdp_single_state(gamma, 0.5, 1.0) * (1 / (1 - gamma)) / B
    assert row["mse"] == pytest.approx(hand, rel=1e-12)  # sums of positive terms
    # (b) action-dependent reward, skewed policy: variance by full trajectory enumeration
    mdp = single_state_mdp(2, gamma, r=[[1.0, -0.4]])
    pol = SoftmaxPolicy(np.array([[0.8, 0.0]]))
    ref = bf.alpha_ugpomdp_reference(mdp, pol, 0.0, depth=14)
    var = ref.second_moment - float(ref.mean @ ref.mean)
    row = next(r for r in checks.mse_budget(mdp, pol, [B], horizons=[1, 2]).rows if r["estimator"] == "ugpomdp")
    expected = var / (1 - gamma) / B
    # tolerance from the enumeration's explicit tail bounds (depth 14, gamma^14 ~ 5e-8) plus rounding
    tol = (ref.tail_second_bound + 2 * ref.tail_mean_bound * np.linalg.norm(ref.mean)
           + ref.tail_mean_bound ** 2) / (1 - gamma) / B
    assert abs(row["mse"] - expected) <= tol + 1e-12 * expected
    assert row["bias_sq"] <= 1e-24  # unbiased (Lemma 1), exact to rounding


def test_mse_budget_gpomdp_bias_matches_enumeration():
    mdp = random_mdp(2, 2, gamma=0.6, rng=2)
    pol = SoftmaxPolicy(np.random.default_rng(3).standard_normal((2, 2)))
    res = checks.mse_budget(mdp, pol, [100.0], horizons=[3])
    row = next(r for r in res.rows if r["estimator"] == "gpomdp" and r["horizon"] == 3)
    mean, second = bf.fixed_horizon_reference(mdp, pol, 3, "gpomdp")
    bias = mean - policy_gradient(mdp, pol)
    assert row["bias_sq"] == pytest.approx(float(bias @ bias), rel=1e-9)  # enumeration sums 4^6 paths
    # E||g||^2 - ||E g||^2 from enumerated sums (~1e-13 each) cancels at most a few digits: 1e-9
    assert row["variance"] == pytest.approx(second - float(mean @ mean), rel=1e-9)


def test_mse_crossover_budget_separates_the_winner():
    mdp = random_mdp(3, 2, gamma=0.8, rng=0)
    pol = SoftmaxPolicy(np.random.default_rng(1).standard_normal((3, 2)))
    first = checks.mse_budget(mdp, pol, [1.0])
    B_star = first.numbers["crossover_budget_reference_horizon"]
    assert 0 < B_star < np.inf
    res = checks.mse_budget(mdp, pol, [0.9 * B_star, 1.1 * B_star])
    lo, hi = res.numbers["per_budget"]
    assert not lo["unbiased_beats_reference_gpomdp"] and hi["unbiased_beats_reference_gpomdp"]


def test_mse_summary_names_the_winner_at_each_budget_and_merges_runs():
    mdp = random_mdp(3, 2, gamma=0.8, rng=0)
    pol = SoftmaxPolicy(np.random.default_rng(1).standard_normal((3, 2)))
    budgets = [1e2, 1e3, 1e4, 1e5, 1e6]
    res = checks.mse_budget(mdp, pol, budgets)
    # the winner recomputed from the rows, independently of per_budget
    winners = [min((r for r in res.rows if r["budget"] == b), key=lambda r: r["mse"])["label"]
               for b in budgets]
    from upg_theory.checks.mse_budget import winner_summary, winners_by_budget

    runs = winners_by_budget(res.numbers["per_budget"])
    assert [lab for lab, bs in runs for _ in bs] == winners
    assert all(runs[k][0] != runs[k + 1][0] for k in range(len(runs) - 1))  # merged
    text = winner_summary(res.numbers)
    for label, bs in runs:
        assert f"{label} at B = {bs[0]:.0e}" in text
    assert text in res.detail
    # the crossover sentence agrees with the crossover number
    assert f"B > {res.numbers['crossover_budget_all_horizons']:.2g}" in text


def test_mse_budget_rejects_non_positive_budget():
    mdp, pol = single_state_mdp(2, 0.5), SoftmaxPolicy(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="budgets"):
        checks.mse_budget(mdp, pol, [0.0])


# ------------------------------------------------------------------ benchmark script


def test_full_checks_writes_tables_atomically(tmp_path):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "full_checks", Path(__file__).resolve().parents[1] / "benchmarks" / "full_checks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    summary = mod.run(tmp_path, seed=0, quick=True, only=("smoothness", "mse_budget"))
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["mse_budget.csv", "mse_budget.json", "smoothness.csv", "smoothness.json", "summary.json"]
    assert summary["checks"]["smoothness"]["verdict"] == checks.HOLDS
    header = (tmp_path / "mse_budget.csv").read_text().splitlines()[0].split(",")
    assert {"budget", "estimator", "mse"} <= set(header)
    assert json.loads((tmp_path / "summary.json").read_text())["seed"] == 0


# ------------------------------------------------------------------ slow, full-size


@pytest.mark.slow
def test_theorem8_monte_carlo_full_suite_covers_exact_values():
    # family-wise error 1e-3 over all intervals (Bonferroni), seeded
    res = checks.second_moment_suite(rng=0, n_mc=50_000, fwer=1e-3, mc_max_length=50.0)
    assert res.numbers["n_mc_not_covering"] == 0 and res.verdict == checks.HOLDS


@pytest.mark.slow
@pytest.mark.parametrize("estimator,alpha", [("ugpomdp", None), ("alpha_ugpomdp", 0.5), ("qpgt", None),
                                             ("alpha_qpgt", 0.5), ("rpg", None)])
def test_tightness_search_finds_no_counterexample(estimator, alpha):
    res = checks.tightness_search(estimator, alpha, budget_seconds=20.0, rng=0)
    assert res.verdict == checks.NO_COUNTEREXAMPLE
    for g, v in res.numbers["max_ratio_per_gamma"].items():
        # the constant-reward instance is in the search's start set; 1e-9 = rounding of the solves
        assert v >= checks.constant_reward_ratio(estimator, float(g), alpha) * (1 - 1e-9)


@pytest.mark.slow
def test_corollary2_holds_for_every_unbiased_estimator():
    mdp = random_mdp(3, 2, gamma=0.8, rng=4)
    res = checks.convergence_suite(mdp, np.zeros((3, 2)), rng=0, m=10, K=200, R=10)
    assert res.verdict == checks.HOLDS, res.detail
