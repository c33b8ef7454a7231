"""TrajectorySampler.update_policy: a sampler kept across PG iterates draws bitwise what a new
sampler for the new policy draws (the action table rewritten in place, by the compiled kernel or
by numpy), and the step-factor cache gives the list it replaced."""

from __future__ import annotations

import numpy as np
import pytest

from tabular_mdps import SoftmaxPolicy, random_mdp
from upg_theory import estimators, sampling

BACKENDS = ("numpy", "numba") if sampling.resolve_backend("auto") == "numba" else ("numpy",)


def _policies(S, A, n=4):
    out = []
    for k in range(n):
        th = np.random.default_rng(k).standard_normal((S, A)) * 3
        th[0] = np.linspace(-60, 60, A)        # near-deterministic row: underflowed probabilities
        th[1] = 0.0                            # ties: the stable order of equal columns
        out.append(SoftmaxPolicy(th))
    return out


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", ("two_stage", "joint"))
@pytest.mark.parametrize("name", ("ugpomdp", "qpgt"))
def test_updated_sampler_draws_bitwise_what_a_new_sampler_draws(backend, method, name):
    mdp = random_mdp(12, 5, gamma=0.9, rng=3)
    rule = estimators.make(name).rule(mdp)
    kept = sampling.TrajectorySampler(mdp, SoftmaxPolicy(np.zeros((12, 5))), method=method,
                                      backend=backend)
    for pol in _policies(12, 5):
        kept.update_policy(pol)
        new = sampling.TrajectorySampler(mdp, pol, method=method, backend=backend)
        if method == "two_stage":
            assert np.array_equal(kept._action.prob, new._action.prob)
            assert np.array_equal(kept._action.out, new._action.out)
            assert np.array_equal(kept._action.table.alias, new._action.table.alias)
            assert np.array_equal(kept._action.table.prob, new._action.table.prob)
        for reuse in (False, True):
            a = [(b.W.copy(), b.lengths) for b in kept.run(rule, 40, 7, reuse=reuse)]
            b = [(b.W, b.lengths) for b in new.run(rule, 40, 7)]
            assert all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])
                       for x, y in zip(a, b))


def test_updated_action_table_samples_the_new_policy_exactly():
    """Independent of the engine: the table's implied distribution is the policy (to the O(A)
    rounding of alias_table's normalisation, 1e-15 per entry)."""
    mdp = random_mdp(8, 4, gamma=0.9, rng=2)
    smp = sampling.TrajectorySampler(mdp, SoftmaxPolicy(np.zeros((8, 4))), n=8)
    for pol in _policies(8, 4):
        smp.update_policy(pol)
        assert np.max(np.abs(smp._action.table.implied() - pol.probs)) < 1e-15


def test_update_policy_refuses_another_shape():
    mdp = random_mdp(4, 2, gamma=0.9, rng=0)
    smp = sampling.TrajectorySampler(mdp, SoftmaxPolicy(np.zeros((4, 2))))
    with pytest.raises(ValueError, match="shape"):
        smp.update_policy(SoftmaxPolicy(np.zeros((4, 3))))


def test_step_factors_are_the_python_floats_of_the_list_they_replace():
    for beta, scale in ((0.99, 1.0), (0.95 ** 0.5, 20.0), (1.0, 1.0)):
        for L in (1, 7, 300, 1000):   # grown twice for the same key
            got = sampling._step_factors(beta, scale, L)
            assert got.tolist() == [scale * beta**t for t in range(L)]
