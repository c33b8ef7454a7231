"""``upg-theory verify``: the whole audit in one command (suite, runner, case functions, report).

Modules, in import order (each imports only those before it): ``case`` (a case and its key),
``executors``, ``suite``, ``cases`` (the case functions), ``report``, ``runner``.
"""

from .case import Case
from .runner import INTERRUPT_AFTER_ENV, run_cases, run_verify

__all__ = ["run_verify", "run_cases", "Case", "INTERRUPT_AFTER_ENV"]
