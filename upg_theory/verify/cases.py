"""The case functions of ``upg-theory verify``: each turns (params, MDP payload, seed) into JSON.

Each function is pure given its inputs (the random streams come from the seed it is handed), so
cases can run in any process, in any order, on any executor, and give identical results.
"""

from __future__ import annotations

import time

import numpy as np

from .executors import pin_blas_threads
from .suite import from_payload as _from_payload

__all__ = ["CASE_KINDS", "execute"]


def from_payload(payload):
    """``(mdp, policy)`` of a payload, the kernel as CSR where :func:`~upg_theory.verify.cost.
    runs_sparse` says so (large sparse kernels: dense LU and dense sampling tables would grow
    like S^3 and S^2 A); the built-in suite's MDPs stay dense, exactly as before."""
    from .cost import runs_sparse

    mdp, pol = _from_payload(payload)
    P = payload["P"]
    S, A = mdp.n_states, mdp.n_actions
    if S > 2000 and runs_sparse(S, A, int(np.count_nonzero(P))):
        mdp = mdp.to_sparse()
    return mdp, pol


def _estimator_case(params, payload, seed):
    """Exact moments vs Monte Carlo for one estimator (Lemmas 1-2, eqs. 6-13)."""
    from upg_theory import bounds, estimators
    from upg_theory.checks.estimator_check import estimator_check

    mdp, pol = from_payload(payload)
    est = estimators.make(params["estimator"], **params["params"])
    out = estimator_check(est, mdp, pol, n=int(params["n"]), alpha_fw=float(params["alpha_fw"]),
                          rng=np.random.default_rng(seed))
    # the expected length stated by the lemmas, beside the exact expected length of the algorithm
    name = params["estimator"]
    alpha = params["params"].get("alpha")
    if name in ("reinforce", "gpomdp", "pgt"):
        stated = float(est.params.get("horizon") or estimators.default_horizon(mdp.gamma))
    else:
        stated = float(bounds.expected_horizon(name, mdp.gamma, alpha=alpha, convention="lemma"))
    return {"mdp": params["mdp"], "label": params["label"], **out,
            "stated_expected_horizon": stated}


def _instance(payload, name):
    from upg_theory.checks import Instance

    mdp, _ = from_payload(payload)
    return Instance(name, mdp, np.asarray(payload["theta"]))


def _bounds_case(params, payload, seed):
    """Exact and Monte Carlo E||g||^2 against nu of eq. (29), every geometric-horizon estimator."""
    from upg_theory.checks import second_moment_suite

    res = second_moment_suite([_instance(payload, params["mdp"])], alphas=tuple(params["alphas"]),
                              n_mc=int(params["n"]), rng=np.random.default_rng(seed),
                              fwer=float(params["fwer"]))
    return res.to_dict()


def _smoothness_case(params, payload, seed):
    """Lemma 3: ||hess J|| <= L at the suite policy and at random policies of several scales."""
    from upg_theory.checks import smoothness_suite

    res = smoothness_suite([_instance(payload, params["mdp"])], n_policies=int(params["n_policies"]),
                           rng=np.random.default_rng(seed))
    return res.to_dict()


def _mse_budget_case(params, payload, seed):
    """Exact MSE of the averaged gradient at a fixed budget of transitions (GPOMDP(H) vs unbiased)."""
    from upg_theory.checks import mse_budget

    from upg_theory.checks.mse_budget import DEFAULT_ALPHAS, default_horizons

    mdp, pol = from_payload(payload)
    # a plan of the cost model may coarsen the grid (upg_theory.verify.cost); else the defaults
    horizons = (default_horizons(mdp.gamma, factor=float(params["horizon_factor"]))
                if "horizon_factor" in params else None)
    alphas = tuple(params["alphas"]) if "alphas" in params else DEFAULT_ALPHAS
    res = mse_budget(mdp, pol, [float(b) for b in params["budgets"]], horizons=horizons, alphas=alphas)
    return {"mdp": params["mdp"], **res.to_dict()}


def _convergence_case(params, payload, seed):
    """Proposition 1 / Corollary 2: PG runs with exact ||grad J(theta_k)||^2 against eq. (20)."""
    from upg_theory.checks import convergence_suite

    mdp, _ = from_payload(payload)
    res = convergence_suite(mdp, np.asarray(payload["theta"]), rng=np.random.default_rng(seed),
                            K=int(params["K"]), R=int(params["R"]), m=int(params["m"]))
    return res.to_dict()


def _tightness_case(params, payload, seed):
    """Search for the instance maximising E||g||^2 / nu per estimator (a ratio > 1 refutes eq. 29)."""
    from upg_theory.checks import tightness_suite

    # an effectively unlimited clock: the work is bounded by max_searches (deterministic)
    res = tightness_suite(budget_seconds=1e9, max_searches=int(params["max_searches"]),
                          rng=np.random.default_rng(seed), out_dir=params.get("out_dir"))
    return res.to_dict()


def _stochastic_rewards_case(params, payload, seed):
    """Do the nu bounds of eq. (29) hold for bounded stochastic rewards R(s, a, s')? (exact)"""
    from upg_theory.checks.stochastic_rewards import stochastic_reward_check

    seq = np.random.default_rng(seed).integers(2 ** 31)
    return stochastic_reward_check(rng=int(seq), quick=bool(params.get("quick", True))).to_dict()


def _proofs_case(params, payload, seed):
    """The symbolic audit of :mod:`proofs_check`."""
    import proofs_check

    from ..jsonio import to_jsonable

    return {"findings": [to_jsonable(f) for f in proofs_check.run_all()]}


def _experiments_case(params, payload, seed):
    """A small training experiment with exact J (Section 5, Fig. 3 claims)."""
    from ..experiments.stage import verify_case

    return verify_case(params, payload, seed)


#: kind -> case function ``f(params, payload, seed) -> JSON-ready dict``.
CASE_KINDS = {
    "estimator": _estimator_case,
    "bounds": _bounds_case,
    "smoothness": _smoothness_case,
    "mse_budget": _mse_budget_case,
    "convergence": _convergence_case,
    "tightness": _tightness_case,
    "proofs": _proofs_case,
    "stochastic_rewards": _stochastic_rewards_case,
    "experiments": _experiments_case,
}


def execute(kind: str, params: dict, payload: dict | None, seed: np.random.SeedSequence):
    """Run one case; returns ``(result, seconds)``. Module-level so that process pools can pickle it.

    The case runs with one BLAS thread (:func:`~upg_theory.verify.executors.pin_blas_threads`)
    wherever it runs, so its numbers do not depend on the process, the executor or the machine's
    core count.
    """
    t0 = time.perf_counter()
    with pin_blas_threads():
        result = CASE_KINDS[kind](params, payload, seed)
    if "shrunk" in params and isinstance(result, dict):   # said in the result (and the report)
        result = {**result, "shrunk": params["shrunk"]}
    return result, time.perf_counter() - t0
