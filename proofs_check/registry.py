"""Registration and execution of checks; turning verdicts into statuses.

A *check* is a function of no arguments returning an :class:`Outcome`; it is registered under
a stable finding id and the paper location it audits.  :func:`run_check` runs one check and never
raises: an exception (or exceeding the time limit) becomes a ``not_checkable`` finding carrying
the exception text, so one failing check never stops the audit.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass
from typing import Callable

from .findings import (NOT_CHECKABLE, REFUTED, VERIFIED, VERIFIED_AFTER_CORRECTION, Finding)
from .primitives import Verdict

__all__ = ["Outcome", "Check", "Registry", "outcome", "outcome_with_correction", "not_checkable",
           "run_check", "CheckTimeout", "DEFAULT_TIME_LIMIT"]

#: Seconds one check may take before it is stopped and reported ``not_checkable``.
DEFAULT_TIME_LIMIT = 60.0


@dataclass(frozen=True)
class Outcome:
    """What a check returns: the finding without its id and source."""

    statement: str
    method: str
    status: str
    detail: str = ""


def _join(*parts: str) -> str:
    """Join detail fragments into sentences (each ends with a full stop)."""
    out = []
    for part in parts:
        part = (part or "").strip()
        if part:
            out.append(part if part.endswith((".", "!", "?", ")")) or "\n" in part else part + ".")
    # a multi-line part (a table) keeps its own lines
    return ("\n" if any("\n" in part for part in out) else " ").join(out)


def outcome(statement: str, verdict: Verdict, *, note: str = "", if_refuted: str = "",
            if_verified: str = "") -> Outcome:
    """Outcome of a claim decided by one verdict: verified / refuted / not_checkable.

    Parameters
    ----------
    statement : str
        The claim (sympy-printable).
    verdict : Verdict
    note : str
        Always appended to the detail.
    if_refuted, if_verified : str
        Appended to the detail only in that case (e.g. the corrected value, whether the final
        result stands).
    """
    if verdict.holds is True:
        return Outcome(statement, verdict.method, VERIFIED, _join(verdict.detail, if_verified, note))
    if verdict.holds is False:
        return Outcome(statement, verdict.method, REFUTED, _join(verdict.detail, if_refuted, note))
    return Outcome(statement, verdict.method, NOT_CHECKABLE, _join(verdict.detail, note))


def outcome_with_correction(statement: str, printed: Verdict, corrected: Verdict, *,
                            correction: str, consequence: str, note: str = "") -> Outcome:
    """Outcome of a displayed step that may fail as printed but hold after a correction.

    ``printed`` holds: verified.  ``printed`` fails and ``corrected`` holds:
    verified_after_correction, with ``correction`` (the corrected expression) and
    ``consequence`` (whether the final result stands) in the detail.  Both fail: refuted.
    Anything undecided: not_checkable.
    """
    method = f"as printed: {printed.method}; corrected: {corrected.method}"
    if printed.holds is True:
        return Outcome(statement, printed.method, VERIFIED, _join(printed.detail, note))
    if printed.holds is None or corrected.holds is None:
        return Outcome(statement, method, NOT_CHECKABLE, _join(printed.detail, corrected.detail, note))
    if corrected.holds is True:
        return Outcome(statement, method, VERIFIED_AFTER_CORRECTION,
                       _join(f"Fails as printed ({printed.detail})." if printed.detail else
                             "Fails as printed.", f"Correction: {correction}.", consequence, note))
    return Outcome(statement, method, REFUTED,
                   _join(f"Fails as printed ({printed.detail}); the proposed correction "
                         f"({correction}) fails too ({corrected.detail}).", note))


def not_checkable(statement: str, reason: str, method: str = "not decidable here") -> Outcome:
    """Outcome for a claim that cannot be decided (e.g. a missing dependency)."""
    return Outcome(statement, method, NOT_CHECKABLE, reason)


@dataclass(frozen=True)
class Check:
    """A registered check: ``run()`` returns an :class:`Outcome`."""

    id: str
    source: str
    run: Callable[[], Outcome]


class Registry:
    """An ordered collection of checks of one module."""

    def __init__(self):
        self.checks: list[Check] = []

    def check(self, id: str, source: str):
        """Decorator registering a function of no arguments under ``id`` and ``source``."""
        def deco(fn):
            self.add(id, source, fn)
            return fn
        return deco

    def add(self, id: str, source: str, fn: Callable[[], Outcome]) -> None:
        """Register ``fn`` under ``id``.

        Raises
        ------
        ValueError
            If ``id`` is already registered here.
        """
        if any(c.id == id for c in self.checks):
            raise ValueError(f"check id {id!r} registered twice")
        self.checks.append(Check(id, source, fn))


class CheckTimeout(BaseException):
    """Raised inside a check that exceeds its time limit.

    A ``BaseException`` so that broad ``except Exception`` clauses inside sympy cannot swallow it.
    """


def _alarm_usable() -> bool:
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


def run_check(check: Check, time_limit: float | None = DEFAULT_TIME_LIMIT) -> Finding:
    """Run one check and return its finding; never raises.

    Parameters
    ----------
    check : Check
    time_limit : float or None
        Seconds before the check is interrupted (POSIX main thread only; elsewhere unlimited).

    Returns
    -------
    Finding
        The check's outcome, or ``not_checkable`` with the exception text if it raised or timed out.
    """
    use_alarm = bool(time_limit) and _alarm_usable()
    previous = None
    if use_alarm:
        def _on_alarm(signum, frame):
            raise CheckTimeout(f"check exceeded its time limit of {time_limit:g} s")
        previous = signal.signal(signal.SIGALRM, _on_alarm)
        signal.setitimer(signal.ITIMER_REAL, time_limit)
    start = time.perf_counter()
    try:
        out = check.run()
        if not isinstance(out, Outcome):
            raise TypeError(f"check returned {type(out).__name__}, not Outcome")
        return Finding(check.id, check.source, out.statement, out.method, out.status, out.detail)
    except (Exception, CheckTimeout) as exc:  # one failing check never stops the audit
        return Finding(check.id, check.source, statement="(the check raised before stating its claim)",
                       method="exception while checking", status=NOT_CHECKABLE,
                       detail=f"{type(exc).__name__}: {exc} (after {time.perf_counter() - start:.1f} s)")
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
