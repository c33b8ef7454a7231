"""Classic MDPs: RiverSwim chain, gridworld (golden test vs Sutton & Barto), Gymnasium conversion."""

from __future__ import annotations

import numpy as np
import pytest
import sympy

import warnings

from hypothesis import given
from hypothesis import strategies as st

from tabular_mdps import (MDPValidationError, TimeLimitIgnoredWarning, chain, evaluate,
                          from_gymnasium, grid_cells, gridworld, import_gymnasium, optimal_value,
                          uniform_policy)

# ------------------------------------------------------------------ RiverSwim chain


def test_default_chain_is_strehl_littman_riverswim():
    """The six-state RiverSwim of Strehl & Littman (2008), written out from its description:
    left = deterministic move left (stay at 0); right = 0.3 up / 0.6 stay / 0.1 down in the middle,
    0.7 stay / 0.3 up at state 0, 0.3 stay / 0.7 down at state 5; reward 5 for left at 0 and 10000
    on the right-action self-loop at 5; start uniformly in states 1, 2."""
    mdp = chain()
    P = np.zeros((6, 2, 6))
    for s in range(6):
        P[s, 0, max(s - 1, 0)] = 1.0
    P[0, 1, 0], P[0, 1, 1] = 0.7, 0.3
    for s in range(1, 5):
        P[s, 1, s - 1], P[s, 1, s], P[s, 1, s + 1] = 0.1, 0.6, 0.3
    P[5, 1, 4], P[5, 1, 5] = 0.7, 0.3
    # 0.6 is stored as 1 - 0.3 - 0.1 (= 0.6000000000000001): 1 ulp
    np.testing.assert_allclose(mdp.P, P, rtol=0, atol=2e-16)
    r = np.zeros((6, 2))
    r[0, 0], r[5, 1] = 5.0, 0.3 * 10_000
    np.testing.assert_array_equal(mdp.r, r)
    np.testing.assert_array_equal(mdp.rho, [0, 0.5, 0.5, 0, 0, 0])
    assert mdp.gamma == 0.95


def test_chain_options_set_rewards_start_and_storage_and_bad_options_are_rejected():
    osband = chain(10, small_reward=0.005, large_reward=1.0, rho=np.eye(10)[0])
    assert osband.shape == (10, 2) and osband.r[0, 0] == 0.005 and osband.r[9, 1] == 0.3
    two = chain(2)
    np.testing.assert_array_equal(two.rho, [0.0, 1.0])
    assert chain(2500).is_sparse and not chain(2000).is_sparse       # CSR above 2000 states
    np.testing.assert_array_equal(chain(50, sparse=True).to_dense().P, chain(50).P)
    with pytest.raises(ValueError, match="n_states is 1, expected >= 2"):
        chain(1)
    with pytest.raises(ValueError, match="p_right \\+ p_left <= 1"):
        chain(5, p_right=0.8, p_left=0.3)
    with pytest.raises(MDPValidationError, match="gamma is 1.0"):
        chain(5, gamma=1.0)


# ------------------------------------------------------------------ gridworld
def _exact_undiscounted_values(P: np.ndarray, pi: np.ndarray, r: np.ndarray, terminal):
    """v = (I - Q)^{-1} r_pi on transient states and E[T^2], in exact rational arithmetic (sympy).

    ``E[T] = N 1`` and ``E[T^2] = (2N - I) N 1`` with ``N = (I - Q)^{-1}`` (Kemeny & Snell, Finite
    Markov Chains, 1960, Theorem 3.3.5). Probabilities here are multiples of 1/4, so the float
    inputs convert to rationals exactly.
    """
    S = P.shape[0]
    trans = [s for s in range(S) if s not in terminal]
    P_pi = np.einsum("sa,sat->st", pi, P)
    Q = sympy.Matrix([[sympy.Rational(P_pi[i, j]).limit_denominator(64) for j in trans] for i in trans])
    rr = sympy.Matrix([sympy.Rational(np.sum(pi[i] * r[i])).limit_denominator(64) for i in trans])
    N = (sympy.eye(len(trans)) - Q).inv()
    v = N * rr
    ones = sympy.ones(len(trans), 1)
    t2 = (2 * N - sympy.eye(len(trans))) * N * ones
    full_v, full_t2 = [0] * S, [0] * S
    for k, s in enumerate(trans):
        full_v[s], full_t2[s] = v[k], t2[k]
    return full_v, full_t2


