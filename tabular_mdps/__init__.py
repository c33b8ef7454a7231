"""Finite MDPs, softmax policies and their exact evaluation by linear solves.

The public API contract (DESIGN.md)::

    from tabular_mdps import (FiniteMDP, random_mdp, load_mdp, save_mdp, SoftmaxPolicy,
                              evaluate, policy_gradient, policy_hessian, optimal_value, els_constants)
"""

from .classic import GRID_ACTIONS, chain, grid_cells, gridworld
from .gym_tables import GYM_TABLES, gym_table, gym_table_provenance
from .gymnasium_import import (GymnasiumImport, TimeLimitIgnoredWarning, from_gymnasium,
                               import_gymnasium)
from .evaluation import (Evaluation, PolicyEvaluation, evaluate, policy_gradient, policy_hessian,
                         state_action_kernel, state_kernel)
from .generators import random_mdp, random_policy_logits
from .io import MDPFileError, load_mdp, load_theta, save_mdp, save_theta
from .linalg import Resolvent, resolvent
from .model import ROW_SUM_TOL, FiniteMDP, MDPValidationError
from .optimal import OptimalResult, optimal_value, policy_iteration, value_iteration
from .policies import LogLinearPolicy, SoftmaxPolicy, els_constants, uniform_policy

__all__ = [
    "FiniteMDP", "MDPValidationError", "ROW_SUM_TOL", "random_mdp", "random_policy_logits",
    "SoftmaxPolicy", "LogLinearPolicy", "els_constants", "uniform_policy",
    "Evaluation", "PolicyEvaluation", "evaluate", "policy_gradient", "policy_hessian", "state_kernel",
    "state_action_kernel", "Resolvent", "resolvent",
    "chain", "gridworld", "grid_cells", "from_gymnasium", "GRID_ACTIONS",
    "import_gymnasium", "GymnasiumImport", "TimeLimitIgnoredWarning",
    "gym_table", "gym_table_provenance", "GYM_TABLES",
    "MDPFileError", "load_mdp", "save_mdp", "load_theta", "save_theta",
    "OptimalResult", "optimal_value", "policy_iteration", "value_iteration",
]
