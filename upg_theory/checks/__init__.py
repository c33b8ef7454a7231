"""Checks of the paper's claims: exact (linear solves) vs Monte Carlo vs the printed bound.

Each check returns a :class:`~upg_theory.checks.result.CheckResult` (inputs, numbers, verdict,
detail, optional table rows; ``to_dict()`` is JSON-ready).

1. :func:`second_moment_check`, :func:`second_moment_suite` -- eq. (29), Theorems 6 / 8;
2. :func:`tightness_search`, :func:`tightness_suite` -- the largest :math:`E\\|g\\|^2/\\nu`;
3. :func:`smoothness_check`, :func:`smoothness_suite` -- Lemma 3;
4. :func:`convergence_check`, :func:`convergence_suite` -- Proposition 1 / Corollary 2, eq. (20),
   with the PG loop of eq. (10) in :func:`run_pg`;
5. :func:`mse_budget` -- exact MSE at a fixed transition budget, GPOMDP(H) vs unbiased.
"""

from .bound_check import (DEFAULT_ALPHAS, GEOMETRIC_ESTIMATORS, estimator_configs, second_moment_check,
                          second_moment_suite)
from .convergence import UNBIASED_CONFIGS, convergence_check, convergence_suite, default_step_size
from .instances import (Instance, default_instances, deterministic_mdp, random_instances, self_loop_mdp,
                        single_state_mdp, softmax_sup_constants)
from .mse_budget import mse, mse_budget
from .pg import PGRun, run_pg, run_pg_many
from .result import (COUNTEREXAMPLE, HOLDS, INCONCLUSIVE, MC_DISAGREES, NO_COUNTEREXAMPLE, NOT_APPLICABLE,
                     VERDICTS, VIOLATED, CheckResult, combine_verdicts)
from .smoothness import hessian_spectral_norm, smoothness_check, smoothness_suite
from .tightness import (best_reward_vertex, constant_reward_ratio, proof_chain_ratio_bound, ratio_analysis,
                        reward_quadratic_form, tightness_search, tightness_suite)

__all__ = [
    "CheckResult", "VERDICTS", "HOLDS", "VIOLATED", "INCONCLUSIVE", "MC_DISAGREES", "COUNTEREXAMPLE",
    "NO_COUNTEREXAMPLE", "NOT_APPLICABLE", "combine_verdicts",
    "GEOMETRIC_ESTIMATORS", "DEFAULT_ALPHAS", "estimator_configs", "second_moment_check",
    "second_moment_suite",
    "tightness_search", "tightness_suite", "ratio_analysis", "constant_reward_ratio",
    "proof_chain_ratio_bound", "reward_quadratic_form", "best_reward_vertex",
    "smoothness_check", "smoothness_suite", "hessian_spectral_norm",
    "UNBIASED_CONFIGS", "convergence_check", "convergence_suite", "default_step_size",
    "PGRun", "run_pg", "run_pg_many",
    "mse", "mse_budget",
    "Instance", "default_instances", "random_instances", "single_state_mdp", "self_loop_mdp",
    "deterministic_mdp", "softmax_sup_constants",
]