def test_sutton_barto_example_4_1_random_policy_values():
    """Golden test: Sutton & Barto, Reinforcement Learning: An Introduction (2nd ed., 2018),
    Example 4.1 / Figure 4.1 (k = infinity): 4x4 grid, terminal corners, reward -1 per step,
    equiprobable random policy, undiscounted. Published v_pi (row-major):
    0 -14 -20 -22 / -14 -18 -20 -20 / -20 -20 -18 -14 / -22 -20 -14 0.

    Our model is discounted (gamma < 1). Two checks: (a) the exact undiscounted values of the same
    kernel, solved in rational arithmetic, are exactly the published integers; (b) the discounted
    values with gamma = 1 - 1e-9 are within the discount bias ``|V_gamma - v| <= (1-gamma) E[T^2]/2``
    (since ``0 <= T - (1-gamma^T)/(1-gamma) <= (1-gamma) T(T-1)/2``) plus rounding of them.
    """
    published = np.array([[0, -14, -20, -22],
                          [-14, -18, -20, -20],
                          [-20, -20, -18, -14],
                          [-22, -20, -14, 0]], dtype=float)
    g = 1.0 - 1e-9
    mdp = gridworld(4, goals=[(0, 0), (3, 3)], step_reward=-1.0, goal_reward=0.0, gamma=g)
    pi = uniform_policy(16, 4)
    v_exact, t2 = _exact_undiscounted_values(mdp.P, pi.probs, mdp.r, terminal={0, 15})
    assert [int(x) for x in v_exact] == published.ravel().astype(int).tolist()
    assert all(sympy.Rational(x).q == 1 for x in v_exact)          # exactly integers
    V = evaluate(mdp, pi).V
    bias = (1 - g) * np.array([float(x) for x in t2]) / 2
    # rounding: cond(I - gamma P_pi) on transient states ~ max E[T] ~ 22 (terminal rows have zero
    # reward, so their 1/(1-gamma) conditioning does not enter), i.e. ~22 * 22 * eps ~ 1e-13;
    # measured excess over the bias 2e-14. 1e-11 (tightened from 1e-9) keeps ~400x margin
    assert np.all(np.abs(V - published.ravel()) <= bias + 1e-11)
    assert np.max(bias) < 1e-5                                     # the check is not vacuous


