"""Finite MDPs, softmax policies and their exact evaluation by linear solves."""

from .evaluation import (Evaluation, evaluate, policy_gradient, policy_hessian, state_action_kernel,
                         state_kernel)
from .generators import random_mdp, random_policy_logits
from .linalg import Resolvent, resolvent
from .model import ROW_SUM_TOL, FiniteMDP, MDPValidationError
from .policies import LogLinearPolicy, SoftmaxPolicy, els_constants, uniform_policy

__all__ = [
    "FiniteMDP", "MDPValidationError", "ROW_SUM_TOL", "random_mdp", "random_policy_logits",
    "SoftmaxPolicy", "LogLinearPolicy", "els_constants", "uniform_policy",
    "Evaluation", "evaluate", "policy_gradient", "policy_hessian", "state_kernel",
    "state_action_kernel", "Resolvent", "resolvent",
]
