"""Tests of tabular_mdps.hessian: Hessian-vector products and ||hess J||_2 by Lanczos (Lemma 3).

The references are independent of the code under test: the dense complex-step Hessian
``policy_hessian`` (d complex gradients, each with its own factorisation) with LAPACK's
``eigvalsh``, and for MDPs too large for it the complex-step derivative of the exact gradient along
one direction (one complex solve, no shared factorisation).
"""

from __future__ import annotations

import numpy as np
import pytest

from tabular_mdps import (FiniteMDP, LogLinearPolicy, SoftmaxPolicy, gridworld, policy_gradient,
                          policy_hessian, random_mdp)
from tabular_mdps.evaluation import PolicyEvaluation
from tabular_mdps.hessian import (DENSE_HESSIAN_MAX_PARAMS, HessianOperator, hessian_norm,
                                  hessian_vector_product)
from upg_theory import checks


def _policy(mdp, scale, seed):
    return SoftmaxPolicy(scale * np.random.default_rng(seed).standard_normal((mdp.n_states, mdp.n_actions)))


def _transition_reward_mdp(seed=3):
    base = random_mdp(6, 3, gamma=0.9, rng=seed)
    R = np.random.default_rng(seed).uniform(-1.0, 1.0, (6, 3, 6))
    return FiniteMDP(base.P, R, base.rho, base.gamma)