def test_gridworld_slip_walls_goal_and_rewards():
    mdp = gridworld((3, 4), slip=0.2, goal_reward=2.0, step_reward=-0.1, walls=[(1, 1)], gamma=0.9)
    cells = grid_cells((3, 4), walls=[(1, 1)])
    assert mdp.shape == (11, 4) and len(cells) == 11 and (1, 1) not in cells
    idx = {c: k for k, c in enumerate(cells)}
    s = idx[(1, 2)]                                  # up: (0,2), right: (1,3), down: (2,2), left: wall
    # kernel entries and expected rewards are formed from slip = 0.2 by a few float operations
    # on both sides (values <= 2): at most a few ulps apart, so 1e-15 absolute
    np.testing.assert_allclose(mdp.P[s, 0, idx[(0, 2)]], 1 - 0.75 * 0.2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(mdp.P[s, 0, idx[(1, 2)]], 0.05, rtol=0, atol=1e-15)  # slip into wall
    goal = idx[(2, 3)]
    np.testing.assert_array_equal(mdp.P[goal, :, goal], 1.0)    # absorbing
    np.testing.assert_array_equal(mdp.r[goal], 0.0)
    near = idx[(1, 3)]                               # down enters the goal w.p. 1 - 0.15 = 0.85
    np.testing.assert_allclose(mdp.r[near, 2], -0.1 + 2.0 * 0.85, rtol=0, atol=1e-15)
    np.testing.assert_allclose(mdp.r[near, 0], -0.1 + 2.0 * 0.05, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(mdp.rho, np.eye(11)[0])
    # the optimal policy from the start reaches the goal: J* > 0 with these rewards
    assert optimal_value(mdp, "pi").J_star > 0


def test_gridworld_random_walls_are_seeded_and_spare_start_and_goal():
    a = gridworld(8, wall_density=0.3, rng=5)
    b = gridworld(8, wall_density=0.3, rng=5)
    c = gridworld(8, wall_density=0.3, rng=6)
    np.testing.assert_array_equal(a.P, b.P)
    assert a.shape != c.shape or not np.array_equal(a.P, c.P)
    assert a.n_states < 64                                 # some walls were drawn
    uni = gridworld(3, start="uniform", goals=[(0, 0)])
    # 1/8 is exact in binary; normalising 8 equal weights may cost 1 ulp of 0.125 (2.8e-17)
    np.testing.assert_allclose(uni.rho, np.r_[0.0, np.full(8, 1 / 8)], rtol=0, atol=1e-16)


@pytest.mark.parametrize("kwargs", [
    dict(size=5, slip=0.1),
    dict(size=(3, 4), slip=0.2, goal_reward=2.0, step_reward=-0.1, walls=[(1, 1)]),
    dict(size=9, slip=0.3, wall_density=0.3, rng=5, goals=[(0, 8), (8, 8)], start="uniform"),
])
def test_sparse_gridworld_has_the_dense_kernel_and_rewards(kwargs):
    dense, sparse = gridworld(**kwargs), gridworld(**kwargs, sparse=True)
    assert sparse.is_sparse and not dense.is_sparse
    # both sum the same few probabilities (<= 1), possibly in another order: a few ulps, so 1e-15
    np.testing.assert_allclose(sparse.P_matrix.toarray(), dense.P_matrix, rtol=0, atol=1e-15)
    np.testing.assert_allclose(sparse.r, dense.r, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(sparse.rho, dense.rho)


def test_large_gridworld_is_sparse_by_default():
    mdp = gridworld(50)                              # 2500 states: dense would be 200 MB
    assert mdp.is_sparse and mdp.P_matrix.nnz <= 4 * 2500 * 4


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(slip=1.5), "slip is 1.5"),
    (dict(goals=[(5, 5)]), r"goals contains \(5, 5\), outside the 4x4 grid"),
    (dict(goals=[]), "goals is empty"),
    (dict(walls=[(0, 0)]), r"start cell \(0, 0\) is a wall"),
    (dict(walls=[(3, 3)]), r"goals cell \(3, 3\) is a wall"),
    (dict(wall_density=1.0), "wall_density is 1.0"),
    (dict(start="middle"), "start is 'middle'"),
    (dict(size=0), "size is 0"),
])
def test_gridworld_argument_errors(kwargs, pattern):
    kwargs = {"size": 4, **kwargs}
    with pytest.raises(ValueError, match=pattern):
        gridworld(**kwargs)


