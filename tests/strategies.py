"""Shared hypothesis strategies: random finite MDPs, softmax policies, gamma and alpha.

Sizes stay small (S <= 6, A <= 4) so that exact solves are instantaneous; policies range from
uniform to near-deterministic (logit scale up to 8, i.e. probabilities down to ~1e-7).
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from tabular_mdps import FiniteMDP, SoftmaxPolicy, random_mdp

__all__ = ["gammas", "alphas", "seeds", "mdps", "policies", "mdp_and_policy", "GAMMA_MAX",
           "log_linear_policies", "garnet_mdps", "transition_rewards_for", "transition_reward_mdps",
           "transition_mdp_and_policy"]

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
