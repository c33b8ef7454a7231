"""The training loop (upg_theory.experiments.training.train): deterministic, and the fast loop
(one sampler per run, its policy table rewritten in place) gives bitwise the curves of the
straightforward one (estimator.sample and PolicyEvaluation per iterate)."""

from __future__ import annotations

import numpy as np
import pytest

from tabular_mdps import PolicyEvaluation, SoftmaxPolicy, random_mdp
from upg_theory import estimators, sampling
from upg_theory.experiments import training

HAVE_NUMBA = sampling.resolve_backend("auto") == "numba"
BACKENDS = ("numpy", "numba") if HAVE_NUMBA else ("numpy",)

#: every estimator of the protocol (GPOMDP at a fixed horizon), one-phase and two-phase laws
CASES = (("gpomdp", {"horizon": 10}), ("ugpomdp", {}), ("alpha_ugpomdp", {"alpha": 0.5}),
         ("qpgt", {}), ("rpg", {}), ("alpha_qpgt", {"alpha": 0.25}))


def _mdp(gamma=0.9, S=6, A=3, seed=4):
    return random_mdp(S, A, gamma=gamma, rng=np.random.default_rng(seed))


def _same(a, b):
    return (np.array_equal(a.J, b.J) and np.array_equal(a.interactions, b.interactions)
            and np.array_equal(a.theta_iterations, b.theta_iterations)
            and np.array_equal(a.thetas, b.thetas))


def _run(mdp, est, loop, optimizer="sgd", K=12, m=12, seed=3, eta=0.5):
    # m = 12, not a power of 2: a mean taken as a product by 1/m would round differently
    return training.train(mdp, np.zeros(mdp.shape), est, eta, K, m, np.random.SeedSequence(seed),
                          theta_every=1, optimizer=optimizer, loop=loop)


@pytest.mark.parametrize("name,params", CASES)
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("optimizer", ("sgd", "adam"))
def test_fast_loop_gives_bitwise_the_straightforward_loops_curves(name, params, backend, optimizer):
    mdp = _mdp()
    est = estimators.make(name, backend=backend, **params)
    fast = _run(mdp, est, "fast", optimizer)
    plain = _run(mdp, est, "straightforward", optimizer)
    assert _same(fast, plain)
    # and the run moved: the comparison is not between two copies of theta0
    assert np.ptp(fast.J) > 0 and np.abs(fast.thetas[-1]).max() > 0


def test_fast_loop_equals_straightforward_over_several_blocks_and_sparse_weights():
    """A batch larger than one random-number block (two blocks, the second read after the first's
    buffers are reused) and a policy above DENSE_W_MAX_PAIRS pairs (CSR weights)."""
    est = estimators.make("ugpomdp")
    small = _mdp(gamma=0.5, S=3, A=2)
    m = estimators.BLOCK_SIZE + 100
    assert _same(_run(small, est, "fast", K=2, m=m), _run(small, est, "straightforward", K=2, m=m))
    big = random_mdp(300, 4, gamma=0.6, branching=3, rng=1)
    assert big.n_states * big.n_actions > sampling.DENSE_W_MAX_PAIRS
    assert _same(_run(big, est, "fast", K=3, m=8), _run(big, est, "straightforward", K=3, m=8))


@pytest.mark.parametrize("name,params", CASES[1:4:2])
def test_fast_loop_equals_straightforward_with_the_joint_table_of_a_large_batch(name, params):
    """m = 300 >= JOINT_MIN_TRAJECTORIES: the sampler draws from the joint state-action table
    (rebuilt per policy), in one block; and rewards on transitions (two-stage, extra table)."""
    est = estimators.make(name, **params)
    mdp = _mdp(gamma=0.8, S=4, A=2)
    assert sampling.TrajectorySampler(mdp, SoftmaxPolicy(np.zeros((4, 2))), n=300).method == "joint"
    assert _same(_run(mdp, est, "fast", K=3, m=300), _run(mdp, est, "straightforward", K=3, m=300))
    trans = mdp.with_rewards(np.random.default_rng(1).uniform(-1, 1, (4, 2, 4)))
    assert trans.has_transition_rewards
    assert _same(_run(trans, est, "fast", K=3), _run(trans, est, "straightforward", K=3))