# ------------------------------------------------------------------ Gymnasium conversion
class _FakeToyText:
    """Stands in for a Gymnasium toy-text env: ``unwrapped.P[s][a] = [(p, s', r, terminated)]``.

    A 2x2 slippery FrozenLake (F F / H G) built by FrozenLake's rule: the intended move and the two
    perpendicular ones with probability 1/3 each (duplicates where moves hit the border), reward 1
    on entering G, H and G terminal with self-loop rows [(1.0, s, 0, True)].
    """

    def __init__(self, slippery=True, with_isd=True):
        moves = {0: (0, -1), 1: (1, 0), 2: (0, 1), 3: (-1, 0)}           # left, down, right, up
        self.P = {}
        for s in range(4):
            row, col = divmod(s, 2)
            self.P[s] = {}
            for a in range(4):
                if s in (2, 3):
                    self.P[s][a] = [(1.0, s, 0.0, True)]
                    continue
                entries = []
                for b in ([(a - 1) % 4, a, (a + 1) % 4] if slippery else [a]):
                    dr, dc = moves[b]
                    nr, nc = min(max(row + dr, 0), 1), min(max(col + dc, 0), 1)
                    nxt = 2 * nr + nc
                    entries.append((1.0 / 3 if slippery else 1.0, nxt, float(nxt == 3), nxt in (2, 3)))
                self.P[s][a] = entries
        if with_isd:
            self.initial_state_distrib = np.array([1.0, 0.0, 0.0, 0.0])

    @property
    def unwrapped(self):
        return self


class _Table:
    """Any table ``P[s][a]``, with an optional ``TimeLimit``-like wrapper around it."""

    def __init__(self, P, isd=None):
        self.P = P
        if isd is not None:
            self.initial_state_distrib = np.asarray(isd, dtype=float)

    @property
    def unwrapped(self):
        return self


class _TimeLimit:
    """Mimics ``gymnasium.wrappers.TimeLimit``: ``_max_episode_steps`` and the wrapped ``env``."""

    def __init__(self, env, T):
        self.env, self._max_episode_steps = env, T

    @property
    def unwrapped(self):
        return self.env.unwrapped


def _table_value(table, pi, gamma, depth):
    """Expected discounted return of ``depth`` steps from each state, read off the env's table.

    Dynamic programming over the table itself (``V_d(s) = sum_a pi sum_entries p (r + gamma
    [not terminated] V_{d-1}(s'))``): no sink, no merging -- independent of the conversion.
    """
    S = len(table)
    V = np.zeros(S)
    for _ in range(depth):
        V = np.array([sum(pi[s, a] * sum(p * (r + (0.0 if done else gamma * V[n]))
                                          for p, n, r, done in table[s][a])
                          for a in range(len(table[s]))) for s in range(S)])
    return V


def test_from_gymnasium_terminated_transitions_enter_one_sink_with_their_rewards():
    mdp = from_gymnasium(_FakeToyText(), gamma=0.9)
    assert mdp.shape == (5, 4) and mdp.has_transition_rewards        # 4 env states + the sink
    # state 0, left: slips down into H (terminated -> sink), left and up stay at 0
    # (merged duplicates: 1/3 + 1/3 in float is within 1 ulp of 2/3; atol 1e-15)
    np.testing.assert_allclose(mdp.P[0, 0], [2 / 3, 0, 0, 0, 1 / 3], rtol=0, atol=1e-15)
    # state 1, down: slips right (stay 1), down into G (reward 1, terminated -> sink), left (-> 0)
    np.testing.assert_allclose(mdp.P[1, 1], [1 / 3, 1 / 3, 0, 0, 1 / 3], rtol=0, atol=1e-15)
    assert mdp.R[1, 1, 4] == 1.0 and mdp.R[1, 1, 0] == 0.0
    assert abs(mdp.r[1, 1] - 1 / 3) <= 1e-16 and abs(mdp.r2[1, 1] - 1 / 3) <= 1e-16  # 1 ulp
    np.testing.assert_array_equal(mdp.P[4, :, 4], 1.0)                # the sink: absorbing,
    np.testing.assert_array_equal(mdp.R[4], 0.0)                      # zero reward
    np.testing.assert_array_equal(mdp.P[2, :, 4], 1.0)                # H's own row ends at once
    np.testing.assert_array_equal(mdp.rho, [1, 0, 0, 0, 0])


