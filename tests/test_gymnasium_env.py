"""The imported MDP is the environment: exact values vs Monte Carlo of Gymnasium's own ``step``.

Every Monte Carlo comparison runs the real ``env.unwrapped.step`` (or the ``TimeLimit``-wrapped
``env.step``) with a seeded softmax policy, a bounded number of episodes and the tolerance the CLT
gives: ``|mean - exact| <= z * se + bias`` with ``z`` the Bonferroni critical value of a two-sided
test at family-wise error rate :data:`FWER` over :data:`N_COMPARISONS` comparisons, and ``bias``
the deterministic bound ``gamma**L r_max / (1 - gamma)`` of stopping an untruncated episode after L
steps. Each comparison has a power check: the same test must reject the model the toolkit used to
build (terminal *states* with expected rewards, the infinite-horizon value of a truncated env, or
the expected-reward model's second moment).
"""

from __future__ import annotations

import bisect
import functools
import warnings

import numpy as np
import pytest
from scipy.stats import norm

gym = pytest.importorskip("gymnasium", reason="tests against the environments need the gymnasium "
                                              "extra (pip install 'upg-theory[gym]')")

from tabular_mdps import (FiniteMDP, SoftmaxPolicy, TimeLimitIgnoredWarning, evaluate,  # noqa: E402
                          import_gymnasium, optimal_value, state_kernel)
from tabular_mdps.linalg import resolvent  # noqa: E402

#: Family-wise error rate of all exact-vs-Monte-Carlo comparisons of this file.
FWER = 1e-3
#: FrozenLake: V at 3 states + J; Taxi: V at 3 states + J; Taxi truncated J; FrozenLake E||g||^2
#: against the expected-reward model and against the exact transition-reward value.
N_COMPARISONS = 4 + 4 + 1 + 2
Z = float(norm.isf(FWER / (2 * N_COMPARISONS)))      # two-sided Bonferroni critical value (~3.9)


