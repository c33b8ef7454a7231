"""The built-in verification suite: which MDPs and policies, and which cases run on them.

The default suite: random dense MDPs of several sizes and discount factors, a Garnet MDP, a
RiverSwim-like chain, a 5x5 gridworld and the Gymnasium toy-text environments FrozenLake 4x4
(slippery) and CliffWalking (plus Taxi when :data:`WITH_TAXI`), with rewards on transitions, read
from the tables shipped with the package (:func:`tabular_mdps.gym_table`), so the suite is the
same whether or not gymnasium is installed. Each MDP comes with a fixed policy (seeded Gaussian
logits), so every number of the report is reproducible from ``--seed``. ``--quick`` uses a smaller suite and fewer samples.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .case import Case

__all__ = ["SuiteMDP", "build_mdps", "build_cases", "payload", "describe", "save_mdps",
           "ESTIMATOR_CONFIGS", "from_payload"]

#: Family-wise error rate of all exact-vs-Monte-Carlo comparisons of one ``verify`` run.
FWER = 1e-3

#: (label, registry name, params) of every estimator the audit runs.
ESTIMATOR_CONFIGS = (
    ("reinforce", "reinforce", {}),
    ("gpomdp", "gpomdp", {}),
    ("pgt", "pgt", {}),
    ("ugpomdp", "ugpomdp", {}),
    ("alpha_ugpomdp_0.5", "alpha_ugpomdp", {"alpha": 0.5}),
    ("qpgt", "qpgt", {}),
    ("alpha_qpgt_0.25", "alpha_qpgt", {"alpha": 0.25}),
    ("rpg", "rpg", {}),
)


class SuiteMDP:
    """An MDP of the suite with its policy logits and a description."""

    def __init__(self, name: str, mdp, theta: np.ndarray, description: str):
        self.name = name
        self.mdp = mdp
        self.theta = np.asarray(theta, dtype=np.float64)
        self.description = description


def _logits(rng, S, A, scale):
    return scale * rng.standard_normal((S, A))


def build_mdps(seed: int = 0, quick: bool = False, files=None, theta=None) -> dict[str, SuiteMDP]:
    """The suite's MDPs, keyed by a short name; ``files`` replaces the built-in suite.

    ``theta`` (a ``.npy``/``.npz`` file of logits, with ``files`` only) replaces the seeded random
    logits of every file's policy; its shape must fit each file's (S, A).

    Raises a ``ValueError`` subclass naming the file for any unreadable or malformed MDP file.
    """
    from tabular_mdps import load_mdp, random_mdp
    from tabular_mdps.io import load_theta

    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    out: dict[str, SuiteMDP] = {}
    if theta is not None and not files:
        raise ValueError("--theta needs --mdp: the logits are for the MDPs of those files")
    if files:
        for i, f in enumerate(files):
            m = load_mdp(f)
            name = f"file{i}_{Path(f).stem}"
            logits = _logits(rng, m.n_states, m.n_actions, 1.0)   # drawn anyway: same seeds
            if theta is not None:
                logits = load_theta(theta, m.n_states, m.n_actions)
            how = "" if theta is None else f", logits from {theta}"
            out[name] = SuiteMDP(name, m, logits, f"loaded from {f}{how}")
        return out
    specs = [("rand_s3a2_g0.5", 3, 2, 0.5, None, 1.0)]
    if quick:
        specs += [("rand_s4a3_g0.8", 4, 3, 0.8, None, 1.5)]
    else:
        specs += [("rand_s5a3_g0.9", 5, 3, 0.9, None, 1.5),
                  ("rand_s8a4_g0.95", 8, 4, 0.95, None, 1.0),
                  ("garnet_s12a3b3_g0.9", 12, 3, 0.9, 3, 3.0)]
    for name, S, A, g, b, scale in specs:
        m = random_mdp(S, A, gamma=g, branching=b, rng=rng)
        out[name] = SuiteMDP(name, m, _logits(rng, S, A, scale),
                             f"random MDP S={S} A={A} gamma={g}" + (f" branching={b}" if b else "")
                             + f", Gaussian logits x{scale}")
    try:
        from tabular_mdps import classic
    except ImportError:  # pragma: no cover - classic MDPs are part of the package
        classic = None
    if classic is not None:
        ch = classic.chain(n_states=5 if quick else 6, gamma=0.9)
        out["chain"] = SuiteMDP("chain", ch, _logits(rng, ch.n_states, ch.n_actions, 0.5),
                                f"RiverSwim-like chain S={ch.n_states} gamma=0.9")
        if not quick:
            gw = classic.gridworld(rng=rng, gamma=0.9) if _accepts_rng(classic.gridworld) \
                else classic.gridworld(gamma=0.9)
            out["gridworld"] = SuiteMDP("gridworld", gw, _logits(rng, gw.n_states, gw.n_actions, 0.5),
                                        f"gridworld S={gw.n_states} gamma=0.9")
            for key, name, label in _GYM_SUITE:
                m = classic.gym_table(name)
                out[key] = SuiteMDP(key, m, _logits(rng, m.n_states, m.n_actions, 0.5),
                                    f"Gymnasium {label} (shipped table; rewards on transitions, "
                                    f"sink state {m.n_states - 1}), gamma={m.gamma}")
    return out


#: Taxi (501 states, 3006 state-action pairs) in the full suite; see the README for its cost.
WITH_TAXI = False

#: (suite key, shipped table, description) of the Gymnasium environments of the full suite.
_GYM_SUITE = (("frozenlake", "FrozenLake-v1", "FrozenLake-v1 4x4 (slippery)"),
              ("cliffwalking", "CliffWalking-v1", "CliffWalking-v1")) + (
    (("taxi", "Taxi-v4", "Taxi-v4"),) if WITH_TAXI else ())


def _accepts_rng(fn) -> bool:
    import inspect

    return "rng" in inspect.signature(fn).parameters


def payload(s: SuiteMDP) -> dict:
    """The picklable arrays a worker needs to rebuild an MDP and its policy."""
    m = s.mdp.to_dense()
    r = m.r if m.R is None else m.R                 # (S, A), or (S, A, S) rewards on transitions
    return {"P": np.asarray(m.P), "r": np.asarray(r), "rho": np.asarray(m.rho),
            "gamma": np.float64(m.gamma), "theta": s.theta}


def from_payload(p: dict):
    """``(mdp, policy)`` rebuilt from :func:`payload`."""
    from tabular_mdps import FiniteMDP, SoftmaxPolicy

    return FiniteMDP(p["P"], p["r"], p["rho"], float(p["gamma"])), SoftmaxPolicy(p["theta"])


def describe(s: SuiteMDP) -> dict:
    """JSON-ready description of a suite MDP."""
    return {"description": s.description, "n_states": s.mdp.n_states, "n_actions": s.mdp.n_actions,
            "gamma": s.mdp.gamma, "r_max": s.mdp.r_max}


def save_mdps(mdps: dict[str, SuiteMDP], folder: Path) -> list[Path]:
    """Write every suite MDP (and its logits) to ``folder/<name>.npz`` atomically; returns the files."""
    from tabular_mdps import save_mdp
    from tabular_mdps.io import save_theta

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, s in mdps.items():
        save_mdp(s.mdp, folder / f"{name}.npz")
        save_theta(s.theta, folder / f"{name}.theta.npy")
        written += [folder / f"{name}.npz", folder / f"{name}.theta.npy"]
    return written


def build_cases(mdps: dict[str, SuiteMDP], quick: bool = False, out_dir=None) -> list[Case]:
    """Every case of the audit, in a fixed order (the order fixes the seeds).

    The Monte Carlo comparisons of all estimator cases share one family-wise error rate
    (:data:`FWER`): each case runs at ``FWER / n_cases`` (Bonferroni), so a correct toolkit makes
    ``verify`` report an exact/Monte Carlo disagreement with probability at most 1e-3.
    """
    n_mc = 20_000 if quick else 200_000
    n_est_cases = len(mdps) * len(ESTIMATOR_CONFIGS)
    cases: list[Case] = []
    for name in mdps:
        for label, est, params in ESTIMATOR_CONFIGS:
            cases.append(Case(f"estimator.{name}.{label}", "estimator",
                              {"mdp": name, "label": label, "estimator": est, "params": params, "n": n_mc,
                               "alpha_fw": FWER / n_est_cases}, mdp=name))
        cases.append(Case(f"bounds.{name}", "bounds",
                          {"mdp": name, "alphas": [0.0, 0.25, 0.5, 0.75], "n": n_mc // 4,
                           "fwer": FWER / len(mdps)}, mdp=name))
        cases.append(Case(f"smoothness.{name}", "smoothness",
                          {"mdp": name, "n_policies": 2 if quick else 6}, mdp=name))
        cases.append(Case(f"mse_budget.{name}", "mse_budget",
                          {"mdp": name, "budgets": [1e3, 1e4, 1e5, 1e6]}, mdp=name))
    first = next(iter(mdps))
    cases.append(Case(f"convergence.{first}", "convergence",
                      {"K": 30 if quick else 150, "R": 4 if quick else 8, "m": 4}, mdp=first))
    # the search is bounded by a number of local optimisations, not by wall-clock time, so that its
    # result (like every other number of results.json) depends on the seed only
    cases.append(Case("tightness", "tightness",
                      {"max_searches": 1 if quick else 6,
                       "out_dir": None if out_dir is None else str(out_dir)}))
    # exact: the nu bounds of (29) with rewards on transitions; the small search fits either budget
    cases.append(Case("stochastic_rewards", "stochastic_rewards", {"quick": True}))
    cases.append(Case("proofs", "proofs", {}))
    cases.append(Case("experiments", "experiments", {"quick": bool(quick)}))  # upg_theory.experiments
    return cases