def test_from_gymnasium_state_entered_terminally_and_not_keeps_its_meaning():
    """Taxi's drop-off: state 1 is entered terminally (action 0, +5) and by an ordinary move
    (action 1, -1); only the transition ends the episode, state 1 goes on (back to 0, -1)."""
    table = {0: {0: [(1.0, 1, 5.0, True)], 1: [(1.0, 1, -1.0, False)]},
             1: {0: [(1.0, 0, -1.0, False)], 1: [(1.0, 0, -1.0, False)]}}
    imp = import_gymnasium(_Table(table), gamma=0.9)
    assert imp.sink == 2 == imp.mdp.n_states - 1 and imp.horizon is None
    pi = np.array([[0.25, 0.75], [0.5, 0.5]])
    V = evaluate(imp.mdp, _fixed_policy(imp.lift(pi))).V
    # 400 steps of DP: truncation error <= 0.9**400 * 5 / 0.1 ~ 2e-17; rounding of two 3x3
    # solves ~1e-15 on values ~10: 1e-12
    np.testing.assert_allclose(V[:2], _table_value(table, pi, 0.9, 400), rtol=0, atol=1e-12)
    # the old state-terminal model (state 1 absorbing, r = 0) gives V(1) = 0
    assert abs(V[1]) > 1.0


def _fixed_policy(pi):
    """A softmax policy with exactly these probabilities (log-probabilities as logits)."""
    from tabular_mdps import SoftmaxPolicy

    pi = np.asarray(pi, dtype=float)
    return SoftmaxPolicy(np.log(np.where(pi > 0, pi, 1e-300)))


@st.composite
def _toy_tables(draw):
    """Random toy-text tables: 1-4 states, 1-3 actions, 1-3 listed outcomes per pair (duplicates
    allowed), rewards in {-1, 0, 2} per outcome (the same for equal (s', terminated)), random
    termination flags."""
    S = draw(st.integers(1, 4))
    A = draw(st.integers(1, 3))
    rew = draw(st.lists(st.sampled_from([-1.0, 0.0, 2.0]), min_size=2 * S * A * S,
                        max_size=2 * S * A * S))
    table = {}
    for s in range(S):
        table[s] = {}
        for a in range(A):
            k = draw(st.integers(1, 3))
            nxt = draw(st.lists(st.integers(0, S - 1), min_size=k, max_size=k))
            done = draw(st.lists(st.booleans(), min_size=k, max_size=k))
            w = np.array(draw(st.lists(st.integers(1, 4), min_size=k, max_size=k)), float)
            table[s][a] = [(w[i] / w.sum(), nxt[i], rew[((s * A + a) * S + nxt[i]) * 2 + done[i]],
                            done[i]) for i in range(k)]
    return table


@given(table=_toy_tables(), gamma=st.sampled_from([0.0, 0.5, 0.9]), T=st.integers(1, 4),
       seed=st.integers(0, 2**31))
def test_from_gymnasium_values_equal_returns_of_the_table(table, gamma, T, seed):
    """V of the imported MDP = the discounted return read off the table: infinite-horizon
    ("ignore") and truncated at T steps ("augment"), for every start state and a random policy."""
    S, A = len(table), len(table[0])
    pi = np.random.default_rng(seed).dirichlet(np.ones(A), size=S)
    env = _Table(table)
    imp = import_gymnasium(env, gamma=gamma)
    V = evaluate(imp.mdp, _fixed_policy(imp.lift(pi))).V
    # 300 DP steps: truncation <= 0.9**300 * 2 / 0.1 ~ 4e-13; solves of <= 13 states with
    # cond <= 2 / (1 - gamma) = 20: rounding ~1e-14 on values <= 20; 1e-11
    np.testing.assert_allclose(V[:S], _table_value(table, pi, gamma, 300), rtol=0, atol=1e-11)
    with pytest.warns(TimeLimitIgnoredWarning, match=f"T = {T} steps"):
        import_gymnasium(_TimeLimit(env, T), gamma=gamma)
    aug = import_gymnasium(_TimeLimit(env, T), gamma=gamma, time_limit="augment")
    Va = evaluate(aug.mdp, _fixed_policy(aug.lift(pi))).V
    # T <= 4 DP steps are exact sums of <= 12^4 products: rounding ~1e-15 on values <= 8; 1e-12
    np.testing.assert_allclose([Va[aug.state_index(s, 0)] for s in range(S)],
                               _table_value(table, pi, gamma, T), rtol=0, atol=1e-12)
    for mdp in (imp.mdp, aug.mdp):                  # the sinks: absorbing, zero reward, last
        for k in (imp if mdp is imp.mdp else aug).sinks:
            np.testing.assert_array_equal(mdp.P[k, :, k], 1.0)
            np.testing.assert_array_equal(mdp.r[k], 0.0)