def _make(env_id, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return gym.make(env_id, **kwargs)


def _ignore(env, gamma, **kw):
    with pytest.warns(TimeLimitIgnoredWarning):
        return import_gymnasium(env, gamma=gamma, **kw)


def _policy_tables(theta):
    """Probabilities and per-state CDF lists of the softmax policy with logits ``theta``."""
    pi = SoftmaxPolicy(theta).probs
    return pi, [list(np.cumsum(row)[:-1]) for row in pi]


def _returns(env, step, start, cdf, gamma, n, max_steps, rng):
    """``n`` discounted returns of episodes of ``step`` under the policy of ``cdf``.

    ``start()`` puts the environment in its first state and returns it; an episode ends when
    ``step`` says terminated or truncated, or after ``max_steps`` steps.
    """
    out = np.empty(n)
    for i in range(n):
        s = start()
        G, disc = 0.0, 1.0
        u = rng.random(max_steps)
        for t in range(max_steps):
            s, r, terminated, truncated, _ = step(bisect.bisect_right(cdf[s], u[t]))
            G += disc * r
            disc *= gamma
            if terminated or truncated:
                break
        out[i] = G
    return out


def _from_state(env, s0):
    base = env.unwrapped

    def start():
        base.s, base.lastaction = s0, None
        return s0
    return start


def _from_reset(env):
    return lambda: int(env.reset()[0])


def _check(returns, exact, bias, wrong, what):
    """Exact value within the CLT band; the wrong model's value (if any) outside it (power)."""
    mean, se = returns.mean(), returns.std(ddof=1) / np.sqrt(returns.size)
    band = Z * se + bias
    assert abs(mean - exact) <= band, f"{what}: MC {mean:.4f} +- {se:.4f}, exact {exact:.4f}"
    if wrong is not None:
        assert abs(mean - wrong) > band, f"{what}: the wrong model {wrong:.4f} is not rejected"


def _state_terminal_model(env, gamma):
    """The conversion the toolkit used to make: every state entered by a terminated transition
    absorbing with zero reward, rewards replaced by their expectation r(s, a) (reference for the
    power checks only)."""
    table = env.unwrapped.P
    S, A = len(table), len(table[0])
    P, r, terminal = np.zeros((S, A, S)), np.zeros((S, A)), np.zeros(S, bool)
    for s in range(S):
        for a in range(A):
            for p, n, rew, done in table[s][a]:
                P[s, a, n] += p
                r[s, a] += p * rew
                terminal[n] |= bool(done) and p > 0
    P[terminal] = 0.0
    P[terminal, :, terminal] = 1.0
    r[terminal] = 0.0
    return FiniteMDP(P, r, env.unwrapped.initial_state_distrib, gamma)


def _bias(gamma, L, r_max):
    return gamma ** L * r_max / (1.0 - gamma)


# ---------------------------------------------------------------------- FrozenLake (slippery)
def test_frozenlake_values_equal_rollouts_of_env_step():
    """V at three states and J of a seeded softmax policy on FrozenLake 4x4 (slippery), gamma 0.95.

    Power: the same band rejects the values of the non-slippery lake at the same policy (on
    FrozenLake the old terminal-state model has the same means: the goal and holes are only
    entered terminally). J (~0.006 from the far corner) has no such power and is compared only."""
    gamma, L, n = 0.95, 400, 3000
    env = _make("FrozenLake-v1", is_slippery=True)
    imp = _ignore(env, gamma)
    theta = 0.5 * np.random.default_rng(12).standard_normal((16, 4))
    pi, cdf = _policy_tables(theta)
    V = evaluate(imp.mdp, SoftmaxPolicy(imp.lift(theta))).V
    dry = _ignore(_make("FrozenLake-v1", is_slippery=False), gamma)
    V_dry = evaluate(dry.mdp, SoftmaxPolicy(dry.lift(theta))).V
    env.reset(seed=3)
    rng = np.random.default_rng(4)
    for s in (9, 10, 14):
        R = _returns(env, env.unwrapped.step, _from_state(env, s), cdf, gamma, n, L, rng)
        _check(R, V[s], _bias(gamma, L, 1.0), V_dry[s], f"FrozenLake V({s})")
    R = _returns(env, env.unwrapped.step, _from_reset(env), cdf, gamma, n, L, rng)
    _check(R, imp.mdp.rho @ V, _bias(gamma, L, 1.0), None, "FrozenLake J")


# ---------------------------------------------------------------------- Taxi
def test_taxi_values_equal_rollouts_of_env_step():
    """V at three states and J on Taxi, gamma 0.95: states 0, 85, 410 and 475 are entered both by
    a drop-off (terminated) and by ordinary moves; the old model made them terminal and is
    rejected at state 410 itself and at states 20 and 375 that reach them (off by 20 to 60).
    J under Taxi's own start distribution (passenger not yet at the destination) never enters
    those states by an ordinary move, so the old model has the same J: compared only."""
    gamma, L, n = 0.95, 300, 150
    env = _make("Taxi-v4")
    imp = _ignore(env, gamma)
    theta = 0.5 * np.random.default_rng(0).standard_normal((500, 6))
    pi, cdf = _policy_tables(theta)
    V = evaluate(imp.mdp, SoftmaxPolicy(imp.lift(theta))).V
    old = _state_terminal_model(env, gamma)
    V_old = evaluate(old, SoftmaxPolicy(theta)).V
    env.reset(seed=5)
    rng = np.random.default_rng(6)
    for s in (20, 375, 410):
        R = _returns(env, env.unwrapped.step, _from_state(env, s), cdf, gamma, n, L, rng)
        _check(R, V[s], _bias(gamma, L, 20.0), V_old[s], f"Taxi V({s})")
    R = _returns(env, env.unwrapped.step, _from_reset(env), cdf, gamma, n, L, rng)
    _check(R, imp.mdp.rho @ V, _bias(gamma, L, 20.0), None, "Taxi J")


def test_taxi_optimal_value_with_uniform_start():
    """J* with a uniform rho over Taxi's 500 states: the old terminal-state model gives 2.587."""
    env = _make("Taxi-v4")
    imp = _ignore(env, 0.95, rho=np.full(500, 1 / 500))
    J_star = optimal_value(imp.mdp, "pi").J_star
    old = _state_terminal_model(env, 0.95)
    old_J = optimal_value(FiniteMDP(old.P, old.r, np.full(500, 1 / 500), 0.95), "pi").J_star
    # Independent check: value iteration on env.unwrapped.P itself (terminated -> no future);
    # 600 sweeps at gamma 0.95 leave <= 0.95**600 * 20 / 0.05 ~ 1e-11; 1e-9 covers PI rounding
    table = env.unwrapped.P
    p = np.array([[[e[0] for e in table[s][a]] for a in range(6)] for s in range(500)])[..., 0]
    nxt = np.array([[table[s][a][0][1] for a in range(6)] for s in range(500)])
    rew = np.array([[table[s][a][0][2] for a in range(6)] for s in range(500)], float)
    cont = np.array([[not table[s][a][0][3] for a in range(6)] for s in range(500)], float)
    assert np.all(p == 1.0)                        # Taxi (not rainy) is deterministic
    V = np.zeros(500)
    for _ in range(600):
        V = np.max(rew + 0.95 * cont * V[nxt], axis=1)
    assert abs(J_star - V.mean()) <= 1e-9
    assert abs(old_J - J_star) > 1.0               # the old model: 2.587 instead of 5.452


# ---------------------------------------------------------------------- time limits
def test_taxi_time_augmented_value_equals_rollouts_of_the_truncating_env():
    """Taxi-v4 truncates at 200 steps; J of the time-augmented MDP matches rollouts of the wrapped
    env.step (gamma 0.99); the infinite-horizon value of time_limit='ignore' is rejected."""
    gamma, n = 0.99, 200
    env = _make("Taxi-v4")
    aug = import_gymnasium(env, gamma=gamma, time_limit="augment")
    assert aug.horizon == 200 and aug.mdp.n_states == 200 * 500 + 1 and aug.mdp.is_sparse
    theta = 0.5 * np.random.default_rng(0).standard_normal((500, 6))
    pi, cdf = _policy_tables(theta)
    pol = SoftmaxPolicy(aug.lift(theta))
    # J = rho^T (I - gamma P_pi)^-1 r_pi by one sparse LU (the toolkit's resolvent)
    K = state_kernel(aug.mdp, pol.probs)
    J = aug.mdp.rho @ resolvent(K, gamma, method="lu").solve((pol.probs * aug.mdp.r).sum(axis=1))
    ign = _ignore(env, gamma)
    J_inf = evaluate(ign.mdp, SoftmaxPolicy(ign.lift(theta))).J
    env.reset(seed=7)
    rng = np.random.default_rng(8)
    R = _returns(env, env.step, _from_reset(env), cdf, gamma, n, 10_000, rng)
    # every episode ends by itself within 200 steps (terminated or truncated): no bias term
    _check(R, J, 0.0, J_inf, "Taxi truncated J")


def test_time_limit_is_detected_and_ignore_warns():
    with pytest.warns(TimeLimitIgnoredWarning, match=r"T = 200 steps"):
        imp = import_gymnasium(_make("Taxi-v4"), gamma=0.9)
    assert imp.horizon == 200 and imp.mdp.n_states == 501
    with warnings.catch_warnings():
        warnings.simplefilter("error")              # CliffWalking has no limit: no warning
        assert import_gymnasium(_make("CliffWalking-v1"), gamma=0.9).horizon is None
    aug = import_gymnasium(_make("FrozenLake-v1"), gamma=0.9, time_limit="augment")
    assert aug.horizon == 100 and aug.mdp.n_states == 100 * 16 + 2   # goal/hole at the last step


# ---------------------------------------------------------------------- second moments
@functools.lru_cache(maxsize=1)
def _ugpomdp_sq_norms(n=50_000):
    """||g||^2 of n UGPOMDP gradients (Algorithm 2: H - 1 ~ Geom(1 - gamma), g = sum_t r_t
    sum_{t' <= t} grad log pi(a_t'|s_t')) from episodes of FrozenLake's own step, gamma 0.95."""
    gamma = 0.95
    env = _make("FrozenLake-v1", is_slippery=True)
    theta = 0.5 * np.random.default_rng(12).standard_normal((16, 4))
    pi, cdf = _policy_tables(theta)
    rng = np.random.default_rng(9)
    env.reset(seed=10)
    step, out = env.unwrapped.step, np.empty(n)
    for i in range(n):
        s = int(env.reset()[0])
        H = int(rng.geometric(1.0 - gamma))
        v, g = np.zeros(68), np.zeros(68)
        u = rng.random(H)
        for t in range(H):
            a = bisect.bisect_right(cdf[s], u[t])
            v[4 * s:4 * s + 4] -= pi[s]
            v[4 * s + a] += 1.0
            s, r, terminated, _, _ = step(a)
            if r:
                g += r * v
            if terminated:                        # the sink: zero rewards from here on
                break
        out[i] = g @ g
    return out, theta, gamma


def _ugpomdp_exact(mdp, theta):
    from upg_theory import estimators

    return estimators.make("ugpomdp").moments(mdp, SoftmaxPolicy(theta)).second_moment


def test_ugpomdp_second_moment_of_the_reward_signal_is_not_the_expected_reward_models():
    """The expected-reward model's exact E||g||^2 is rejected by Monte Carlo of the real signal
    (rewards drawn with the transition): discrepancy 2 of the issue, present on pair rewards."""
    sq, theta, gamma = _ugpomdp_sq_norms()
    imp = _ignore(_make("FrozenLake-v1", is_slippery=True), gamma)
    pair = imp.mdp.with_rewards(imp.mdp.r)
    wrong = _ugpomdp_exact(pair, imp.lift(theta))
    mean, se = sq.mean(), sq.std(ddof=1) / np.sqrt(sq.size)
    assert abs(mean - wrong) > Z * se, f"MC {mean:.4f} +- {se:.4f} vs expected-reward {wrong:.4f}"


def test_ugpomdp_exact_second_moment_with_transition_rewards_equals_monte_carlo():
    """Exact E||g||^2 of UGPOMDP with R(s, a, s') = Monte Carlo of FrozenLake's reward signal."""
    imp = _ignore(_make("FrozenLake-v1", is_slippery=True), 0.95)
    theta = 0.5 * np.random.default_rng(12).standard_normal((16, 4))
    exact = _ugpomdp_exact(imp.mdp, imp.lift(theta))
    sq, _, _ = _ugpomdp_sq_norms()
    mean, se = sq.mean(), sq.std(ddof=1) / np.sqrt(sq.size)
    assert abs(mean - exact) <= Z * se, f"MC {mean:.4f} +- {se:.4f}, exact {exact:.4f}"


def test_readme_environment_example_runs_as_printed(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S)
                 if "import_gymnasium" in b)
    ns: dict = {}
    exec(compile(block, "README environments", "exec"), ns)
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("FiniteMDP(S=100001, A=6") and out[0].endswith("100000 1520")
    assert out[1] == "(17, 4, 17) 16"
    assert ns["pol"].probs.shape == (100001, 6)


