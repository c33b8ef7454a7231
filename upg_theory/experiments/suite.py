"""The MDPs of the training experiments (a parameter: any list of named MDPs works).

The default list uses only what :mod:`tabular_mdps` builds without optional extras -- RiverSwim
(:func:`tabular_mdps.classic.chain`, normalised rewards), a slippery 5x5 gridworld, a dense random
MDP and a Garnet MDP (:func:`tabular_mdps.generators.random_mdp`) -- plus FrozenLake-v1 and
CliffWalking-v1 when their tables can be read (:func:`tabular_mdps.from_gymnasium` with the
optional ``gymnasium`` extra). ``--mdp FILE ...`` replaces the list. The discount factor of each
MDP is replaced by each γ of the protocol (for files, the description says so and names both).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["ExperimentMDP", "default_mdps", "quick_mdps", "tiny_mdps", "mdps_from_files",
           "SUITE_SEED", "expected_reward_form", "check_sizes", "MAX_PARAMETERS", "MAX_DENSE_BYTES"]

#: Largest S*A: the step size needs the dense Hessian, d x d float64 (134 MB at d = 4096), and
#: its 2-norm (an SVD, O(d^3)).
MAX_PARAMETERS = 4096
#: Largest dense copy of P (S*A*S float64), the limit ``verify`` applies too.
MAX_DENSE_BYTES = 1 << 30

#: Seed of the random suite MDPs: the instances are fixed, whatever ``--seed`` is.
SUITE_SEED = 20_240_531


@dataclass(frozen=True)
class ExperimentMDP:
    """A named MDP of the experiments (its γ is replaced by the protocol's)."""

    name: str
    mdp: object
    description: str


def _random(name, S, A, branching, seed_index):
    from tabular_mdps import random_mdp

    rng = np.random.default_rng(np.random.SeedSequence(SUITE_SEED).spawn(seed_index + 1)[-1])
    kind = f"Garnet MDP S={S} A={A} branching={branching}" if branching else f"random MDP S={S} A={A}"
    return ExperimentMDP(name, random_mdp(S, A, gamma=0.9, branching=branching, rng=rng),
                         kind + " (Dirichlet rows, rewards U[-1, 1))")


def _chain(n=6):
    from tabular_mdps import chain

    return ExperimentMDP("riverswim", chain(n, gamma=0.9, small_reward=0.005, large_reward=1.0),
                         f"RiverSwim S={n} (Strehl & Littman 2008, rewards 0.005 / 1)")


def _grid():
    from tabular_mdps import gridworld

    return ExperimentMDP("gridworld", gridworld(5, slip=0.1, gamma=0.9),
                         "gridworld 5x5, slip 0.1, goal reward 1 (bottom-right)")


def expected_reward_form(mdp):
    """``mdp`` itself, or -- if the sampler refuses its rewards on transitions -- the same MDP with
    the expected rewards r̄(s, a) (same J, ∇J and J*; only the reward noise of a sample is lost)."""
    if not getattr(mdp, "has_transition_rewards", False):
        return mdp, False
    from tabular_mdps import SoftmaxPolicy

    from .. import estimators

    try:
        estimators.make("ugpomdp").sample(mdp, SoftmaxPolicy(np.zeros(mdp.shape)), 1, rng=0)
    except NotImplementedError:
        return mdp.with_rewards(mdp.r), True
    return mdp, False


def _toy_text(env_id: str, name: str):
    """A Gymnasium toy-text MDP: the table shipped with :mod:`tabular_mdps` if there is one, else
    imported from an installed gymnasium, else None."""
    mdp, source = None, ""
    try:
        from tabular_mdps import gym_table

        mdp, source = gym_table(env_id), "shipped table"
    except (ImportError, ValueError):
        try:
            import gymnasium as gym
        except ImportError:
            return None
        from tabular_mdps import from_gymnasium

        env = gym.make(env_id)
        try:
            mdp, source = from_gymnasium(env, gamma=0.9), "imported from gymnasium"
        finally:
            env.close()
    mdp, replaced = expected_reward_form(mdp)
    note = ", expected rewards" if replaced else ""
    return ExperimentMDP(name, mdp, f"Gymnasium {env_id} ({source}{note})")


def default_mdps() -> list[ExperimentMDP]:
    """The default suite (see the module docstring), FrozenLake / CliffWalking when available."""
    out = [_chain(), _grid(), _random("random_s10a3", 10, 3, None, 0),
           _random("garnet_s20a4b3", 20, 4, 3, 1)]
    for env_id, name in (("FrozenLake-v1", "frozenlake"), ("CliffWalking-v1", "cliffwalking")):
        m = _toy_text(env_id, name)
        if m is not None:
            out.append(m)
    return out


def quick_mdps() -> list[ExperimentMDP]:
    """``--quick``: RiverSwim and a small random MDP."""
    return [_chain(), _random("random_s10a3", 10, 3, None, 0)]


def tiny_mdps() -> list[ExperimentMDP]:
    """The ``verify`` stage: one small random MDP."""
    return [_random("random_s5a2", 5, 2, None, 2)]


def check_sizes(mdps) -> None:
    """Refuse, before any folder is made or any work done, an MDP too large for the experiments.

    Raises
    ------
    UserInputError
        Naming the MDP, its size and what does not fit: a dense copy of P (the run keys hash it)
        beyond :data:`MAX_DENSE_BYTES` (1 GiB, as in ``verify``), or more than
        :data:`MAX_PARAMETERS` policy parameters (the dense Hessian of the step size).
    """
    from ..errors import UserInputError

    for m in mdps:
        S, A = int(m.mdp.n_states), int(m.mdp.n_actions)
        dense = 8 * S * A * S
        if dense > MAX_DENSE_BYTES:
            raise UserInputError(f"{m.name} ({m.description}): S={S} A={A} is too large for the "
                                 f"experiments, which hash a dense copy of P (S*A*S float64 = "
                                 f"{dense / 1e9:.3g} GB; at most {MAX_DENSE_BYTES / 1e9:.3g} GB)")
        if S * A > MAX_PARAMETERS:
            raise UserInputError(f"{m.name} ({m.description}): S*A = {S * A} policy parameters; the "
                                 "experiments' step size needs the dense Hessian (d x d float64 = "
                                 f"{8 * (S * A) ** 2 / 1e9:.3g} GB), at most {MAX_PARAMETERS}")


def mdps_from_files(files, gammas=None) -> list[ExperimentMDP]:
    """MDPs loaded from ``.npz`` / ``.json`` files (:func:`tabular_mdps.load_mdp`), named after them.

    The experiments run every MDP at each γ of the protocol (``gammas``, default
    :data:`~.protocol.GAMMAS`), not at the file's: the description says both, so the report
    states which γ each run used.

    Raises the loader's one-line ``ValueError`` for an unreadable or malformed file.
    """
    from tabular_mdps import load_mdp

    from .protocol import GAMMAS

    used = ", ".join(f"{g:g}" for g in (gammas or GAMMAS))
    out, seen = [], set()
    for i, f in enumerate(files):
        mdp, replaced = expected_reward_form(load_mdp(f))
        stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in Path(f).stem) or "mdp"
        name = stem if stem not in seen else f"{stem}_{i}"
        seen.add(name)
        out.append(ExperimentMDP(name, mdp, f"loaded from {f}"
                                 + (" (expected rewards)" if replaced else "")
                                 + f"; the file's γ = {mdp.gamma:g} is not used: run at the "
                                   f"protocol's γ = {used}"))
    return out
