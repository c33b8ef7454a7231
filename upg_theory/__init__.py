"""upg-theory: unbiased random-horizon policy-gradient estimators, checked against exact truth.

Submodules: :mod:`upg_theory.estimators` (samplers and exact moments of every estimator),
:mod:`upg_theory.bounds` (the paper's constants), :mod:`upg_theory.checks` (exact / Monte Carlo /
bound comparisons), :mod:`upg_theory.cli` (the ``upg-theory`` command).
"""

import importlib

__all__ = ["estimators", "bounds", "exact_moments", "checks", "__version__"]
__version__ = "0.1.0"


def __getattr__(name):
    # submodules load on first use so that `import upg_theory` stays light for the CLI
    if name in {"estimators", "bounds", "exact_moments", "checks", "statistics", "sampling"}:
        return importlib.import_module(f"upg_theory.{name}")
    raise AttributeError(f"module 'upg_theory' has no attribute {name!r}")
