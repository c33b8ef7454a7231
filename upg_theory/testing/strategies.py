"""Hypothesis strategies for testing policy-gradient estimators on finite MDPs.

Random finite MDPs (dense Dirichlet, sparse Garnet, rewards on transitions, MDPs with a terminal
sink), tabular softmax policies from uniform to near-deterministic, log-linear policies, and
discount factors including the edges (near 0 and near 1). Sizes stay small (S <= 6, A <= 4 by
default) so that exact solves are instantaneous.

Needs hypothesis (``pip install 'upg-theory[testing]'``); the rest of :mod:`upg_theory.testing`
does not.

Examples
--------
>>> from hypothesis import given
>>> from upg_theory.testing import assert_unbiased
>>> from upg_theory.testing.strategies import mdp_and_policy
>>> @given(mdp_and_policy())
... def test_my_estimator_is_unbiased(case):
...     mdp, policy = case
...     assert_unbiased(my_estimator, mdp, policy)
"""

from __future__ import annotations

import numpy as np

try:
    from hypothesis import strategies as st
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("upg_theory.testing.strategies needs hypothesis: "
                      "pip install 'upg-theory[testing]'") from exc

from tabular_mdps import FiniteMDP, SoftmaxPolicy, random_mdp

__all__ = ["gammas", "alphas", "seeds", "mdps", "policies", "mdp_and_policy", "GAMMA_MAX",
           "log_linear_policies", "garnet_mdps", "transition_rewards_for", "transition_reward_mdps",
           "transition_mdp_and_policy", "REWARD_KINDS", "edge_gammas", "sparse_mdps",
           "terminal_mdps", "near_deterministic_policies", "any_mdps", "any_mdp_and_policy",
           "with_terminal_sink"]

#: The largest discount factor the property tests use (the paper's experiments use 0.99).
GAMMA_MAX = 0.99

seeds = st.integers(min_value=0, max_value=2**32 - 1)
gammas = st.floats(min_value=0.05, max_value=GAMMA_MAX, allow_nan=False)
alphas = st.floats(min_value=0.0, max_value=0.95, allow_nan=False)
logit_scales = st.sampled_from([0.0, 0.5, 1.0, 2.0, 4.0, 8.0])


@st.composite
def mdps(draw, max_states: int = 6, max_actions: int = 4, gamma=None) -> FiniteMDP:
    """A random dense (Dirichlet) or Garnet MDP with S <= max_states, A <= max_actions."""
    S = draw(st.integers(1, max_states))
    A = draw(st.integers(1, max_actions))
    g = draw(gammas) if gamma is None else gamma
    branching = draw(st.one_of(st.none(), st.integers(1, S)))
    return random_mdp(S, A, gamma=g, branching=branching, rng=draw(seeds))


@st.composite
def policies(draw, n_states: int, n_actions: int) -> SoftmaxPolicy:
    """A tabular softmax policy with Gaussian logits of a random scale (uniform to near-deterministic)."""
    scale = draw(logit_scales)
    rng = np.random.default_rng(draw(seeds))
    return SoftmaxPolicy(scale * rng.standard_normal((n_states, n_actions)))


@st.composite
def mdp_and_policy(draw, max_states: int = 6, max_actions: int = 4, gamma=None):
    """A pair ``(mdp, policy)`` of matching sizes."""
    mdp = draw(mdps(max_states, max_actions, gamma=gamma))
    return mdp, draw(policies(mdp.n_states, mdp.n_actions))


# ---------------------------------------------------------------------------------------------
# tabular_mdps package tests (test_tabular_*.py): log-linear policies and sparse/dense MDP pairs
# ---------------------------------------------------------------------------------------------

@st.composite
def log_linear_policies(draw, n_states: int, n_actions: int, max_features: int = 5):
    """A LogLinearPolicy with Gaussian features (S, A, d), d <= max_features, and Gaussian theta."""
    from tabular_mdps import LogLinearPolicy

    d = draw(st.integers(1, max_features))
    rng = np.random.default_rng(draw(seeds))
    scale = draw(logit_scales)
    phi = rng.standard_normal((n_states, n_actions, d))
    return LogLinearPolicy(phi, scale * rng.standard_normal(d) / np.sqrt(d))


@st.composite
def garnet_mdps(draw, max_states: int = 6, max_actions: int = 4, gamma=None) -> FiniteMDP:
    """A Garnet MDP (sparse successor sets, branching 1..S) with S <= max_states, A <= max_actions."""
    S = draw(st.integers(1, max_states))
    A = draw(st.integers(1, max_actions))
    g = draw(gammas) if gamma is None else gamma
    return random_mdp(S, A, gamma=g, branching=draw(st.integers(1, S)), rng=draw(seeds))


# ---------------------------------------------------------------------------------------------
# rewards on transitions R(s, a, s') (issue: real environments)
# ---------------------------------------------------------------------------------------------

#: Shapes of transition-reward tables: uniform on [-1, 1]; "spread" = an expected reward plus a
#: +-1 swing around it (large E[R^2 | x] - r(x)^2); "signs" = +-1 by a coin (zero-mean rewards
#: possible); "constant" = R(s, a, s') = r(s, a) for every s' (equivalent to rewards on pairs).
REWARD_KINDS = ("uniform", "spread", "signs", "constant")


