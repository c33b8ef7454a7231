"""The whole audit: collect the checks of every module and run them.

Modules, in report order: :mod:`~proofs_check.lemma7`, :mod:`~proofs_check.lemmas12`,
:mod:`~proofs_check.gradient_forms`, :mod:`~proofs_check.iteration_complexity`,
:mod:`~proofs_check.policy_constants`, :mod:`~proofs_check.batch_variance`, :mod:`~proofs_check.theorem8`, :mod:`~proofs_check.f1f2`, :mod:`~proofs_check.corollary3`,
:mod:`~proofs_check.remarks`, :mod:`~proofs_check.figures_claims`,
:mod:`~proofs_check.bounds_agreement`.
"""

from __future__ import annotations

import importlib

from .findings import NOT_CHECKABLE, Finding
from .registry import DEFAULT_TIME_LIMIT, Check, run_check

__all__ = ["MODULES", "TOOLKIT_MODULES", "all_checks", "run_all", "run_checks"]

#: Check modules in report order.
MODULES = ("lemma7", "lemmas12", "gradient_forms", "iteration_complexity", "policy_constants", "batch_variance",
           "theorem8", "f1f2", "corollary3", "remarks", "figures_claims", "bounds_agreement")
#: Modules whose checks compare the toolkit with the audit (not claims of the paper).
TOOLKIT_MODULES = ("bounds_agreement",)


def all_checks() -> tuple[list[Check], list[Finding]]:
    """Import every check module and return ``(checks, import_failures)``.

    A module that fails to import is reported as one ``not_checkable`` finding
    ``audit.import.<module>`` instead of stopping the audit.

    Raises
    ------
    ValueError
        If two checks share an id (a programming error, caught by the test suite).
    """
    checks: list[Check] = []
    failures: list[Finding] = []
    for name in MODULES:
        try:
            mod = importlib.import_module(f"proofs_check.{name}")
        except Exception as exc:  # one broken module never stops the audit
            failures.append(Finding(f"audit.import.{name}", f"proofs_check.{name}",
                                    "(module not imported)", "import", NOT_CHECKABLE,
                                    f"{type(exc).__name__}: {exc}",
                                    scope="toolkit" if name in TOOLKIT_MODULES else "paper"))
            continue
        checks.extend(mod.registry.checks)
    seen = set()
    for c in checks:
        if c.id in seen:
            raise ValueError(f"duplicate finding id {c.id!r}")
        seen.add(c.id)
    return checks, failures


def run_checks(checks, time_limit: float | None = DEFAULT_TIME_LIMIT) -> list[Finding]:
    """Run the given checks in order; each yields exactly one finding."""
    return [run_check(c, time_limit) for c in checks]


def run_all(prefix: str | None = None, time_limit: float | None = DEFAULT_TIME_LIMIT) -> list[Finding]:
    """Run the audit of the paper's derivations.

    Parameters
    ----------
    prefix : str, optional
        Only run checks whose id starts with this (e.g. ``"theorem8."``).
    time_limit : float or None
        Seconds per check before it is reported ``not_checkable`` (POSIX main thread only).

    Returns
    -------
    list of Finding
        One finding per check, in report order; never raises for a failing check.

    Raises
    ------
    ValueError
        If ``prefix`` is not a string or ``time_limit`` is not positive.
    """
    if prefix is not None and not isinstance(prefix, str):
        raise ValueError(f"prefix must be a string or None; got {prefix!r}")
    if time_limit is not None and not time_limit > 0:
        raise ValueError(f"time_limit must be positive or None; got {time_limit!r}")
    checks, failures = all_checks()
    if prefix:
        checks = [c for c in checks if c.id.startswith(prefix)]
        failures = [f for f in failures if f.id.startswith(prefix)]
    return failures + run_checks(checks, time_limit)