# (mdp, logit scale): dense and sparse kernels, rewards on transitions, gamma up to 0.95 and
# near-deterministic policies (scale 10, where the Hessian is small and cancellation-prone)
CASES = {
    "dense_s6a3": (lambda: random_mdp(6, 3, gamma=0.9, rng=2), 1.0),
    "dense_s20a4_near_deterministic": (lambda: random_mdp(20, 4, gamma=0.95, branching=3, rng=0), 10.0),
    "sparse_s20a4": (lambda: random_mdp(20, 4, gamma=0.95, branching=3, rng=0, sparse=True), 3.0),
    "gridworld_5x5": (lambda: gridworld(5, slip=0.1, gamma=0.95), 1.0),
    "transition_rewards": (_transition_reward_mdp, 2.0),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_hessian_vector_products_equal_the_dense_complex_step_hessian(name):
    make, scale = CASES[name]
    mdp = make()
    pol = _policy(mdp, scale, seed=1)
    H = policy_hessian(mdp, pol)
    op = HessianOperator(mdp, pol)
    d = H.shape[0]
    cols = np.column_stack([op.matvec(e) for e in np.eye(d)])
    # both are exact to a few ulps of the gradient's scale, amplified by the conditioning of
    # I - gamma P_pi (at most (1+gamma)/(1-gamma) = 39 here); observed <= 3e-15 relative to max|H|
    np.testing.assert_allclose(cols, H, rtol=0, atol=1e-12 * np.abs(H).max())
    assert op.n_products == d


def test_hessian_vector_product_of_a_log_linear_policy_equals_dense_hessian_times_v():
    mdp = random_mdp(10, 3, gamma=0.9, rng=2)
    rng = np.random.default_rng(3)
    pol = LogLinearPolicy(rng.standard_normal((10, 3, 7)), rng.standard_normal(7))
    v = rng.standard_normal(7)
    H = policy_hessian(mdp, pol)
    # as above: exact to rounding on both sides (observed 1e-15 relative)
    np.testing.assert_allclose(hessian_vector_product(mdp, pol, v), H @ v, rtol=0,
                               atol=1e-12 * np.abs(H).max() * np.abs(v).sum())


# the reference's complex Krylov solve (tabular_mdps.linalg) splits M into real and imaginary
# parts through a scipy cast that warns; the code under test solves with real matrices only
@pytest.mark.filterwarnings("ignore:Casting complex values to real")
def test_hessian_vector_product_on_a_krylov_resolvent_equals_complex_step_gradient_derivative():
    # 2500 states with a random kernel: the evaluation uses the Krylov back end (no LU), and the
    # dense Hessian (7500 gradients) is out of reach; the reference is one complex-step gradient
    mdp = random_mdp(2500, 3, gamma=0.9, branching=3, rng=0)
    pol = _policy(mdp, 1.0, seed=0)
    assert PolicyEvaluation(mdp, pol).resolvent.method == "krylov"
    v = np.random.default_rng(1).standard_normal(mdp.n_states * mdp.n_actions)
    ref = policy_gradient(mdp, pol.with_params(pol.params + 1e-30j * v)).imag / 1e-30
    # each side's solves stop at a true relative residual of KRYLOV_RTOL = 1e-12, i.e. a relative
    # error of at most 1e-12 (1+gamma)/(1-gamma) = 1.9e-11 per solve; observed 6e-14
    np.testing.assert_allclose(hessian_vector_product(mdp, pol, v), ref, rtol=0,
                               atol=5e-11 * np.abs(ref).max())


def _lanczos_dense_pairs():
    for name in sorted(CASES):
        yield pytest.param(name, 0, id=f"{name}-policy0")
    for seed in range(2, 6):  # seeds whose most negative eigenvalue dominates (checked below)
        yield pytest.param("dense_s6a3_seed", seed, id=f"negative_dominant-{seed}")


@pytest.mark.parametrize("name,seed", list(_lanczos_dense_pairs()))
def test_lanczos_hessian_norm_equals_dense_eigvalsh_norm(name, seed):
    if name == "dense_s6a3_seed":
        mdp = random_mdp(6, 3, gamma=0.9, rng=seed)
        pol = _policy(mdp, 1.0, seed)
        eig = np.linalg.eigvalsh(policy_hessian(mdp, pol))
        assert -eig[0] > eig[-1]   # the norm is the magnitude of the most negative eigenvalue
    else:
        make, scale = CASES[name]
        mdp = make()
        pol = _policy(mdp, scale, seed=1)
    dense = hessian_norm(mdp, pol, method="dense")
    lanczos = hessian_norm(mdp, pol, method="lanczos")
    assert (dense.method, lanczos.method) == ("dense", "lanczos")
    # Lanczos converges: ARPACK was asked for LANCZOS_TOL = 1e-12; the true residual also carries
    # the products' rounding (observed <= 3e-15), so 1e-11 fails only if it did not converge
    assert lanczos.residual < 1e-11
    # Weyl: some eigenvalue lies within residual * |lambda| of the Ritz value, and the dense norm is
    # backward stable to ~1e-15; 1e-10 leaves a margin over both and is still 10x finer than the
    # smoothness check's rtol of 1e-9 against L
    assert lanczos.norm == pytest.approx(dense.norm, rel=1e-10)


def test_lanczos_residual_is_the_true_residual_of_its_ritz_pair():
    mdp = random_mdp(20, 4, gamma=0.95, branching=3, rng=0)
    pol = _policy(mdp, 1.0, seed=1)
    res = hessian_norm(mdp, pol, method="lanczos")
    H = policy_hessian(mdp, pol)
    eig = np.linalg.eigh(H)
    k = int(np.argmax(np.abs(eig.eigenvalues)))
    x = eig.eigenvectors[:, k]
    # the residual of the exact top eigenpair under the products is rounding (~1e-15): the
    # reported residual measures the same quantity at the Ritz pair, so both are tiny and the Ritz
    # value's error is below it (Weyl); 1e-11 as in the test above
    assert np.linalg.norm(H @ x - eig.eigenvalues[k] * x) / abs(eig.eigenvalues[k]) < 1e-11
    assert 0.0 <= res.residual < 1e-11
    assert abs(res.norm - abs(eig.eigenvalues[k])) <= max(res.residual, 1e-13) * res.norm


def test_lanczos_hessian_norm_is_zero_when_all_rewards_are_zero():
    # J = 0 for every theta, so every product is exactly 0 (no rounding: all inputs are 0)
    base = random_mdp(8, 3, gamma=0.9, rng=0)
    mdp = FiniteMDP(base.P, np.zeros((8, 3)), base.rho, base.gamma)
    res = hessian_norm(mdp, _policy(mdp, 1.0, 0), method="lanczos")
    assert (res.norm, res.residual, res.method) == (0.0, 0.0, "lanczos")


def test_hessian_norm_auto_is_dense_up_to_the_threshold_and_lanczos_above():
    mdp = random_mdp(6, 3, gamma=0.9, rng=2)
    pol = _policy(mdp, 1.0, 0)
    d = mdp.n_states * mdp.n_actions
    assert hessian_norm(mdp, pol).method == "dense"      # d = 18 <= DENSE_HESSIAN_MAX_PARAMS
    assert hessian_norm(mdp, pol, dense_max=d).method == "dense"
    above = hessian_norm(mdp, pol, dense_max=d - 1)
    assert above.method == "lanczos" and above.residual is not None
    assert DENSE_HESSIAN_MAX_PARAMS >= 196   # the built-in suite (CliffWalking, d = 196) stays dense


def test_hessian_norm_refuses_unknown_methods_and_lanczos_below_three_parameters():
    mdp = random_mdp(1, 2, gamma=0.5, rng=0)
    pol = _policy(mdp, 1.0, 0)
    with pytest.raises(ValueError, match="method must be one of"):
        hessian_norm(mdp, pol, method="power")
    with pytest.raises(ValueError, match="d >= 3"):
        hessian_norm(mdp, pol, method="lanczos")
    with pytest.raises(ValueError, match="complex parameters"):
        HessianOperator(mdp, pol.with_params(pol.params + 1e-30j))


def test_smoothness_check_on_the_lanczos_path_reports_its_residual_and_the_dense_verdict():
    mdp = random_mdp(20, 4, gamma=0.95, branching=3, rng=0)
    pol = _policy(mdp, 3.0, seed=2)
    dense = checks.smoothness_check(mdp, pol, hessian_method="dense").numbers
    lanczos = checks.smoothness_check(mdp, pol, hessian_method="lanczos")
    n = lanczos.numbers
    assert (dense["hessian_method"], dense["hessian_residual"]) == ("dense", None)
    assert n["hessian_method"] == "lanczos" and 0.0 <= n["hessian_residual"] < 1e-11  # as above
    assert "Lanczos, relative residual" in lanczos.detail
    # the same norm to the accuracy of the test above (1e-10), hence the same verdict
    assert n["hessian_norm"] == pytest.approx(dense["hessian_norm"], rel=1e-10)
    assert lanczos.verdict == checks.HOLDS
    # power check on this path: L scaled to half the Hessian norm is reported violated
    assert checks.smoothness_check(mdp, pol, hessian_method="lanczos",
                                   bound_scale=0.5 * dense["ratio"]).verdict == checks.VIOLATED
    with pytest.raises(ValueError, match="hessian_method"):
        checks.smoothness_check(mdp, pol, hessian_method="eig")