def test_same_seed_gives_identical_training_curves_and_another_seed_does_not():
    mdp, est = _mdp(gamma=0.95), estimators.make("qpgt")
    a, b = _run(mdp, est, "fast", seed=11), _run(mdp, est, "fast", seed=11)
    assert _same(a, b)
    c = _run(mdp, est, "fast", seed=12)
    assert not np.array_equal(a.interactions, c.interactions)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba (the 'fast' extra) is not installed: there is "
                    "no compiled backend to compare with the numpy one")
def test_numba_and_numpy_backends_train_bitwise_the_same_curves():
    mdp = _mdp(gamma=0.95)
    runs = [_run(mdp, estimators.make("ugpomdp", backend=b), "fast") for b in ("numpy", "numba")]
    assert _same(*runs)


def test_exact_J_is_bitwise_policy_evaluations_J():
    mdp = _mdp(gamma=0.99)
    for seed in range(5):
        pol = SoftmaxPolicy(np.random.default_rng(seed).standard_normal(mdp.shape) * 3)
        assert training.exact_J(mdp, pol.probs) == float(PolicyEvaluation(mdp, pol).J)


def test_unknown_loop_is_refused():
    with pytest.raises(ValueError, match="loop"):
        _run(_mdp(), estimators.make("ugpomdp"), "quick")


def test_the_loop_restores_the_garbage_collector():
    import gc

    was = gc.isenabled()
    _run(_mdp(), estimators.make("ugpomdp"), "fast", K=2)
    assert gc.isenabled() == was


def _seed_cases():
    """Seeds of every kind ``train`` takes: ints (small, above 2**64), SeedSequences with a spawn
    key, earlier children, a sequence entropy and a larger pool, and a Generator."""
    ss = np.random.SeedSequence(2**70 + 5, spawn_key=(3, 2**40))
    ss.spawn(7)
    return (lambda: 0, lambda: 2**100 + 1, lambda: np.random.SeedSequence([1, 2, 3, 4, 5, 6]),
            lambda: np.random.SeedSequence(9, spawn_key=(1,), pool_size=8),
            lambda: np.random.SeedSequence(ss.entropy, spawn_key=ss.spawn_key,
                                           n_children_spawned=ss.n_children_spawned),
            lambda: np.random.default_rng(np.random.SeedSequence(4, spawn_key=(0, 1))))


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba (the 'fast' extra) is not installed: the batch "
                    "generators' compiled hash is not used, training falls back to numpy's spawn")
@pytest.mark.parametrize("make_seed", _seed_cases())
def test_batch_generators_are_bitwise_numpys_spawned_generators(make_seed):
    """The K batch generators made at once (one compiled SeedSequence hash) against numpy's own
    ``default_rng(root_seed_sequence(rng).spawn(1)[0])``, K times: same draws, bitwise; and a
    caller's seed sequence ends with the same spawn counter and the same next child."""
    K = 40
    fast_rng, plain_rng = np.random.default_rng(make_seed()), np.random.default_rng(make_seed())
    gens = training._BatchGenerators.make(fast_rng, K, visible=True)
    for _ in range(K):
        plain = np.random.default_rng(sampling.root_seed_sequence(plain_rng).spawn(1)[0])
        a = gens.next()
        assert np.array_equal(a.random(5), plain.random(5))
        assert np.array_equal(a.geometric(0.01, 3), plain.geometric(0.01, 3))
    ss_f, ss_p = fast_rng.bit_generator.seed_seq, plain_rng.bit_generator.seed_seq
    assert ss_f.n_children_spawned == ss_p.n_children_spawned
    assert np.array_equal(ss_f.spawn(1)[0].generate_state(4), ss_p.spawn(1)[0].generate_state(4))


@pytest.mark.parametrize("make_seed", _seed_cases())
def test_fast_loop_equals_straightforward_for_every_kind_of_seed(make_seed):
    """Int seeds (the run's own seed sequence), SeedSequences and a Generator: bitwise the same
    curves, and a caller's SeedSequence has spawned as many children after either loop."""
    mdp, est = _mdp(gamma=0.95), estimators.make("ugpomdp")
    seeds = make_seed(), make_seed()
    runs = [training.train(mdp, np.zeros(mdp.shape), est, 0.5, 9, 12, s, theta_every=1, loop=lp)
            for s, lp in zip(seeds, ("fast", "straightforward"))]
    assert _same(*runs)
    assert np.ptp(runs[0].J) > 0
    seqs = [getattr(getattr(s, "bit_generator", None), "seed_seq", s) for s in seeds]
    if isinstance(seqs[0], np.random.SeedSequence):
        assert seqs[0].n_children_spawned == seqs[1].n_children_spawned > 0


needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled iterate needs numba "
                                 "(the fast extra)")


def _skip_unless_numpy_exp_is_libms():
    """Skip where numpy's exp is a SIMD routine of its own (there the loop rightly keeps numpy's
    softmax); where it is the C library's, the compiled softmax must agree."""
    import math

    x = np.random.default_rng(7).normal(scale=8.0, size=20_000)
    if not np.array_equal(np.exp(x), np.array([math.exp(v) for v in x])):
        pytest.skip("this host's numpy exp is not the C library's: train keeps numpy's softmax")


@needs_numba
@pytest.mark.parametrize("A", (2, 3, 7, 8, 9, 17, 64, 128))
def test_compiled_softmax_is_bitwise_numpys_for_every_row_length(A):
    # numpy sums a row of 8 or more pairwise (8 accumulators): A = 8, 9, 17, 64, 128 take that path
    from upg_theory._engine_numba import softmax_rows

    _skip_unless_numpy_exp_is_libms()
    theta = np.random.default_rng(A).normal(scale=5.0, size=(200, A))
    pi = np.empty_like(theta)
    assert softmax_rows(theta, pi)
    assert np.array_equal(pi, training.softmax_probs(theta))


@needs_numba
def test_compiled_softmax_refuses_non_finite_logits_as_the_loop_does():
    from upg_theory._engine_numba import softmax_rows

    for bad in (np.nan, np.inf, -np.inf):
        theta = np.zeros((3, 4))
        theta[1, 2] = bad
        pi = np.full((3, 4), 7.0)
        assert not softmax_rows(theta, pi)
        assert np.all(pi == 7.0)        # untouched
    mdp = _mdp()
    with pytest.raises(ValueError, match="theta contains NaN or inf"):
        training.train(mdp, np.full(mdp.shape, np.nan), estimators.make("ugpomdp"), 0.5, 3, 12, 0)


@needs_numba
def test_compiled_exact_value_is_bitwise_exact_J():
    from upg_theory._engine_numba import exact_value

    for S, A, gamma in ((6, 3, 0.99), (25, 4, 0.95), (7, 9, 0.999)):
        mdp = random_mdp(S, A, gamma=gamma, rng=np.random.default_rng(S))
        args = (np.ascontiguousarray(mdp.P), float(mdp.gamma), np.ascontiguousarray(mdp.r),
                np.ascontiguousarray(mdp.rho), np.empty((S, S)), np.empty(S))
        for seed in range(5):
            pi = training.softmax_probs(np.random.default_rng(seed).normal(scale=3, size=(S, A)))
            assert exact_value(pi, *args) == training.exact_J(mdp, pi)


@needs_numba
@pytest.mark.parametrize("A", (9, 130))
def test_fast_loop_equals_straightforward_with_many_actions(A):
    # 9 actions: the compiled iterate's pairwise row sums; 130: above its one block of 128,
    # where the loop keeps numpy's softmax
    mdp = random_mdp(4, A, gamma=0.95, rng=np.random.default_rng(A))
    est = estimators.make("ugpomdp")
    assert _same(*(_run(mdp, est, loop) for loop in training.LOOPS))


@needs_numba
def test_the_default_fast_loop_takes_the_compiled_iterate():
    # otherwise the bitwise comparisons above would not test it
    from tabular_mdps import SoftmaxPolicy as Pol

    _skip_unless_numpy_exp_is_libms()
    mdp = _mdp()
    pol = Pol(np.zeros(mdp.shape))
    fb = training._batches(mdp, estimators.make("ugpomdp"), 12, pol, "fast")
    assert training._compiled_softmax_agrees()
    assert fb.fused and fb.prepare_steps(mdp, training._ExactJ(mdp)) and fb._value


@needs_numba
def test_fast_loop_equals_straightforward_on_a_sparse_kernel_where_J_stays_with_scipy():
    # a sparse P: the compiled iterate draws the batch but J comes from the sparse resolvent
    mdp = _mdp(gamma=0.95).to_sparse()
    assert mdp.is_sparse
    pol = SoftmaxPolicy(np.zeros(mdp.shape))
    fb = training._batches(mdp, estimators.make("ugpomdp"), 12, pol, "fast")
    if training._compiled_softmax_agrees():
        assert fb.prepare_steps(mdp, training._ExactJ(mdp)) and not fb._value
    est = estimators.make("ugpomdp")
    assert _same(_run(mdp, est, "fast"), _run(mdp, est, "straightforward"))
