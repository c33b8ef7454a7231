r"""Instances (MDP + tabular softmax policy) on which the checks run: random suites and structured families.

Structured families are the ones on which the paper's inequalities can be tight:

* :func:`single_state_mdp` -- one state, every action loops back; with a constant reward every
  step of the Cauchy-Schwarz chain of the proof of Theorem 8 except the first is an equality;
* :func:`self_loop_mdp` -- every state is absorbing (``P(s|s,a) = 1``);
* :func:`deterministic_mdp` -- each (s, a) has one successor (Garnet with branching 1).

:func:`softmax_sup_constants` gives the constants of Assumption 5 that hold for *every* tabular
softmax parameter (needed by Corollary 2, where the iterates move).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tabular_mdps import FiniteMDP, SoftmaxPolicy, random_mdp

__all__ = [
    "Instance",
    "single_state_mdp",
    "self_loop_mdp",
    "deterministic_mdp",
    "random_instances",
    "default_instances",
    "softmax_sup_constants",
]


@dataclass(frozen=True, eq=False)
class Instance:
    """An MDP with tabular softmax logits ``theta`` (S, A) and a short name."""

    name: str
    mdp: FiniteMDP
    theta: np.ndarray

    @property
    def policy(self) -> SoftmaxPolicy:
        """The tabular softmax policy of :attr:`theta`."""
        return SoftmaxPolicy(self.theta)

    def describe(self) -> dict:
        """JSON-ready description (sizes, gamma, r_max, logit scale)."""
        return {"name": self.name, "n_states": int(self.mdp.n_states),
                "n_actions": int(self.mdp.n_actions), "gamma": float(self.mdp.gamma),
                "r_max": float(self.mdp.r_max),
                "logit_range": float(np.ptp(self.theta)) if self.theta.size else 0.0}


def _check_size(value, name, low=1):
    if int(value) != value or value < low:
        raise ValueError(f"{name} must be an integer >= {low}; got {value!r}")
    return int(value)


def _reward_table(r, S, A):
    arr = np.asarray(r, dtype=np.float64)
    if arr.ndim == 0:
        return np.full((S, A), float(arr))
    if arr.shape != (S, A):
        raise ValueError(f"r must be a scalar or have shape ({S}, {A}); got shape {arr.shape}")
    return arr


def single_state_mdp(n_actions: int, gamma: float, r=1.0) -> FiniteMDP:
    """One state, ``n_actions`` actions all looping back, reward ``r`` (scalar or (1, A)).

    Parameters
    ----------
    n_actions : int
    gamma : float
    r : float or array_like, default 1.0

    Returns
    -------
    FiniteMDP
    """
    A = _check_size(n_actions, "n_actions")
    return FiniteMDP(np.ones((1, A, 1)), _reward_table(r, 1, A), np.ones(1), gamma)


def self_loop_mdp(n_states: int, n_actions: int, gamma: float, r=1.0, rho=None) -> FiniteMDP:
    """Every state absorbing, ``P(s | s, a) = 1``; reward ``r`` (scalar or (S, A)); uniform rho by default."""
    S = _check_size(n_states, "n_states")
    A = _check_size(n_actions, "n_actions")
    P = np.zeros((S, A, S))
    P[np.arange(S), :, np.arange(S)] = 1.0
    rho = np.full(S, 1.0 / S) if rho is None else rho
    return FiniteMDP(P, _reward_table(r, S, A), rho, gamma)


def deterministic_mdp(n_states: int, n_actions: int, gamma: float, r=1.0, rng=None) -> FiniteMDP:
    """Deterministic transitions (one random successor per (s, a)), reward ``r`` (scalar or (S, A))."""
    S = _check_size(n_states, "n_states")
    A = _check_size(n_actions, "n_actions")
    rng = np.random.default_rng(rng)
    nxt = rng.integers(0, S, size=(S, A))
    P = np.zeros((S, A, S))
    P[np.arange(S)[:, None], np.arange(A)[None, :], nxt] = 1.0
    return FiniteMDP(P, _reward_table(r, S, A), np.full(S, 1.0 / S), gamma)


def random_instances(n: int, *, n_states=(1, 2, 3, 5), n_actions=(2, 3), gammas=(0.0, 0.5, 0.9, 0.99),
                     logit_scales=(0.0, 1.0, 5.0, 10.0), branchings=(None, 1), rng=None) -> list[Instance]:
    """``n`` random instances cycling through every combination of sizes, gammas and logit scales.

    Parameters
    ----------
    n : int
        Number of instances.
    n_states, n_actions, gammas, logit_scales : sequence
        Values cycled through (in a fixed interleaved order, so that a short list covers each value).
    branchings : sequence of (int or None)
        ``None``: dense Dirichlet kernel; ``1``: deterministic transitions (Garnet).
    rng : None, int or Generator

    Returns
    -------
    list of Instance
    """
    n = _check_size(n, "n", low=0)
    rng = np.random.default_rng(rng)
    out = []
    for i in range(n):
        S = int(n_states[i % len(n_states)])
        A = int(n_actions[(i // len(n_states)) % len(n_actions)])
        g = float(gammas[i % len(gammas)])
        scale = float(logit_scales[(i // len(gammas)) % len(logit_scales)])
        b = branchings[(i // 2) % len(branchings)]
        b = None if b is None else min(int(b), S)
        mdp = random_mdp(S, A, gamma=g, branching=b, rng=rng)
        theta = scale * rng.standard_normal((S, A))
        out.append(Instance(f"random{i}_S{S}A{A}_g{g:g}_x{scale:g}" + ("" if b is None else f"_b{b}"),
                            mdp, theta))
    return out


def default_instances(rng=0, quick: bool = True) -> list[Instance]:
    """The default suite of the second-moment and smoothness checks.

    Random MDPs (dense and deterministic transitions) with uniform to near-deterministic policies
    (logit scales 0, 1, 5, 10) and gamma in {0, 0.5, 0.9, 0.99}, plus the structured instances
    single-state / constant reward (uniform and skewed policies) and self-loops.

    Parameters
    ----------
    rng : None, int or Generator
    quick : bool
        ``True``: 12 random instances; ``False``: 48.

    Returns
    -------
    list of Instance
    """
    rng = np.random.default_rng(rng)
    out = random_instances(12 if quick else 48, rng=rng)
    for g in (0.5, 0.9, 0.99):
        out.append(Instance(f"single_state_A3_const_g{g:g}", single_state_mdp(3, g), np.zeros((1, 3))))
    out.append(Instance("single_state_A2_skewed_g0.9", single_state_mdp(2, 0.9, r=[[1.0, -0.5]]),
                        np.array([[2.0, -1.0]])))
    out.append(Instance("self_loop_S3A2_g0.9", self_loop_mdp(3, 2, 0.9, r=rng.uniform(-1, 1, (3, 2))),
                        rng.standard_normal((3, 2))))
    return out


def softmax_sup_constants(n_actions: int) -> tuple[float, float]:
    r"""Constants ``(G^2, F)`` of Assumption 5 valid for every tabular softmax parameter.

    .. math::
        \sup_\theta \max_s \mathbb{E}_{a\sim\pi}\|\nabla\log\pi(a|s)\|^2 = \sup_p (1 - \|p\|^2) = 1 - 1/A,
        \qquad
        \sup_\theta \max_s \|\operatorname{diag}(p) - pp^\top\|_2 = 1/2 \;(A \ge 2),

    the second because :math:`u^\top(\operatorname{diag}p - pp^\top)u = \operatorname{Var}_p(u)
    \le (\max u - \min u)^2/4 \le 1/2` for :math:`\|u\| = 1`, with equality for two actions of
    probability 1/2.  (For tabular softmax the Hessian of :math:`\log\pi(a|s)` does not depend on
    :math:`a`, so the expectation in (18) is the norm itself.)

    Parameters
    ----------
    n_actions : int

    Returns
    -------
    (G2, F) : tuple of float
    """
    A = _check_size(n_actions, "n_actions")
    return 1.0 - 1.0 / A, (0.5 if A >= 2 else 0.0)
