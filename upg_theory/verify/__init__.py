"""``upg-theory verify``: the whole audit in one command (suite, runner, case functions, report)."""

from .runner import INTERRUPT_AFTER_ENV, Case, run_cases, run_verify

__all__ = ["run_verify", "run_cases", "Case", "INTERRUPT_AFTER_ENV"]