def test_from_gymnasium_time_limit_modes():
    env = _TimeLimit(_FakeToyText(), 3)
    with pytest.warns(TimeLimitIgnoredWarning, match=r"truncates episodes at T = 3 steps"):
        imp = import_gymnasium(env, gamma=0.9)
    assert imp.horizon == 3 and imp.mdp.n_states == 5
    aug = import_gymnasium(env, gamma=0.9, time_limit="augment")
    # states (s, t), t < 3, index t * 4 + s, then the sink(s): a slip from 1 (down) reaches G with
    # reward 1 and stays at 1 with reward 0 at the last step, so two sinks are needed there
    assert aug.mdp.n_states == 3 * 4 + 2 and aug.sinks == (12, 13)
    assert aug.state_index(1, 2) == 9
    np.testing.assert_array_equal(aug.mdp.rho[:4], [1, 0, 0, 0])
    assert aug.mdp.rho[4:].sum() == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")              # no limit: no warning
        import_gymnasium(_FakeToyText(), gamma=0.9)
    with pytest.raises(ValueError, match=r"time_limit='augment' needs a time limit, and env has none"):
        import_gymnasium(_FakeToyText(), time_limit="augment")
    with pytest.raises(ValueError, match=r"time_limit is 'truncate', expected one of 'ignore', 'augment'"):
        from_gymnasium(env, time_limit="truncate")
    with pytest.raises(ValueError, match=r"t is 3, expected 0 <= t < 3"):
        aug.state_index(0, 3)


def test_from_gymnasium_one_sink_per_terminal_reward_of_a_pair_and_clash_error():
    # (0, 0) ends the episode with reward 0 or 1 (a hole and the goal one slip apart)
    table = {0: {0: [(0.5, 0, 0.0, True), (0.5, 1, 1.0, True)]}, 1: {0: [(1.0, 1, 0.0, False)]}}
    imp = import_gymnasium(_Table(table), gamma=0.5)
    assert imp.sinks == (2, 3)
    np.testing.assert_array_equal(imp.mdp.P[0, 0], [0, 0, 0.5, 0.5])
    np.testing.assert_array_equal(imp.mdp.R[0, 0], [0, 0, 0.0, 1.0])
    assert imp.mdp.r2[0, 0] == 0.5                  # E[R^2] of the two outcomes, exactly
    table[1][0] = [(0.5, 0, 0.0, False), (0.5, 0, 3.0, False)]
    with pytest.raises(ValueError, match=r"env\.unwrapped\.P\[1\]\[0\] reaches next state 0 with "
                                         r"rewards 0 and 3"):
        from_gymnasium(_Table(table))


