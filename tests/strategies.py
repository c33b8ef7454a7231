"""The project's hypothesis strategies are the shipped ones: :mod:`upg_theory.testing.strategies`.

This module only re-exports them, so that ``from strategies import ...`` in the tests and
``from upg_theory.testing.strategies import ...`` in a user's tests draw from one copy.
"""

from upg_theory.testing.strategies import *  # noqa: F401,F403
from upg_theory.testing.strategies import __all__  # noqa: F401
