"""Training experiments of Section 5 / Appendix H on finite MDPs, with the exact J of every iterate.

The application layer's ``upg-theory experiments``: policy gradient (eq. 10) with every
estimator of the paper on tabular softmax policies, learning curves of exact J against
iterations and against sampled transitions, each claim of Section 5 / Appendix H as a tested
finding (unpaired exact tests of independent runs, Holm, runs by a power design), and the
three-way comparison of the estimator rankings predicted by the bound (ν E[H], eq. 29), by the
exact moments and observed in training.

Nothing in the library imports this package.
"""

from .protocol import DEFAULT, ESTIMATORS, QUICK, TINY, EstimatorConfig, Protocol
from .runner import analyse, build_instances, collect, print_summary, run_experiments
from .suite import ExperimentMDP, default_mdps, mdps_from_files, quick_mdps, tiny_mdps
from .training import Instance, prepare_instance, step_size, train

__all__ = ["Protocol", "EstimatorConfig", "ESTIMATORS", "DEFAULT", "QUICK", "TINY",
           "run_experiments", "print_summary", "build_instances", "collect", "analyse",
           "ExperimentMDP", "default_mdps", "quick_mdps", "tiny_mdps", "mdps_from_files",
           "Instance", "prepare_instance", "step_size", "train"]