@pytest.mark.slow
def test_frozenlake8x8_two_sinks_values_equal_rollouts():
    """FrozenLake8x8 (slippery) has pairs that end the episode with reward 0 or 1 (a hole and the
    goal one slip apart), hence two sinks. Its V(start), gamma 0.99, matches rollouts of
    env.unwrapped.step, and J of its 200-step time-augmented MDP those of the wrapped env.step
    (own Bonferroni pair at FWER 1e-3; power: the non-slippery lake's values are rejected)."""
    z = float(norm.isf(1e-3 / 4))
    gamma, L, n = 0.99, 3000, 4000
    env = _make("FrozenLake8x8-v1", is_slippery=True)
    imp = _ignore(env, gamma)
    assert imp.sinks == (64, 65)
    theta = np.tile([0.0, 0.6, 0.6, 0.0], (64, 1))          # leaning down and right
    pi, cdf = _policy_tables(theta)
    V = evaluate(imp.mdp, SoftmaxPolicy(imp.lift(theta))).V
    dry = _ignore(_make("FrozenLake8x8-v1", is_slippery=False), gamma)
    V_dry = evaluate(dry.mdp, SoftmaxPolicy(dry.lift(theta))).V
    aug = import_gymnasium(env, gamma=gamma, time_limit="augment")
    pol = SoftmaxPolicy(aug.lift(theta))
    K = state_kernel(aug.mdp, pol.probs)
    J_aug = aug.mdp.rho @ resolvent(K, gamma, method="lu").solve((pol.probs * aug.mdp.r).sum(1))
    env.reset(seed=11)
    rng = np.random.default_rng(12)
    for step, exact, wrong, bias in ((env.unwrapped.step, V[0], V_dry[0], _bias(gamma, L, 1.0)),
                                     (env.step, J_aug, V_dry[0], 0.0)):
        R = _returns(env, step, _from_reset(env), cdf, gamma, n, L, rng)
        mean, se = R.mean(), R.std(ddof=1) / np.sqrt(n)
        assert abs(mean - exact) <= z * se + bias, f"MC {mean:.4f} +- {se:.4f}, exact {exact:.4f}"
        assert abs(mean - wrong) > z * se + bias
