"""The compiled (numba) engine backend gives bitwise the numpy backend's results.

Every output of the trajectory engine -- weight tables W (dense and CSR), lengths, horizons,
recorded paths -- and every Monte Carlo statistic must be identical (``np.array_equal``, not
close) for random MDPs, policies, estimator kinds, samplers, reward kinds, chunk and block sizes.
The literal-algorithm and exact-moment tests (test_samplers.py, test_monte_carlo.py) then cover
both backends at once. Backend selection (names, fallback, errors) is tested without numba too.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings, strategies as st

from tabular_mdps import SoftmaxPolicy, random_mdp
from upg_theory import estimators, sampling
from upg_theory.sampling import TrajectorySampler, resolve_backend

from strategies import mdp_and_policy, seeds, transition_mdp_and_policy

try:
    import numba  # noqa: F401
    HAVE_NUMBA = True
except ImportError:
    HAVE_NUMBA = False

needs_numba = pytest.mark.skipif(not HAVE_NUMBA,
                                 reason="numba is not installed (the optional 'fast' extra)")

CONFIGS = [("reinforce", {"horizon": 4}), ("gpomdp", {"horizon": 3}), ("pgt", {}),
           ("ugpomdp", {}), ("alpha_ugpomdp", {"alpha": 0.3}), ("qpgt", {}),
           ("alpha_qpgt", {"alpha": 0.7}), ("rpg", {})]
MC_FIELDS = ("mean", "mean_se", "second_moment", "second_moment_se", "mean_length",
             "mean_length_se", "n", "variance", "second_moment_skewness")


@contextlib.contextmanager
def dense_w_limit(pairs: int):
    """Lower the dense-W threshold so that small MDPs take the CSR path (both modules read it)."""
    old = sampling.DENSE_W_MAX_PAIRS
    sampling.DENSE_W_MAX_PAIRS = estimators.DENSE_W_MAX_PAIRS = pairs
    try:
        yield
    finally:
        sampling.DENSE_W_MAX_PAIRS = estimators.DENSE_W_MAX_PAIRS = old


def _blocks(mdp, pol, rule, n, seed, backend, method, chunk, block):
    eng = TrajectorySampler(mdp, pol, method=method, backend=backend)
    assert eng.backend == backend
    return list(eng.run(rule, n, rng=seed, chunk_size=chunk, block_size=block, record_paths=True))


def _assert_blocks_identical(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert sp.issparse(x.W) == sp.issparse(y.W)
        if sp.issparse(x.W):
            np.testing.assert_array_equal(x.W.indptr, y.W.indptr)
            np.testing.assert_array_equal(x.W.indices, y.W.indices)
            np.testing.assert_array_equal(x.W.data, y.W.data)
        else:
            np.testing.assert_array_equal(x.W, y.W)
        np.testing.assert_array_equal(x.lengths, y.lengths)
        np.testing.assert_array_equal(x.horizons, y.horizons)
        for p, q in zip(x.paths, y.paths, strict=True):
            np.testing.assert_array_equal(p.states, q.states)
            np.testing.assert_array_equal(p.actions, q.actions)
            np.testing.assert_array_equal(p.rewards, q.rewards)
            assert p.horizons == q.horizons


def _assert_mc_identical(a, b):
    for f in MC_FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


engine_cases = st.tuples(st.sampled_from(CONFIGS), st.sampled_from(["joint", "two_stage"]),
                         st.sampled_from([None, 1, 2, 37]), st.integers(1, 23),
                         st.integers(1, 70), seeds, st.sampled_from([None, 0, 5]))


def _check_engine_identity(mdp, pol, case):
    (name, params), method, chunk, block, n, seed, pairs = case
    rule = estimators.make(name, **params).rule(mdp)
    with dense_w_limit(sampling.DENSE_W_MAX_PAIRS if pairs is None else pairs):
        ref = _blocks(mdp, pol, rule, n, seed, "numpy", method, chunk, block)
        _assert_blocks_identical(ref, _blocks(mdp, pol, rule, n, seed, "numba", method, chunk,
                                              block))


@needs_numba
@settings(max_examples=40)
@given(mdp_and_policy(), engine_cases)
def test_numba_engine_output_is_bitwise_the_numpy_output(mp, case):
    _check_engine_identity(*mp, case)


@needs_numba
@settings(max_examples=25)
@given(transition_mdp_and_policy(), engine_cases)
def test_numba_engine_output_is_bitwise_the_numpy_output_with_transition_rewards(mp, case):
    _check_engine_identity(*mp, case)


@needs_numba
@settings(max_examples=20)
@given(mdp_and_policy(gamma=0.8), st.sampled_from(CONFIGS), st.sampled_from([None, 0]),
       st.sampled_from([None, 1, 3000]), seeds)
def test_numba_monte_carlo_is_bitwise_the_numpy_monte_carlo(mp, config, pairs, chunk, seed):
    mdp, pol = mp
    name, params = config
    n = 2 * sampling.BLOCK_SIZE + 77  # three blocks: the pairwise merge of block statistics runs
    with dense_w_limit(sampling.DENSE_W_MAX_PAIRS if pairs is None else pairs):
        ref = estimators.make(name, backend="numpy", **params).monte_carlo(mdp, pol, n, rng=seed)
        got = estimators.make(name, backend="numba", **params).monte_carlo(mdp, pol, n, rng=seed,
                                                                           chunk_size=chunk)
    _assert_mc_identical(ref, got)


@needs_numba
def test_numba_batch_monte_carlo_and_sample_equal_numpy_on_a_csr_sized_mdp():
    # S*A = 1200 > DENSE_W_MAX_PAIRS at the shipped threshold: CSR weights and CSR statistics
    mdp = random_mdp(300, 4, gamma=0.9, branching=3, rng=4, sparse=True)
    pol = SoftmaxPolicy(2.0 * np.random.default_rng(1).standard_normal((300, 4)))
    for name, params in [("ugpomdp", {}), ("rpg", {}), ("reinforce", {"horizon": 6})]:
        a = estimators.make(name, backend="numpy", **params)
        b = estimators.make(name, backend="numba", **params)
        _assert_mc_identical(a.monte_carlo(mdp, pol, 6000, rng=3), b.monte_carlo(mdp, pol, 6000, rng=3))
        _assert_mc_identical(a.batch(3).monte_carlo(mdp, pol, 900, rng=4),
                             b.batch(3).monte_carlo(mdp, pol, 900, rng=4))
        np.testing.assert_array_equal(a.sample(mdp, pol, 50, rng=5).grads,
                                      b.sample(mdp, pol, 50, rng=5).grads)


@needs_numba
@settings(max_examples=30)
@given(st.integers(1, 9), st.integers(1, 5), st.integers(1, 40), seeds, st.floats(0.0, 0.9),
       st.sampled_from([0.0, 1.0, 8.0]))
def test_fused_dense_softmax_statistics_equal_the_two_pass_numpy_statistics(S, A, nb, seed,
                                                                         zero_frac, scale):
    rng = np.random.default_rng(seed)
    W = rng.standard_normal((nb, S, A)) * 10.0 ** rng.uniform(-3, 3, (nb, S, A))
    W[rng.random((nb, S, A)) < zero_frac] = 0.0
    pol = SoftmaxPolicy(scale * rng.standard_normal((S, A)))
    pi = np.asarray(pol.probs, dtype=np.float64)
    L = rng.integers(1, 50, nb)
    ref = estimators._block_stats(estimators._softmax_score_sum(W, pi), L)
    got = estimators._softmax_dense_stats(W, pi, L)
    for f in ("n", "mean_g", "m2_g", "mean_x", "m2_x", "m3_x", "mean_l", "m2_l"):
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)


def test_numpy_block_statistics_are_two_pass_and_centred():
    # the sequential sums must still be the centred (two-pass) moments: a large common offset
    # would cancel catastrophically in a one-pass sum of squares. Offset 1e8, spread 1: a one-pass
    # M2 = sum g^2 - n mean^2 loses all ~16 digits; the two-pass M2 keeps ~1e-8 relative.
    rng = np.random.default_rng(0)
    g = 1e8 + rng.standard_normal((4000, 3))
    st_ = estimators._block_stats(g, np.ones(4000))
    dev = g - g.mean(axis=0)
    np.testing.assert_allclose(st_.m2_g, (dev * dev).sum(axis=0), rtol=1e-8)
    np.testing.assert_allclose(st_.m2_g / 3999, g.var(axis=0, ddof=1), rtol=1e-8)


@needs_numba
def test_identity_checks_can_fail_another_seed_gives_other_weights():
    # the comparisons above are not vacuous: a different seed changes W and the statistics
    mdp = random_mdp(4, 3, gamma=0.8, rng=1)
    pol = SoftmaxPolicy(np.random.default_rng(2).standard_normal((4, 3)))
    rule = estimators.make("ugpomdp").rule(mdp)
    a = _blocks(mdp, pol, rule, 40, 1, "numpy", "joint", None, 4096)
    b = _blocks(mdp, pol, rule, 40, 2, "numba", "joint", None, 4096)
    with pytest.raises(AssertionError):
        _assert_blocks_identical(a, b)


# ----------------------------------------------------------------------------- selection
def test_backend_names_resolve_and_auto_prefers_numba_when_importable():
    assert resolve_backend("numpy") == "numpy"
    assert resolve_backend("auto") == ("numba" if HAVE_NUMBA else "numpy")
    mdp = random_mdp(3, 2, rng=0)
    pol = SoftmaxPolicy(np.zeros((3, 2)))
    assert TrajectorySampler(mdp, pol).backend == resolve_backend("auto")
    assert TrajectorySampler(mdp, pol, backend="numpy").backend == "numpy"
    est = estimators.make("ugpomdp", backend="numpy")
    assert est.backend == "numpy" and estimators.make("ugpomdp").backend == "auto"
    assert est.batch(4).backend == "numpy"


@pytest.mark.parametrize("bad", ["cuda", "", None, 3, "NUMPY"])
def test_unknown_backend_is_a_value_error_naming_the_choices(bad):
    mdp = random_mdp(3, 2, rng=0)
    pol = SoftmaxPolicy(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="backend is .*expected one of 'auto', 'numpy', 'numba'"):
        TrajectorySampler(mdp, pol, backend=bad)
    with pytest.raises(ValueError, match="backend"):
        estimators.make("ugpomdp", backend=bad)


def test_numba_backend_without_numba_is_an_import_error_and_auto_falls_back(monkeypatch):
    monkeypatch.setattr(sampling, "_COMPILED", [None])  # as if `import numba` had failed
    mdp = random_mdp(3, 2, rng=0)
    pol = SoftmaxPolicy(np.zeros((3, 2)))
    with pytest.raises(ImportError, match="backend 'numba' needs the optional numba package"):
        TrajectorySampler(mdp, pol, backend="numba")
    with pytest.raises(ImportError, match="upg-theory\\[fast\\]"):
        estimators.make("qpgt", backend="numba")
    assert TrajectorySampler(mdp, pol).backend == "numpy"
    mc = estimators.make("ugpomdp").monte_carlo(mdp, pol, 100, rng=0)
    ref = estimators.make("ugpomdp", backend="numpy").monte_carlo(mdp, pol, 100, rng=0)
    _assert_mc_identical(mc, ref)


def test_importing_upg_theory_does_not_import_numba():
    import subprocess
    import sys

    code = ("import sys, upg_theory, upg_theory.estimators, upg_theory.sampling; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_exact_moments_of_an_estimator_never_import_numba():
    """``backend="auto"`` is resolved when a sampler is built: estimators made for their exact
    moments (``upg-theory exact``/``moments``, the bound checks) do not pay numba's import."""
    import subprocess
    import sys

    code = ("import sys, numpy as np; from tabular_mdps import SoftmaxPolicy, random_mdp; "
            "from upg_theory import estimators; mdp = random_mdp(3, 2, rng=0); pol = SoftmaxPolicy(np.zeros((3, 2))); "
            "[estimators.make(n).moments(mdp, pol) for n in ('ugpomdp', 'alpha_qpgt', 'rpg')]; "
            "estimators.make('qpgt').batch(4).moments(mdp, pol); print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