def transition_rewards_for(mdp: FiniteMDP, kind: str, seed: int) -> np.ndarray:
    """A (S, A, S) reward table of the given kind (see :data:`REWARD_KINDS`), values in [-1, 1]."""
    S, A = mdp.n_states, mdp.n_actions
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.uniform(-1.0, 1.0, (S, A, S))
    if kind == "spread":
        base = rng.uniform(-0.3, 0.3, (S, A, 1))
        return np.clip(base + 0.7 * rng.choice([-1.0, 1.0], (S, A, S)), -1.0, 1.0)
    if kind == "signs":
        return rng.choice([-1.0, 1.0], (S, A, S))
    if kind == "constant":
        return np.broadcast_to(rng.uniform(-1.0, 1.0, (S, A, 1)), (S, A, S)).copy()
    raise ValueError(f"kind is {kind!r}, expected one of {REWARD_KINDS}")


@st.composite
def transition_reward_mdps(draw, max_states: int = 5, max_actions: int = 3, gamma=None,
                           sparse=None) -> FiniteMDP:
    """A random (Dirichlet or Garnet) MDP with rewards on transitions of a random kind."""
    base = draw(mdps(max_states, max_actions, gamma=gamma))
    R = transition_rewards_for(base, draw(st.sampled_from(REWARD_KINDS)), draw(seeds))
    mdp = base.with_rewards(R)
    use_sparse = draw(st.booleans()) if sparse is None else sparse
    return mdp.to_sparse() if use_sparse else mdp


@st.composite
def transition_mdp_and_policy(draw, max_states: int = 5, max_actions: int = 3, gamma=None,
                              sparse=None):
    """A pair ``(mdp, policy)`` with rewards on transitions."""
    mdp = draw(transition_reward_mdps(max_states, max_actions, gamma=gamma, sparse=sparse))
    return mdp, draw(policies(mdp.n_states, mdp.n_actions))


# ---------------------------------------------------------------------------------------------
# the edges: gamma near 0 and near 1, sparse kernels, terminal sinks, near-deterministic policies
# ---------------------------------------------------------------------------------------------

#: Discounts at the edges of the domain: 0, tiny, and within 1e-6 of 1 (the value equations stay
#: far inside the conditioning bound of :data:`tabular_mdps.model.SOLVE_ERROR_MAX`).
edge_gammas = st.sampled_from([0.0, 1e-12, 1e-3, 0.5, 0.999, 1.0 - 1e-6])


@st.composite
def sparse_mdps(draw, max_states: int = 6, max_actions: int = 4, gamma=None) -> FiniteMDP:
    """A Garnet MDP stored with a CSR kernel (the sparse solvers' path)."""
    return draw(garnet_mdps(max_states, max_actions, gamma=gamma)).to_sparse()


def with_terminal_sink(mdp: FiniteMDP, p_end: float) -> FiniteMDP:
    """``mdp`` plus one absorbing zero-reward state entered with probability ``p_end`` per step."""
    S, A = mdp.n_states, mdp.n_actions
    P = np.zeros((S + 1, A, S + 1))
    P[:S, :, :S] = (1.0 - p_end) * mdp.to_dense().P
    P[:S, :, S] = p_end
    P[S, :, S] = 1.0
    r = np.zeros((S + 1, A))
    r[:S] = mdp.r
    return FiniteMDP(P, r, np.append(mdp.rho, 0.0), mdp.gamma)


@st.composite
def terminal_mdps(draw, max_states: int = 5, max_actions: int = 3, gamma=None) -> FiniteMDP:
    """An MDP with a terminal (absorbing, zero-reward) sink, as ``from_gymnasium`` builds them."""
    base = draw(mdps(max_states, max_actions, gamma=gamma))
    return with_terminal_sink(base, draw(st.sampled_from([0.05, 0.3, 1.0])))


@st.composite
def near_deterministic_policies(draw, n_states: int, n_actions: int) -> SoftmaxPolicy:
    """A softmax policy whose preferred action has probability 1 - 1e-3 ... 1 - 1e-9 at every state."""
    gap = draw(st.sampled_from([7.0, 14.0, 21.0]))      # logit gaps: pi_min ~ e^-gap
    rng = np.random.default_rng(draw(seeds))
    theta = np.zeros((n_states, n_actions))
    theta[np.arange(n_states), rng.integers(0, n_actions, n_states)] = gap
    return SoftmaxPolicy(theta)


@st.composite
def any_mdps(draw, max_states: int = 5, max_actions: int = 3, gamma=None) -> FiniteMDP:
    """One of: dense, sparse, rewards on transitions, with a terminal sink; gamma at the edges
    one time in four."""
    g = gamma if gamma is not None else draw(st.one_of(gammas, gammas, gammas, edge_gammas))
    kind = draw(st.sampled_from(["dense", "sparse", "transition", "terminal"]))
    if kind == "dense":
        return draw(mdps(max_states, max_actions, gamma=g))
    if kind == "sparse":
        return draw(sparse_mdps(max_states, max_actions, gamma=g))
    if kind == "transition":
        return draw(transition_reward_mdps(max_states, max_actions, gamma=g))
    return draw(terminal_mdps(max_states, max_actions, gamma=g))


@st.composite
def any_mdp_and_policy(draw, max_states: int = 5, max_actions: int = 3, gamma=None):
    """``(mdp, policy)`` over :func:`any_mdps`, the policy near-deterministic one time in four."""
    mdp = draw(any_mdps(max_states, max_actions, gamma=gamma))
    S, A = mdp.n_states, mdp.n_actions
    pol = draw(st.one_of(policies(S, A), policies(S, A), policies(S, A),
                         near_deterministic_policies(S, A)))
    return mdp, pol
