"""The per-MDP sampling tables (upg_theory.sampling.kernel_tables) are built once per MDP: a
sampler for a new policy -- one per PG iterate -- builds only the policy's own tables."""

from __future__ import annotations

import numpy as np
import pytest

from tabular_mdps import SoftmaxPolicy, random_mdp
from upg_theory.sampling import TrajectorySampler, _compiled_kernels, kernel_tables


def _two_policies(S=30, A=3):
    mdp = random_mdp(S, A, gamma=0.9, rng=0)
    rng = np.random.default_rng(1)
    return mdp, [SoftmaxPolicy(rng.standard_normal((S, A))) for _ in range(2)]


@pytest.mark.skipif(_compiled_kernels() is None, reason="numba is not installed")
def test_a_second_policy_reuses_the_kernel_arrays_of_the_first_compiled_sampler():
    mdp, (p1, p2) = _two_policies()
    s1 = TrajectorySampler(mdp, p1, method="two_stage", backend="numba")
    s2 = TrajectorySampler(mdp, p2, method="two_stage", backend="numba")
    a1, a2 = s1._kernel_args, s2._kernel_args
    # (K1, thr1, prob1, out1, alias1, direct1, extra1) are the kernel's: the same objects
    assert a1[2] == a2[2] and all(x is y for x, y in zip(a1[3:7], a2[3:7]))
    assert a1[8] is a2[8]
    assert a1[6].dtype == np.int32 and a1[6].size > 0       # the int32 aliases, built once
    assert a1[11] is not a2[11]                             # the policy's action table: its own
    assert kernel_tables(mdp).compiled_state(_compiled_kernels()) is kernel_tables(mdp).compiled_state(
        _compiled_kernels())


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_second_policy_reuses_the_state_alias_table(backend):
    if backend == "numba" and _compiled_kernels() is None:
        pytest.skip("numba is not installed")
    mdp, (p1, p2) = _two_policies()
    s1 = TrajectorySampler(mdp, p1, method="two_stage", backend=backend)
    s2 = TrajectorySampler(mdp, p2, method="two_stage", backend=backend)
    assert s1._state is s2._state is kernel_tables(mdp).state
    assert s1._action is not s2._action
