"""Exact moments of tabular policies on large sparse MDPs: selected inversion and sparse powers.

The paths under test (``tabular_mdps.selected_inverse``; the selected-inversion, column and
sparse-power branches of ``upg_theory.exact_moments``) are compared with computations that share
none of their algebra:

* ``np.linalg.inv`` of small dense matrices for the selected entries themselves;
* the dense path of the exact moments (the MDP stored densely: dense LU, S unit-column solves,
  dense matrix powers), already checked against enumeration and Monte Carlo in
  ``tests/test_exact_moments.py`` (not repeated here);
* at S*A >= 1e5, ``tabular_mdps.policy_gradient`` for the mean and SuperLU column solves for a
  random sample of states' selected entries.

Tolerances. Every quantity is a solution of ``(I - c P_pi) x = b`` (c <= gamma <= 0.95, condition
number <= (1 + c)/(1 - c) <= 39) or a product of stochastic matrices, computed in float64 by two
different elimination orders; their difference is ~1e-14 of the natural scale. 1e-10 relative to
that scale leaves four orders of magnitude of margin and is far below any algebraic error (a wrong
coefficient or a missed entry changes results at the percent level).
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from hypothesis import given, settings
from hypothesis import strategies as st

from tabular_mdps import FiniteMDP, SoftmaxPolicy, chain, gridworld, policy_gradient, random_mdp
from tabular_mdps.selected_inverse import (MIN_BLOCK, inverse_entries, level_blocks,
                                           triangular_inverse_entries)
from upg_theory import exact_moments as em

# Relative tolerance of the exact-vs-exact comparisons; see the module docstring.
RTOL = 1e-10


# ------------------------------------------------------------------------------------ helpers
def local_mdp(shape, gamma=0.9, seed=0, walls=(), transition=False, goals=None) -> FiniteMDP:
    """A sparse slippery gridworld with random rewards on pairs (or on transitions)."""
    mdp = gridworld(shape, slip=0.2, gamma=gamma, walls=list(walls), goals=goals, sparse=True)
    rng = np.random.default_rng(seed)
    if not transition:
        return mdp.with_rewards(rng.uniform(-1.0, 1.0, (mdp.n_states, mdp.n_actions)))
    P = mdp.P_matrix
    R = sp.csr_matrix((rng.uniform(-1.0, 1.0, P.nnz), P.indices, P.indptr), shape=P.shape)
    return FiniteMDP(P, R, mdp.rho, gamma)


def policy_for(mdp: FiniteMDP, seed: int = 1) -> SoftmaxPolicy:
    return SoftmaxPolicy(np.random.default_rng(seed).standard_normal((mdp.n_states,
                                                                      mdp.n_actions)))


def close(x, ref, scale):
    return np.max(np.abs(np.asarray(x) - np.asarray(ref))) <= RTOL * scale


GEOMETRIC = [
    ("ugpomdp", lambda m, p: em.ugpomdp_moments(m, p)),
    ("alpha_ugpomdp(0.5)", lambda m, p: em.alpha_ugpomdp_moments(m, p, 0.5)),
    ("qpgt", lambda m, p: em.qpgt_moments(m, p)),
    ("alpha_qpgt(0.3)", lambda m, p: em.alpha_qpgt_moments(m, p, 0.3)),
    ("rpg", lambda m, p: em.rpg_moments(m, p)),
]
FIXED = [
    ("gpomdp(H=7)", lambda m, p: em.gpomdp_moments(m, p, 7)),
    ("reinforce(H=7)", lambda m, p: em.reinforce_moments(m, p, 7)),
]


def assert_same_moments(m, ref):
    # scales: ||E g|| and E||g||^2 of the reference (both O(1) here); see RTOL
    assert close(m.mean, ref.mean, max(np.max(np.abs(ref.mean)), 1e-300))
    assert abs(m.second_moment - ref.second_moment) <= RTOL * abs(ref.second_moment)


# ------------------------------------------------------------------- selected inversion itself
@settings(max_examples=25, deadline=None)
@given(st.integers(2, 60), st.integers(1, 4), st.integers(1, MIN_BLOCK), st.integers(0, 2 ** 31))
def test_selected_inverse_entries_equal_the_dense_inverse(n, k, min_block, seed):
    """Random sparse non-symmetric matrices with unit-graph bandwidth k (after a random
    relabelling), diagonally dominant; every entry on the pattern and its transpose."""
    rng = np.random.default_rng(seed)
    offsets = range(-k, k + 1)
    M = sp.diags([rng.uniform(-1, 1, n - abs(o)) * (rng.random(n - abs(o)) < 0.7) for o in offsets],
                 list(offsets), format="csr")
    M = M + sp.diags(2.0 * k + 1.0 + rng.random(n))
    relabel = rng.permutation(n)
    M = M[relabel][:, relabel].tocsr()
    perm, bounds = level_blocks(M, min_block)
    assert np.array_equal(np.sort(perm), np.arange(n))
    rows, cols = M.nonzero()
    rows, cols = np.concatenate([rows, cols]), np.concatenate([cols, rows])
    inv = np.linalg.inv(M.toarray())
    vals = inverse_entries(M, rows, cols, perm, bounds)
    # M is diagonally dominant (condition number < 3): rounding ~1e-15 of max |inv| ~ 1
    assert np.max(np.abs(vals - inv[rows, cols])) <= 1e-12


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 50), st.integers(1, 3), st.integers(1, 12), st.booleans(),
       st.integers(0, 2 ** 31))
def test_triangular_selected_inverse_equals_the_dense_inverse(n, k, min_block, same, seed):
    """``B = [[A, C], [0, D]]`` with random banded A, D (diagonally dominant) and C of the same
    band, after a random relabelling; entries of A^-1, D^-1 and -A^-1 C D^-1 on the pattern."""
    rng = np.random.default_rng(seed)
    k = min(k, n - 1)
    offsets = list(range(-k, k + 1))

    def banded(diag):
        M = sp.diags([rng.uniform(-1, 1, n - abs(o)) for o in offsets], offsets, format="csr")
        return M + sp.diags(diag * (2.0 * k + 1.0 + rng.random(n)))
    relabel = rng.permutation(n)
    A, C = (banded(d)[relabel][:, relabel].tocsr() for d in (1.0, 0.0))
    D = A if same else banded(1.0)[relabel][:, relabel].tocsr()
    perm, bounds = level_blocks(A + abs(C) + abs(D), min_block)
    rows, cols = (A + abs(C) + abs(D)).nonzero()
    got = triangular_inverse_entries(A, C, D, [("A", rows, cols), ("D", rows, cols),
                                               ("W", rows, cols)], perm, bounds)
    Bi = np.linalg.inv(np.block([[A.toarray(), C.toarray()], [np.zeros((n, n)), D.toarray()]]))
    # A, D diagonally dominant (condition < 3), |C| <= 2k + 1: entries O(1), rounding ~1e-15
    for v, ref in zip(got, (Bi[rows, cols], Bi[n + rows, n + cols], Bi[rows, n + cols])):
        assert np.max(np.abs(v - ref)) <= 1e-12


def test_level_blocks_make_every_edge_join_equal_or_consecutive_blocks():
    """A grid with walls, plus isolated states and a second component (several BFS roots)."""
    mdp = gridworld((9, 13), walls=[(2, 2), (2, 3), (5, 7)], sparse=True)
    G = sp.block_diag([mdp.P_matrix[::4], sp.identity(5), chain(30, sparse=True).P_matrix[::2]])
    perm, bounds = level_blocks(G, 7)
    n = G.shape[0]
    assert np.array_equal(np.sort(perm), np.arange(n))
    assert np.all(np.diff(bounds) >= 1) and bounds[0] == 0 and bounds[-1] == n
    inv = np.empty(n, dtype=int)
    inv[perm] = np.arange(n)
    r, c = G.nonzero()
    blk = lambda v: np.searchsorted(bounds, inv[v], side="right") - 1
    assert np.max(np.abs(blk(r) - blk(c))) <= 1
    assert np.all(np.diff(bounds)[:-1] >= 7)           # merged up to min_block except the last


def test_entries_outside_the_band_are_refused():
    M = sp.identity(200, format="csr") + sp.diags([0.1 * np.ones(199)], [1])
    perm, bounds = level_blocks(M, 4)
    with pytest.raises(ValueError, match="outside the block tridiagonal band"):
        inverse_entries(M, [int(perm[0])], [int(perm[-1])], perm, bounds)


# ------------------------------------------------- geometric horizons: sparse paths vs dense path
@pytest.mark.parametrize("case", ["grid", "grid_transition_rewards", "chain", "two_goal_grid",
                                  "split_grid", "gamma_0"])
def test_selected_inversion_path_equals_the_dense_path(case):
    """S ~ 200-400 sparse MDPs, where the selected-inversion path is the cheaper one and is
    taken; the dense-stored MDP takes the dense-LU column path. ``split_grid``: a wall column
    cuts the grid in two components (two breadth-first roots)."""
    if case == "chain":
        base = chain(300, gamma=0.9, sparse=True)
        mdp = base.with_rewards(np.random.default_rng(3).uniform(-1, 1, (300, 2)))
    elif case == "split_grid":
        mdp = local_mdp((14, 21), walls=[(i, 10) for i in range(14)], gamma=0.95)
    elif case == "gamma_0":
        mdp = local_mdp((14, 20), gamma=0.0)
    else:
        mdp = local_mdp((14, 20), walls=[(3, 3), (3, 4), (7, 11)],
                        transition=case == "grid_transition_rewards",
                        goals=[(13, 19), (0, 19)] if case == "two_goal_grid" else None)
    pol = policy_for(mdp)
    assert em._selected_plan(em._Model(mdp, pol)) is not None      # the path under test
    dense = mdp.to_dense()
    for _, fn in GEOMETRIC:
        assert_same_moments(fn(mdp, pol), fn(dense, pol))


@settings(max_examples=15, deadline=None)
@given(rows=st.integers(1, 9), cols=st.integers(2, 9), slip=st.floats(0.0, 1.0),
       gamma=st.sampled_from([0.0, 0.5, 0.9, 0.99]), alpha=st.sampled_from([0.0, 0.3, 0.9]),
       wall_density=st.sampled_from([0.0, 0.3]), transition=st.booleans(),
       min_block=st.integers(1, 12), logit_scale=st.sampled_from([0.0, 1.0, 8.0]),
       seed=st.integers(0, 2 ** 31))
def test_selected_inversion_equals_the_dense_path_on_random_gridworlds(
        rows, cols, slip, gamma, alpha, wall_density, transition, min_block, logit_scale, seed):
    """Random slippery gridworlds (random walls: several components, isolated cells), rewards on
    pairs or transitions, near-deterministic policies; many small blocks (forced)."""
    base = gridworld((rows, cols), slip=slip, gamma=gamma, wall_density=wall_density, rng=seed,
                     sparse=True)
    rng = np.random.default_rng(seed)
    P = base.P_matrix
    r = (sp.csr_matrix((rng.uniform(-1, 1, P.nnz), P.indices, P.indptr), shape=P.shape)
         if transition else rng.uniform(-1, 1, (base.n_states, base.n_actions)))
    mdp = FiniteMDP(P, r, base.rho, gamma)
    pol = SoftmaxPolicy(logit_scale * rng.standard_normal((mdp.n_states, mdp.n_actions)))
    ref = [em.alpha_ugpomdp_moments(mdp.to_dense(), pol, alpha)]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(em, "DENSE_FACTOR_MAX_STATES", 0)         # selected inversion at any size
        mp.setattr(em, "SELECTED_MIN_BLOCK", min_block)
        assert em._selected_plan(em._Model(mdp, pol)) is not None
        got = [em.alpha_ugpomdp_moments(mdp, pol, alpha)]
    for m, r_ in zip(got, ref):
        # scale of E||g||^2: r_max^2 G^2 / (1-gamma)^3 (1-c) with G^2 <= 2 (tabular scores)
        scale = 2.0 / ((1.0 - gamma) ** 3 * (1.0 - gamma ** (1.0 + alpha)))
        assert abs(m.second_moment - r_.second_moment) <= RTOL * scale
        assert close(m.mean, r_.mean, np.sqrt(2.0) / (1.0 - gamma) ** 2)


def test_superlu_column_path_equals_the_dense_path(monkeypatch):
    """The column path of a sparse MDP (SuperLU, chunked unit right-hand sides), forced by
    disabling selected inversion and dense factorisation, with several chunks."""
    mdp = local_mdp((12, 17), transition=True)
    pol = policy_for(mdp, 4)
    ref = [fn(mdp.to_dense(), pol) for _, fn in GEOMETRIC[:2]]
    monkeypatch.setattr(em, "SELECTED_INVERSE_MAX_FLOPS", 0.0)
    monkeypatch.setattr(em, "DENSE_FACTOR_MAX_STATES", 0)
    monkeypatch.setattr(em, "CHUNK_ENTRIES", 204 * 37)              # 37 states per chunk
    for (_, fn), r in zip(GEOMETRIC[:2], ref):
        assert_same_moments(fn(mdp, pol), r)


def test_column_path_beyond_its_work_limit_is_refused_in_one_line(monkeypatch):
    mdp = local_mdp((12, 17))
    pol = policy_for(mdp, 4)
    monkeypatch.setattr(em, "SELECTED_INVERSE_MAX_FLOPS", 0.0)
    monkeypatch.setattr(em, "DENSE_FACTOR_MAX_STATES", 0)
    monkeypatch.setattr(em, "COLUMN_PATH_MAX_FLOPS", 1e6)
    with pytest.raises(ValueError) as err:
        em.alpha_ugpomdp_moments(mdp, pol, 0.5)
    assert "\n" not in str(err.value) and "refused above 1e+06 flops" in str(err.value)
    em.qpgt_moments(mdp, pol)                    # needs no columns: still computed


def test_tabular_moments_on_a_krylov_only_mdp_are_refused_in_one_line():
    """A sparse Garnet kernel with 5000 states has no narrow levels and no affordable LU."""
    mdp = random_mdp(5000, 2, gamma=0.9, branching=3, rng=0, sparse=True)
    pol = policy_for(mdp)
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as err:
        em.ugpomdp_moments(mdp, pol)
    msg = str(err.value)
    assert "\n" not in msg and "Krylov" in msg and str(em.DENSE_FACTOR_MAX_STATES) in msg
    assert time.perf_counter() - t0 < 30.0       # refused up front, not after S solves (~minutes)
    m = em.qpgt_moments(mdp, pol)                # the Q-PGT family needs no selected entries
    G = policy_gradient(mdp, pol)
    # Krylov solves to relative residual 1e-12 (error <= 1e-12 (1+g)/(1-g) ~ 2e-11 of the scale)
    assert close(m.mean, G, np.max(np.abs(G)) * 1e2)


def test_moments_at_sa_1e4_equal_the_column_path_and_the_exact_gradient(monkeypatch):
    """S*A = 10^4 (a 50 x 50 gridworld) in the default suite: selected inversion vs SuperLU
    columns (a different algorithm on the same sparse kernel) and E[g] vs policy_gradient."""
    mdp = local_mdp(50, gamma=0.9, seed=5)
    pol = policy_for(mdp, 6)
    fast = em.alpha_ugpomdp_moments(mdp, pol, 0.4)
    G = policy_gradient(mdp, pol)
    assert close(fast.mean, G, np.max(np.abs(G)))
    monkeypatch.setattr(em, "SELECTED_INVERSE_MAX_FLOPS", 0.0)
    monkeypatch.setattr(em, "DENSE_FACTOR_MAX_STATES", 0)
    cols = em.alpha_ugpomdp_moments(mdp, pol, 0.4)
    assert_same_moments(fast, cols)


# ------------------------------------------------------------------- fixed horizons: sparse powers
@pytest.mark.parametrize("transition", [False, True])
def test_sparse_powers_path_equals_the_dense_path(monkeypatch, transition):
    mdp = local_mdp((10, 21), transition=transition)
    pol = policy_for(mdp, 2)
    ref = [fn(mdp.to_dense(), pol) for _, fn in FIXED]
    monkeypatch.setattr(em, "FIXED_HORIZON_POWER_MAX_DENSITY", 1.0)  # keep the powers sparse
    calls = []
    real = em._power_columns_sparse
    monkeypatch.setattr(em, "_power_columns_sparse",
                        lambda *a: calls.append(1) or real(*a))
    for (_, fn), r in zip(FIXED, ref):
        assert_same_moments(fn(mdp, pol), r)
    assert calls and all(calls)


def test_filled_in_powers_fall_back_to_dense_columns_or_are_refused(monkeypatch):
    mdp = local_mdp((10, 21))
    pol = policy_for(mdp, 2)
    ref = em.gpomdp_moments(mdp.to_dense(), pol, 7)
    monkeypatch.setattr(em, "FIXED_HORIZON_POWER_MAX_NNZ", 1000)     # fills in at once
    assert_same_moments(em.gpomdp_moments(mdp, pol, 7), ref)        # S <= DENSE_...: columns
    monkeypatch.setattr(em, "DENSE_FACTOR_MAX_STATES", 100)
    with pytest.raises(ValueError) as err:
        em.gpomdp_moments(mdp, pol, 7)
    assert "\n" not in str(err.value) and "refused above 100 states" in str(err.value)


# ----------------------------------------------------------------------------- S*A >= 1e5
@pytest.mark.slow
def test_tabular_moments_at_sa_1e5_are_exact_and_memory_bounded():
    """A 160 x 160 slippery gridworld (S = 25,600, S*A = 102,400).

    Checks: E[g] of alpha-UGPOMDP equals ``policy_gradient`` (its own SuperLU solves); the
    selected entries at 16 random states equal those from SuperLU solves with the unit columns
    (an independent route to the same entries); E||g||^2 > ||E g||^2; and the traced peak memory
    stays below 512 MiB, while one S x S float64 array would take 4.9 GiB.
    """
    mdp = local_mdp(160, gamma=0.9, seed=7)
    pol = policy_for(mdp, 8)
    S, A = mdp.n_states, mdp.n_actions
    assert S * A >= 10 ** 5
    tracemalloc.start()
    try:
        m = em.alpha_ugpomdp_moments(mdp, pol, 0.5)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # measured ~140 MiB (stored inverse blocks ~ 3 * 8 sum_i b_i^2 bytes plus O(S A) arrays);
    # 512 MiB leaves 3.5x margin and is a tenth of one S x S float64 array (4.9 GiB)
    assert peak < 2 ** 29 < S * S * 8 / 8
    G = policy_gradient(mdp, pol)
    assert close(m.mean, G, np.max(np.abs(G)))
    assert m.second_moment > m.mean @ m.mean
    # selected entries at random states against SuperLU unit-column solves
    model = em._Model(mdp, pol)
    hz = em.geometric_horizon(mdp.gamma, 0.5)
    eta_g, eta_c, zeta = em._selected_entries(model, hz, em._selected_plan(model))
    states = np.random.default_rng(0).choice(S, 16, replace=False)
    E = np.zeros((S, states.size))
    E[states, np.arange(states.size)] = 1.0
    I = sp.identity(S, format="csc")
    Ng = spla.splu((I - mdp.gamma * model.P_pi).tocsc()).solve(E)
    lu_c = spla.splu((I - hz.c * model.P_pi).tocsc())
    Nc = lu_c.solve(E)
    W = lu_c.solve(np.asarray(model.cross_kernel() @ Ng))
    P3 = [model.P[states * A + a] for a in range(A)]
    for X, got, scale in ((Ng, eta_g, 1 / (1 - mdp.gamma)), (Nc, eta_c, 1 / (1 - hz.c)),
                          (W, zeta, 1 / ((1 - mdp.gamma) * (1 - hz.c)))):
        want = np.stack([np.einsum("jt,tj->j", P3[a].toarray(), X) for a in range(A)], axis=1)
        assert close(got[states], want, scale)     # scale: ||N||_inf (times ||P_r|| <= 1)


@pytest.mark.slow
def test_fixed_horizon_power_entries_at_sa_1e5_equal_vector_recursions():
    """The sparse powers at S*A = 102,400 (160 x 160 gridworld, H = 10): own-state entries of
    ``P P_pi^k`` and ``P T~_k`` at 12 random states equal those from the column vectors
    ``P_pi^k e_s`` and ``T~_k e_s`` propagated one by one; GPOMDP's traced peak stays < 1 GiB."""
    mdp = local_mdp(160, gamma=0.9, seed=9)
    pol = policy_for(mdp, 10)
    S, A, H, delta = mdp.n_states, mdp.n_actions, 10, mdp.gamma
    model = em._Model(mdp, pol)
    P_r = sp.csr_matrix(model.cross_kernel())
    e, _, f = em._power_columns_sparse(model, delta, H, P_r)
    states = np.random.default_rng(1).choice(S, 12, replace=False)
    for s in states:
        u = np.zeros(S)
        u[s] = 1.0
        w = P_r @ u
        rows = model.P[s * A:(s + 1) * A]
        for k in range(H):
            if k:
                u = model.P_pi @ u
                w = delta * (model.P_pi @ w) + P_r @ u
            # entries are probabilities (<= 1) and T~_k <= r_max (k + 1): rounding ~1e-15
            assert close(e[s, :, k], rows @ u, 1.0)
            assert close(f[s, :, k], rows @ w, k + 1.0)
    tracemalloc.start()
    try:
        m = em.gpomdp_moments(mdp, pol, H)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2 ** 30 and m.second_moment > m.mean @ m.mean