def test_from_gymnasium_rho_precedence_and_errors():
    no_isd = _FakeToyText(with_isd=False)
    np.testing.assert_array_equal(from_gymnasium(no_isd).rho, [0.25, 0.25, 0.25, 0.25, 0])
    np.testing.assert_array_equal(from_gymnasium(_FakeToyText(), rho=[0, 1, 0, 0]).rho,
                                  [0, 1, 0, 0, 0])
    with pytest.raises(ValueError, match=r"rho has shape \(5,\), expected \(4,\)"):
        from_gymnasium(_FakeToyText(), rho=np.full(5, 0.2))

    class NoTable:
        unwrapped = None
    with pytest.raises(ValueError, match=r"env has no transition table env\.unwrapped\.P"):
        from_gymnasium(NoTable())
    env = _FakeToyText()
    env.P[1][2] = [(1.0, 9, 0.0, False)]
    with pytest.raises(ValueError, match=r"env\.unwrapped\.P\[1\]\[2\] has next_state 9"):
        from_gymnasium(env)
    env = _FakeToyText()
    env.P[0][1] = [(0.5, 1, 0.0, False)]
    with pytest.raises(MDPValidationError, match=r"P\[0, 1, :\] sums to 0\.5, expected 1"):
        from_gymnasium(env)
    env = _FakeToyText()
    del env.P[3][3]
    with pytest.raises(ValueError, match=r"env\.unwrapped\.P\[3\] has 3 actions, expected 4"):
        from_gymnasium(env)
    env = _FakeToyText()
    env.P[0][0] = [(1.0, 1, 0.0)]
    with pytest.raises(ValueError, match=r"is not \(prob, next_state, reward, terminated\)"):
        from_gymnasium(env)
    env = _FakeToyText()
    env.fickle_passenger = True
    with pytest.raises(ValueError, match=r"fickle_passenger=True"):
        from_gymnasium(env)


def test_from_gymnasium_sparse_and_dense_agree():
    dense = from_gymnasium(_FakeToyText(), gamma=0.9)
    sparse = from_gymnasium(_FakeToyText(), gamma=0.9, sparse=True)
    assert sparse.is_sparse and not dense.is_sparse
    np.testing.assert_array_equal(sparse.to_dense().P, dense.P)
    np.testing.assert_array_equal(sparse.to_dense().R, dense.R)


def test_from_gymnasium_with_real_frozenlake_and_cliffwalking():
    gym = pytest.importorskip("gymnasium", reason="gymnasium is an optional extra (upg-theory[gym])")
    with pytest.warns(TimeLimitIgnoredWarning, match="T = 100 steps"):
        mdp = from_gymnasium(gym.make("FrozenLake-v1", is_slippery=False), gamma=0.9)
    assert mdp.shape == (17, 4)                       # 16 cells + the sink
    # the shortest safe path on the 4x4 map has 6 moves; reward 1 on the 6th transition (t = 5)
    # exact PI solve of a 17-state deterministic kernel, cond <= 19: rounding ~1e-14; 1e-12
    assert abs(optimal_value(mdp, "pi").J_star - 0.9 ** 5) <= 1e-12
    with pytest.warns(TimeLimitIgnoredWarning):
        slippery = from_gymnasium(gym.make("FrozenLake-v1", is_slippery=True), gamma=0.99)
    # the value-iteration result widely reproduced for the slippery 4x4 map, V*(start) ~ 0.542
    # (quoted to 3 decimals, i.e. +-5e-4 rounding; 1e-3 also allows for the sources' VI tolerance)
    assert abs(optimal_value(slippery, "pi").J_star - 0.542) <= 1e-3
    # CliffWalking (no time limit): the optimal path along the cliff edge takes 13 steps of -1
    cliff = from_gymnasium(gym.make("CliffWalking-v1" if "CliffWalking-v1" in gym.registry
                                    else "CliffWalking-v0"), gamma=0.99)
    # exact PI solve with cond <= 2/(1-0.99) = 200 of values ~ 12: ~1e-12 rounding; 1e-10
    assert abs(optimal_value(cliff, "pi").J_star + (1 - 0.99 ** 13) / 0.01) <= 1e-10
