"""FiniteMDP validation (every error, with its message), generators, and the policy classes.

Claims checked: each malformed field of Section 2.1's MDP ``{S, A, P, r, gamma, rho}`` is rejected
with a one-line message naming it (dense and sparse kernels); random_mdp / Garnet kernels are
valid distributions with the stated number of distinct successors, drawn uniformly; a log-linear
policy with one-hot features is the tabular softmax policy; ``els_constants`` returns the (G^2, F)
of Assumption 5 (eq. 18) computed by brute force from per-action scores and Hessians.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.stats as stats
from hypothesis import given
from hypothesis import strategies as st
from strategies import log_linear_policies, mdp_and_policy, policies, seeds

from tabular_mdps import (ROW_SUM_TOL, FiniteMDP, LogLinearPolicy, MDPValidationError,
                          SoftmaxPolicy, els_constants, policy_gradient, policy_hessian, random_mdp)
from tabular_mdps.generators import _floyd_distinct_columns


def _valid(S=4, A=2, seed=0):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), size=(S, A))
    r = rng.uniform(-1, 1, size=(S, A))
    rho = rng.dirichlet(np.ones(S))
    return P, r, rho, 0.9


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg, f"error message spans lines: {msg!r}"
    return msg


# ------------------------------------------------------------------ validation: dense kernel
def test_valid_mdp_is_accepted_and_immutable():
    P, r, rho, g = _valid()
    mdp = FiniteMDP(P, r, rho, g)
    assert mdp.shape == (4, 2) and mdp.gamma == 0.9 and not mdp.is_sparse
    np.testing.assert_array_equal(mdp.P, P)
    for arr in (mdp.P, mdp.r, mdp.rho):
        with pytest.raises(ValueError):
            arr[0] = 0.0                     # read-only views
    P[0, 0, 0] += 1.0                        # the model holds copies, not the caller's arrays
    assert mdp.P[0, 0, 0] != P[0, 0, 0]
    assert issubclass(MDPValidationError, ValueError)


@pytest.mark.parametrize("mutate, pattern", [
    (lambda P, r, rho, g: (P[0], r, rho, g), r"P must have 3 dimensions, got shape \(2, 4\)"),
    (lambda P, r, rho, g: (P[:, :, :3], r, rho, g), r"P must have shape \(S, A, S\), got \(4, 2, 3\)"),
    (lambda P, r, rho, g: (P[:3, :, :3] / P[:3, :, :3].sum(-1, keepdims=True), r[:3], rho, g),
     r"P has 3 states but rho has 4"),
    (lambda P, r, rho, g: (P[:, :0, :], r[:, :0], rho, g), r"P has no actions, expected A >= 1"),
    (lambda P, r, rho, g: ("abc", r, rho, g), r"P is not a numeric array"),
    (lambda P, r, rho, g: (P, r[:, :1], rho, g), r"r must have shape \(S, A\) = \(4, 2\) or \(S, A, S\), got \(4, 1\)"),
    (lambda P, r, rho, g: (P, r[0], rho, g), r"r must have 2 dimensions, got shape \(2,\)"),
    (lambda P, r, rho, g: (P, r, rho[None, :], g), r"rho must have 1 dimensions, got shape \(1, 4\)"),
    (lambda P, r, rho, g: (P, r, np.zeros(0), g), r"rho is empty"),
], ids=["P-ndim", "P-not-square", "P-vs-rho", "P-no-actions", "P-not-numeric", "r-shape", "r-ndim",
        "rho-ndim", "rho-empty"])
def test_shape_errors_name_the_field(mutate, pattern):
    with pytest.raises(MDPValidationError, match=pattern) as exc:
        FiniteMDP(*mutate(*_valid()))
    _one_line(exc)


def test_nan_and_inf_entries_are_located():
    P, r, rho, g = _valid()
    P2 = P.copy()
    P2[2, 1, 3] = np.nan
    with pytest.raises(MDPValidationError, match=r"^P\[2, 1, 3\] is nan, expected a finite number$"):
        FiniteMDP(P2, r, rho, g)
    r2 = r.copy()
    r2[1, 0] = np.inf
    with pytest.raises(MDPValidationError, match=r"^r\[1, 0\] is inf, expected a finite number$"):
        FiniteMDP(P, r2, rho, g)
    rho2 = rho.copy()
    rho2[3] = -np.inf
    with pytest.raises(MDPValidationError, match=r"^rho\[3\] is -inf, expected a finite number$"):
        FiniteMDP(P, r, rho2, g)


def test_negative_probability_is_located():
    P, r, rho, g = _valid()
    P[1, 0] = [0.5, 0.6, -0.1, 0.0]         # sums to 1: only the sign is wrong
    with pytest.raises(MDPValidationError, match=r"^P\[1, 0, 2\] is -0\.1, expected >= 0$"):
        FiniteMDP(P, r, rho, g)


def test_row_not_summing_to_one_is_reported_with_its_sum():
    P = np.zeros((4, 2, 4))
    P[:, :, 0] = 1.0
    P[3, 1, 0] = 0.97
    _, r, rho, g = _valid()
    with pytest.raises(MDPValidationError, match=r"^P\[3, 1, :\] sums to 0\.97, expected 1$") as exc:
        FiniteMDP(P, r, rho, g)
    _one_line(exc)


def test_row_sums_within_half_row_sum_tol_pass_and_twice_it_fail():
    # ROW_SUM_TOL = 1e-9: a deviation of half of it passes, twice of it fails
    P, r, rho, g = _valid()
    P = P / P.sum(-1, keepdims=True)
    ok = P.copy()
    ok[0, 0, 0] += 0.5 * ROW_SUM_TOL
    FiniteMDP(ok, r, rho, g)
    bad = P.copy()
    bad[0, 0, 0] += 2.0 * ROW_SUM_TOL
    # the message shows enough digits to see the deviation (not "sums to 1, expected 1")
    with pytest.raises(MDPValidationError, match=r"^P\[0, 0, :\] sums to 1\.00000000\d+, expected 1$"):
        FiniteMDP(bad, r, rho, g)


@pytest.mark.parametrize("rho, pattern", [
    ([0.5, 0.5, 0.5, -0.5], r"^rho\[3\] is -0\.5, expected >= 0$"),
    ([0.2, 0.2, 0.2, 0.2], r"^rho sums to 0\.8, expected 1$"),
    ([0.0, 0.0, 0.0, 0.0], r"^rho sums to 0, expected 1$"),
    ([1.0, np.nan, 0.0, 0.0], r"^rho\[1\] is nan, expected a finite number$"),
])
def test_rho_must_be_a_distribution(rho, pattern):
    P, r, _, g = _valid()
    with pytest.raises(MDPValidationError, match=pattern) as exc:
        FiniteMDP(P, r, rho, g)
    _one_line(exc)


@pytest.mark.parametrize("gamma, pattern", [
    (1.0, r"^gamma is 1\.0, expected 0 <= gamma < 1$"),
    (1.5, r"^gamma is 1\.5, expected 0 <= gamma < 1$"),
    (-0.1, r"^gamma is -0\.1, expected 0 <= gamma < 1$"),
    (np.nan, r"^gamma is nan, expected 0 <= gamma < 1$"),
    ("0.9x", r"^gamma is '0\.9x', expected a number in \[0, 1\)$"),
    (None, r"^gamma is None, expected a number in \[0, 1\)$"),
])
def test_gamma_must_be_in_unit_interval(gamma, pattern):
    P, r, rho, _ = _valid()
    with pytest.raises(MDPValidationError, match=pattern):
        FiniteMDP(P, r, rho, gamma)


def test_gamma_zero_and_close_to_one_are_valid_but_one_ulp_below_one_is_refused():
    P, r, rho, _ = _valid()
    assert FiniteMDP(P, r, rho, 0.0).gamma == 0.0
    assert FiniteMDP(P, r, rho, 1 - 1e-9).gamma == 1 - 1e-9
    with pytest.raises(MDPValidationError, match="too close to 1"):   # tests/test_faults_numerics.py
        FiniteMDP(P, r, rho, np.nextafter(1.0, 0.0))


def test_with_gamma_and_with_rewards_keep_the_kernel_dense_or_sparse():
    P, r, rho, _ = _valid()
    for mdp in (FiniteMDP(P, r, rho, 0.9), FiniteMDP(sp.csr_matrix(P.reshape(8, 4)), r, rho, 0.9)):
        m2 = mdp.with_gamma(0.5)
        assert m2.gamma == 0.5 and m2.is_sparse == mdp.is_sparse
        np.testing.assert_array_equal(m2.to_dense().P, P)
        m3 = mdp.with_rewards(2 * r)
        np.testing.assert_array_equal(m3.r, 2 * r)
        assert m3.gamma == 0.9 and m3.is_sparse == mdp.is_sparse


def _fields(m):
    R = None if m.R is None else (m.R.toarray() if sp.issparse(m.R) else m.R)
    P = m.P_matrix.toarray() if m.is_sparse else m.P_matrix
    return P, m.r, m.r2, m.rho, R, m.gamma, m.r_max, m.shape


@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("transition", [False, True])
def test_with_gamma_and_with_rewards_equal_a_freshly_validated_mdp(sparse, transition):
    """They reuse the validated kernel (no second check of P) and build what the constructor builds."""
    P, r, rho, _ = _valid()
    kernel = sp.csr_matrix(P.reshape(8, 4)) if sparse else P
    new_r = np.random.default_rng(1).uniform(-2, 2, P.shape if transition else r.shape)
    new_r_arg = sp.csr_matrix(new_r.reshape(8, 4) * (P.reshape(8, 4) > 0)) if transition and sparse else new_r
    mdp = FiniteMDP(kernel, r, rho, 0.9)
    for got, want in ((mdp.with_rewards(new_r_arg), FiniteMDP(kernel, new_r_arg, rho, 0.9)),
                      (mdp.with_rewards(new_r_arg).with_gamma(0.3), FiniteMDP(kernel, new_r_arg, rho, 0.3))):
        for a, b in zip(_fields(got), _fields(want)):
            np.testing.assert_array_equal(a, b)
    assert mdp.gamma == 0.9 and mdp.with_rewards(new_r_arg).P_matrix is mdp.P_matrix


@pytest.mark.parametrize("bad, match", [
    (("r", np.full((4, 2), np.nan)), "r"), (("r", np.zeros((3, 2))), "r must have shape"),
    (("gamma", 1.0), "gamma is 1.0"), (("gamma", "x"), "gamma is 'x'"), (("gamma", -0.1), "gamma is -0.1"),
])
def test_with_gamma_and_with_rewards_still_refuse_bad_values(bad, match):
    P, r, rho, _ = _valid()
    mdp = FiniteMDP(P, r, rho, 0.9)
    field, value = bad
    with pytest.raises(MDPValidationError, match=match):
        mdp.with_rewards(value) if field == "r" else mdp.with_gamma(value)


# ------------------------------------------------------------------ validation: sparse kernel
def test_sparse_kernel_round_trip_and_views():
    P, r, rho, g = _valid(S=5, A=3)
    mdp = FiniteMDP(sp.csr_matrix(P.reshape(15, 5)), r, rho, g)
    assert mdp.is_sparse and mdp.shape == (5, 3)
    np.testing.assert_array_equal(mdp.to_dense().P, P)
    with pytest.raises(MDPValidationError, match="P is stored sparse"):
        _ = mdp.P
    assert mdp.to_dense().to_sparse().is_sparse


@pytest.mark.parametrize("make, pattern", [
    (lambda P: sp.csr_matrix(P.reshape(8, 4)[:, :3]), r"^P has 3 columns, expected S = 4$"),
    (lambda P: sp.csr_matrix(P.reshape(8, 4)[:7]), r"^sparse P must have shape \(S\*A, S\), got \(7, 4\)$"),
])
def test_sparse_shape_errors(make, pattern):
    P, r, rho, g = _valid()
    with pytest.raises(MDPValidationError, match=pattern):
        FiniteMDP(make(P), r, rho, g)


def test_sparse_entry_errors_name_state_action_and_successor():
    P, r, rho, g = _valid(S=4, A=2)
    rows = P.reshape(8, 4).copy()
    bad = rows.copy()
    bad[5, 2] = np.nan                           # row 5 = (s=2, a=1)
    with pytest.raises(MDPValidationError, match=r"^P\[2, 1, 2\] is not finite$"):
        FiniteMDP(sp.csr_matrix(bad), r, rho, g)
    bad = rows.copy()
    bad[3, 1] = -0.25                            # row 3 = (s=1, a=1)
    with pytest.raises(MDPValidationError, match=r"^P\[1, 1, 1\] is -0\.25, expected >= 0$"):
        FiniteMDP(sp.csr_matrix(bad), r, rho, g)
    bad = rows.copy()
    bad[7] *= 0.97                               # row 7 = (s=3, a=1)
    with pytest.raises(MDPValidationError, match=r"^P\[3, 1, :\] sums to 0\.97, expected 1$"):
        FiniteMDP(sp.csr_matrix(bad), r, rho, g)


def test_sparse_duplicate_entries_are_summed():
    # COO input with a duplicated (row, col) pair: 0.5 + 0.5 at the same place is a valid row
    S, A = 2, 1
    P = sp.coo_matrix(([0.5, 0.5, 1.0], ([0, 0, 1], [1, 1, 0])), shape=(S * A, S))
    mdp = FiniteMDP(P, np.zeros((S, A)), [1.0, 0.0], 0.5)
    np.testing.assert_array_equal(mdp.to_dense().P[:, 0, :], [[0.0, 1.0], [1.0, 0.0]])


# ------------------------------------------------------------------ generators
@given(S=st.integers(1, 8), A=st.integers(1, 4), seed=seeds, data=st.data())
def test_random_mdp_kernels_are_distributions_with_requested_branching(S, A, seed, data):
    k = data.draw(st.one_of(st.none(), st.integers(1, S)))
    mdp = random_mdp(S, A, gamma=0.5, branching=k, rng=seed)
    P = mdp.to_dense().P
    assert np.all(P >= 0)
    # exact-sum tolerance: Dirichlet weights are normalised in float64, 10 ulps per row suffices
    np.testing.assert_allclose(P.sum(-1), 1.0, rtol=0, atol=1e-14)
    if k is not None:
        assert np.all((P > 0).sum(-1) == k)
    assert np.all((mdp.r >= -1.0) & (mdp.r < 1.0))


def test_random_mdp_is_reproducible_from_seed():
    a, b = random_mdp(5, 3, rng=7), random_mdp(5, 3, rng=7)
    np.testing.assert_array_equal(a.P, b.P)
    np.testing.assert_array_equal(a.r, b.r)
    np.testing.assert_array_equal(a.rho, b.rho)
    c = random_mdp(5, 3, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.P, c.P)


def test_large_garnet_uses_floyd_sampling_and_is_sparse():
    # S*A*S = 3000^2 > 2^22 rows x states: the vectorised Floyd path; S > 2000: CSR by default
    mdp = random_mdp(3000, 2, branching=4, rng=0)
    assert mdp.is_sparse
    Pm = mdp.P_matrix
    assert np.all(np.diff(Pm.indptr) == 4)                  # 4 distinct successors per row
    # four normalised weights per row: a few ulps of 1 (as for the dense generator above)
    np.testing.assert_allclose(np.asarray(Pm.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-14)


def _subset_counts(cols: np.ndarray, n: int, k: int) -> np.ndarray:
    index = {c: i for i, c in enumerate(itertools.combinations(range(n), k))}
    counts = np.zeros(len(index))
    for row in np.sort(cols, axis=1):
        counts[index[tuple(row)]] += 1
    return counts


def _linear_probing_columns(n_rows, n, k, rng):
    """A *biased* distinct sampler (power check): on a collision take the next free index."""
    cols = np.empty((n_rows, k), dtype=np.int64)
    for i in range(n_rows):
        chosen = []
        for _ in range(k):
            t = int(rng.integers(n))
            while t in chosen:
                t = (t + 1) % n
            chosen.append(t)
        cols[i] = chosen
    return cols


def test_floyd_sampler_draws_uniform_subsets_and_rejects_a_biased_sampler():
    """Chi-square goodness of fit of the C(6,3) = 20 subset frequencies, 20,000 draws.

    Family-wise error rate: two tests at level 1e-3 each (uniformity must not be rejected; the
    biased linear-probing sampler must be), so a correct implementation fails with probability
    <= 1e-3, and the seeds are fixed (deterministic). Power: linear probing over-weights runs of
    consecutive indices; at 20,000 draws its chi-square p-value is far below 1e-3.
    """
    n, k, m = 6, 3, 20_000
    rng = np.random.default_rng(12345)
    cols = _floyd_distinct_columns(m, n, k, rng)
    assert np.all(np.sort(cols, axis=1)[:, 1:] != np.sort(cols, axis=1)[:, :-1])   # distinct
    p_floyd = stats.chisquare(_subset_counts(cols, n, k)).pvalue
    assert p_floyd > 1e-3, f"Floyd subsets not uniform: p = {p_floyd:.3g}"
    biased = _linear_probing_columns(m, n, k, np.random.default_rng(12345))
    p_biased = stats.chisquare(_subset_counts(biased, n, k)).pvalue
    assert p_biased < 1e-3, f"power check failed: biased sampler accepted, p = {p_biased:.3g}"


def test_random_mdp_rejects_bad_branching_size_and_reward_range():
    with pytest.raises(ValueError, match="branching is 5, expected 1 <= branching <= n_states = 3"):
        random_mdp(3, 2, branching=5)
    with pytest.raises(ValueError, match="need n_states >= 1"):
        random_mdp(0, 2)
    with pytest.raises(ValueError, match="reward_range"):
        random_mdp(3, 2, reward_range=(1.0, 0.0))


# ------------------------------------------------------------------ policies
@given(data=st.data(), S=st.integers(1, 5), A=st.integers(1, 4))
def test_log_linear_with_one_hot_features_equals_tabular_softmax(data, S, A):
    tab = data.draw(policies(S, A))
    theta = tab.params.copy()
    one_hot = LogLinearPolicy(np.eye(S * A).reshape(S, A, S * A), theta)
    # both compute the same softmax; the only difference is einsum vs direct indexing (ulps)
    tol = dict(rtol=0, atol=1e-14)
    np.testing.assert_allclose(one_hot.probs, tab.probs, **tol)
    np.testing.assert_allclose(one_hot.scores, tab.scores, **tol)
    w = np.random.default_rng(0).standard_normal((3, S, A))
    np.testing.assert_allclose(one_hot.score_sum(w), tab.score_sum(w), **tol)
    np.testing.assert_allclose(one_hot.log_hessians(), tab.log_hessians(), **tol)
    np.testing.assert_allclose(one_hot.expected_score_sq(), tab.expected_score_sq(), **tol)
    # eigenvalue solvers differ (dense d x d norm vs A x A eigvalsh): agree to 1e-12
    np.testing.assert_allclose(one_hot.expected_log_hessian_norm(),
                               tab.expected_log_hessian_norm(), rtol=0, atol=1e-12)
    G2a, Fa = els_constants(one_hot)
    G2b, Fb = els_constants(tab)
    assert abs(G2a - G2b) <= 1e-14 and abs(Fa - Fb) <= 1e-12


@given(pair=mdp_and_policy(max_states=4, max_actions=3, gamma=0.8))
def test_one_hot_log_linear_gradient_and_hessian_equal_tabular(pair):
    mdp, tab = pair
    S, A = mdp.shape
    one_hot = LogLinearPolicy(np.eye(S * A).reshape(S, A, S * A), tab.params)
    scale = mdp.r_max / (1 - mdp.gamma) ** 3     # size of Hessian entries (Lemma 3 scaling)
    # same solves, scores equal to ~1e-14 (previous test); the solves at gamma = 0.8 have cond
    # <= 9, so ~1e-14 of the scale; 1e-12 (gradient) and 1e-11 (Hessian: d = S*A columns of
    # log-Hessian contractions, one more derivative) leave margin
    np.testing.assert_allclose(policy_gradient(mdp, one_hot), policy_gradient(mdp, tab),
                               rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(policy_hessian(mdp, one_hot), policy_hessian(mdp, tab),
                               rtol=0, atol=1e-11 * scale)


@given(data=st.data(), S=st.integers(1, 5), A=st.integers(1, 4))
def test_expected_score_equals_weighted_score_sum(data, S, A):
    """The centred form used by eq. (5) equals ``score_sum(c pi q)``, sum_s c(s) E_pi[q psi]."""
    rng = np.random.default_rng(data.draw(seeds))
    c, q = rng.random(S), rng.standard_normal((S, A))
    for pol in (data.draw(policies(S, A)), data.draw(log_linear_policies(S, A))):
        ref = pol.score_sum(c[:, None] * pol.probs * q)
        # two algebraically equal sums of O(1) terms: a few ulps of max|phi| * A
        np.testing.assert_allclose(pol.expected_score(c, q), ref, rtol=0, atol=1e-13)


def test_expected_score_keeps_relative_accuracy_near_deterministic():
    # pi = (1 - p, p) with p = e^-30: component 0 equals pi_0 p (q_0 - q_1) (hand algebra); the naive
    # form w_0 - (w_0 + w_1) pi_0 loses all digits of this ~1e-13 number
    pol = SoftmaxPolicy(np.array([[30.0, 0.0]]))
    p0, p1 = pol.probs[0]
    got = pol.expected_score(np.ones(1), np.array([[1.0, -1.0]]))
    # a cancellation-free product of three rounded numbers: a few ulps, so 1e-14 relative (the
    # naive form would be off by ~100%)
    np.testing.assert_allclose(got, [2 * p0 * p1, -2 * p0 * p1], rtol=1e-14, atol=0)


def _log_pi(features, theta, s, a):
    z = np.einsum("ad,d->a", features[s], theta)
    return z[a] - (np.max(z.real) + np.log(np.sum(np.exp(z - np.max(z.real)))))


def _brute_force_els(pol: LogLinearPolicy):
    """(G^2, F) of eq. (18) from per-(s, a) scores and Hessians found by differentiation.

    Score: complex-step derivative of log pi(a|s) in each coordinate (no analytic formula used).
    Hessian: central differences of that complex-step score. The expectation over a is an explicit
    sum, and the Hessian norm is taken per action (no use of its independence of a).
    """
    phi, th = pol.features, pol.params.real
    S, A, d = phi.shape
    h_cs, h_fd = 1e-30, 1e-5

    def score(theta, s, a):
        out = np.empty(d)
        for j in range(d):
            t = theta.astype(complex)
            t[j] += 1j * h_cs
            out[j] = _log_pi(phi, t, s, a).imag / h_cs
        return out

    G2, F = 0.0, 0.0
    probs = pol.probs.real
    for s in range(S):
        eg, ef = 0.0, 0.0
        for a in range(A):
            g = score(th, s, a)
            H = np.empty((d, d))
            for j in range(d):
                e = np.zeros(d)
                e[j] = h_fd
                H[:, j] = (score(th + e, s, a) - score(th - e, s, a)) / (2 * h_fd)
            eg += probs[s, a] * g @ g
            ef += probs[s, a] * np.linalg.norm(0.5 * (H + H.T), 2)
        G2, F = max(G2, eg), max(F, ef)
    return G2, F


@given(data=st.data(), S=st.integers(1, 3), A=st.integers(1, 3))
def test_els_constants_equal_brute_force_from_differentiated_log_policy(data, S, A):
    for pol in (data.draw(policies(S, A)), data.draw(log_linear_policies(S, A, max_features=3))):
        G2, F = els_constants(pol)
        # direct: from the dense score array (S, A, d) and the dense log-Hessians (S, d, d)
        p = pol.probs
        G2_dense = np.max(np.einsum("sa,sad,sad->s", p, pol.scores, pol.scores))
        F_dense = np.max([np.linalg.norm(h, 2) for h in pol.log_hessians()])
        assert abs(G2 - G2_dense) <= 1e-14 and abs(F - F_dense) <= 1e-12   # same formula, ulps
        G2_bf, F_bf = _brute_force_els(pol)
        # complex-step scores are exact to rounding (1e-13 allows for ||phi|| ~ 3 and d <= 12);
        # the Hessian is a central difference with h = 1e-5 of a smooth function whose third
        # derivative is O(||phi||^3) ~ 30: truncation h^2/6 * 30 ~ 5e-10, rounding 1e-16/1e-5
        assert abs(G2 - G2_bf) <= 1e-12 * max(1.0, G2_bf)
        assert abs(F - F_bf) <= 1e-8 * max(1.0, F_bf)


def test_els_constants_of_uniform_softmax_match_hand_derivation():
    # uniform pi over A actions: E||e_a - 1/A||^2 = 1 - 1/A; the covariance diag(1/A) - 11^T/A^2 has
    # largest eigenvalue 1/A (eigenvectors orthogonal to 1), so F = 1/A
    for A in (1, 2, 5):
        G2, F = els_constants(SoftmaxPolicy(np.zeros((3, A))))
        # values <= 1 from A-term sums and an A x A eigvalsh: a few ulps, abs 1e-15
        assert math.isclose(G2, 1 - 1 / A, abs_tol=1e-15)
        assert math.isclose(F, 1 / A if A > 1 else 0.0, abs_tol=1e-15)


def test_policy_constructors_reject_bad_shapes_and_non_finite_parameters():
    with pytest.raises(ValueError, match=r"theta must have shape \(S, A\)"):
        SoftmaxPolicy(np.zeros(3))
    with pytest.raises(ValueError, match="theta contains NaN or inf"):
        SoftmaxPolicy(np.array([[0.0, np.inf]]))
    with pytest.raises(ValueError, match=r"features must have shape \(S, A, d\)"):
        LogLinearPolicy(np.zeros((2, 2)), np.zeros(2))
    with pytest.raises(ValueError, match=r"theta must have shape \(3,\)"):
        LogLinearPolicy(np.zeros((2, 2, 3)), np.zeros(2))


def test_softmax_is_stable_for_huge_logits():
    # logits of 1e4: a naive exp overflows; the shifted softmax gives the exact one-hot limit
    pol = SoftmaxPolicy(np.array([[1e4, 0.0, -1e4]]))
    np.testing.assert_array_equal(pol.probs, [[1.0, 0.0, 0.0]])
    assert np.all(np.isfinite(pol.scores))


# ---------------------------------------------------------------- rewards on transitions
def _transition_reward_mdp(seed=0):
    from tabular_mdps import random_mdp
    m = random_mdp(4, 3, gamma=0.9, branching=2, rng=seed)
    R = np.random.default_rng(seed + 1).uniform(-1.0, 1.0, (4, 3, 4))
    return m, R


def test_transition_rewards_give_the_expected_reward_table_and_its_second_moment():
    m, R = _transition_reward_mdp()
    mdp = FiniteMDP(m.P, R, m.rho, m.gamma)
    assert mdp.has_transition_rewards
    # exact sums of at most 4 products: agreement to a few ulps of values of size <= 1
    np.testing.assert_allclose(mdp.r, (m.P * R).sum(axis=2), rtol=0, atol=1e-15)
    np.testing.assert_allclose(mdp.r2, (m.P * R ** 2).sum(axis=2), rtol=0, atol=1e-15)
    assert mdp.r_max == np.abs(R[m.P > 0]).max()


def test_transition_rewards_survive_dense_sparse_round_trips_and_rewrites():
    m, R = _transition_reward_mdp(3)
    dense = FiniteMDP(m.P, R, m.rho, m.gamma)
    sparse = dense.to_sparse()
    assert sparse.R.nnz == sp.csr_matrix(m.P_matrix).nnz
    np.testing.assert_array_equal(sparse.to_dense().R, dense.R)
    np.testing.assert_array_equal(sparse.r, dense.r)
    direct = FiniteMDP(sp.csr_matrix(m.P_matrix), sp.csr_matrix(R.reshape(12, 4)), m.rho, m.gamma)
    np.testing.assert_array_equal(direct.R.data, sparse.R.data)
    assert dense.with_gamma(0.5).has_transition_rewards


def test_rewards_on_impossible_transitions_are_ignored():
    m, R = _transition_reward_mdp(5)
    R2 = R.copy()
    R2[m.P == 0] = 1e6                       # never observed: must not change r, r2 or r_max
    a, b = FiniteMDP(m.P, R, m.rho, m.gamma), FiniteMDP(m.P, R2, m.rho, m.gamma)
    np.testing.assert_array_equal(a.R, b.R)
    assert a.r_max == b.r_max


def test_transition_rewards_of_the_wrong_shape_are_named():
    m, R = _transition_reward_mdp()
    with pytest.raises(MDPValidationError, match=r"r must have shape \(S, A\) or \(S, A, S\)"):
        FiniteMDP(m.P, R[:, :, :3], m.rho, m.gamma)
