"""Registration and execution of checks; turning primitive verdicts into graded statuses.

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

import sympy as sp

from .findings import Finding, Reading, headline_status
from .primitives import Verdict
from .verdicts import HOLDS, HOLDS_LOOSELY, MISPRINT, NOT_CHECKABLE, REFUTED

__all__ = ["Outcome", "Check", "Registry", "outcome", "outcome_with_correction", "outcome_loosely",
           "loose_factor",            "outcome_readings", "reading", "not_checkable", "run_check", "CheckTimeout", "DEFAULT_TIME_LIMIT"]

#: Seconds one check may take before it is stopped and reported ``not_checkable``.
DEFAULT_TIME_LIMIT = 60.0


@dataclass(frozen=True)
class Outcome:
    """What a check returns: the finding without its id and source."""

    statement: str
    method: str
    status: str
    detail: str = ""
    readings: tuple = ()
    factor: str = ""
    instances: int = 0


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
            if_verified: str = "", instances: int = 0) -> Outcome:
    """Outcome of a claim decided by one verdict: holds / refuted / not_checkable.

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
    instances : int
        Number of symbolic instances (of fixed size) the check decides, when it is not a proof for
        every size; reported as "holds on N instances".
    """
    if verdict.holds is True:
        return Outcome(statement, verdict.method, HOLDS, _join(verdict.detail, if_verified, note),
                       instances=max(verdict.instances, instances))
    if verdict.holds is False:
        return Outcome(statement, verdict.method, REFUTED, _join(verdict.detail, if_refuted, note))
    return Outcome(statement, verdict.method, NOT_CHECKABLE, _join(verdict.detail, note))


def outcome_with_correction(statement: str, printed: Verdict, corrected: Verdict, *,
                            correction: str, consequence: str, note: str = "") -> Outcome:
    """Outcome of a displayed step that may fail as printed but hold after a correction.

    ``printed`` holds: holds.  ``printed`` fails and ``corrected`` holds:
    misprint, with ``correction`` (the corrected expression) and
    ``consequence`` (whether the final result stands) in the detail.  Both fail: refuted.
    Anything undecided: not_checkable.
    """
    method = f"as printed: {printed.method}; corrected: {corrected.method}"
    if printed.holds is True:
        return Outcome(statement, printed.method, HOLDS, _join(printed.detail, note), instances=printed.instances)
    if printed.holds is None or corrected.holds is None:
        return Outcome(statement, method, NOT_CHECKABLE, _join(printed.detail, corrected.detail, note))
    if corrected.holds is True:
        return Outcome(statement, method, MISPRINT,
                       _join(f"Fails as printed ({printed.detail})." if printed.detail else
                             "Fails as printed.", f"Correction: {correction}.", consequence, note))
    return Outcome(statement, method, REFUTED,
                   _join(f"Fails as printed ({printed.detail}); the proposed correction "
                         f"({correction}) fails too ({corrected.detail}).", note))


def loose_factor(printed, exact, back=None) -> str:
    """The factor printed/exact as a simplified ratio, written in ascending powers (``3/(1+2*gamma)``).

    Parameters
    ----------
    printed, exact : sympy expressions
        The printed value and the exact one it relaxes.
    back : dict, optional
        Substitution applied to the ratio before it is written (e.g. ``{y: sqrt(gamma)}``).
    """
    ratio = sp.factor(sp.cancel(sp.together(printed / exact)))
    if back:
        ratio = sp.factor(sp.cancel(sp.together(ratio.subs(back))))
    num, den = sp.fraction(ratio)
    return _ascending(num) if den == 1 else f"{_ascending(num, True)}/{_ascending(den, True)}"


def _ascending(expr, group=False) -> str:
    """``expr`` as a sum in ascending powers of its one generator, parenthesised if a sum and ``group``."""
    gens = sorted(expr.free_symbols, key=str)
    if len(gens) != 1 or not expr.is_polynomial(gens[0]):
        text = sp.sstr(expr)
        return f"({text})" if group and expr.is_Add else text
    terms = sorted(sp.Poly(expr, gens[0]).terms())
    parts = [sp.sstr(c * gens[0] ** e) for (e,), c in terms]
    text = "+".join(parts).replace("+-", "-")
    return f"({text})" if group and len(parts) > 1 else text


def outcome_loosely(statement: str, as_printed: Verdict, as_bound: Verdict, *, printed, exact, slack: str,
                    back=None, note: str = "") -> Outcome:
    """Outcome of a printed "=" (or constant) that may really be a valid "<=" relaxed by a factor.

    ``as_printed`` holds: holds.  It fails and ``as_bound`` (the printed value as an upper bound of
    the exact one) holds: holds_loosely, reporting the factor printed/exact, computed from
    ``printed`` and ``exact`` by :func:`loose_factor` (``back`` as there), and ``slack`` (what the
    relaxation drops).  Both fail: refuted.  Anything undecided: not_checkable.
    """
    method = f"as printed: {as_printed.method}; as a bound: {as_bound.method}"
    if as_printed.holds is True:
        return Outcome(statement, as_printed.method, HOLDS, _join(as_printed.detail, note),
                       instances=as_printed.instances)
    if as_printed.holds is None or as_bound.holds is None:
        return Outcome(statement, method, NOT_CHECKABLE, _join(as_printed.detail, as_bound.detail, note))
    if as_bound.holds is True:
        factor = loose_factor(printed, exact, back)
        return Outcome(statement, method, HOLDS_LOOSELY,
                       _join(f"Not an equality ({as_printed.detail})." if as_printed.detail else
                             "Not an equality.", f"A valid upper bound, larger by the factor {factor}.", slack, note),
                       factor=factor, instances=as_bound.instances)
    return Outcome(statement, method, REFUTED,
                   _join(f"Neither equal ({as_printed.detail}) nor an upper bound ({as_bound.detail}).", note))


def reading(label: str, verdict: Verdict, *, if_holds: str = "", if_fails: str = "",
            fail_status: str = REFUTED, factor: str = "", explicit: bool = False) -> Reading:
    """One reading of a claim decided by ``verdict``: holds / ``fail_status`` / not_checkable.

    Parameters
    ----------
    label : str
        The reading.
    verdict : Verdict
    if_holds, if_fails : str
        Appended to the reading's detail in that case.
    fail_status : str
        The verdict when ``verdict`` fails (``refuted``, ``inconsistent``, ``holds_loosely``, ...).
    factor : str
        Reported with ``holds_loosely``.
    explicit : bool
        The reading is the paper's own printed sentence or display (its label quotes it); when it
        fails it sets the headline of the finding (:func:`~proofs_check.findings.headline_status`).
    """
    if verdict.holds is True:
        return Reading(label, HOLDS, _join(verdict.detail, if_holds), explicit=explicit)
    if verdict.holds is False:
        return Reading(label, fail_status, _join(verdict.detail, if_fails),
                       factor if fail_status == HOLDS_LOOSELY else "", explicit=explicit)
    return Reading(label, NOT_CHECKABLE, _join(verdict.detail), explicit=explicit)


def outcome_readings(statement: str, method: str, readings, *, note: str = "") -> Outcome:
    """Outcome of a claim with several natural readings, headed by :func:`~proofs_check.findings.headline_status`.

    A failing reading that is the paper's explicit statement sets the headline; otherwise the
    kindest reading does.  The detail lists every reading with its verdict (the explicit ones
    marked "printed"); ``factor`` is the headline reading's.
    """
    readings = tuple(readings)
    head = headline_status(readings)
    factor = next((r.factor for r in readings if r.status == head and r.factor), "")
    parts = [f"Reading '{r.label}'" + (" (printed)" if r.explicit else "") + f": {r.status}"
             + (f" (factor {r.factor})" if r.factor else "")
             + (f" -- {r.detail}" if r.detail else "") for r in readings]
    return Outcome(statement, method, head, _join(*parts, note), readings=readings, factor=factor)


def not_checkable(statement: str, reason: str, method: str = "not decidable here") -> Outcome:
    """Outcome for a claim that cannot be decided (e.g. a missing dependency)."""
    return Outcome(statement, method, NOT_CHECKABLE, reason)


@dataclass(frozen=True)
class Check:
    """A registered check: ``run()`` returns an :class:`Outcome`."""

    id: str
    source: str
    run: Callable[[], Outcome]
    scope: str = "paper"


class Registry:
    """An ordered collection of checks of one module.

    Parameters
    ----------
    scope : {"paper", "toolkit"}
        Whether the checks audit claims of the paper or the toolkit against the audit.
    """

    def __init__(self, scope: str = "paper"):
        self.scope = scope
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
        self.checks.append(Check(id, source, fn, self.scope))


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
        return Finding(check.id, check.source, out.statement, out.method, out.status, out.detail,
                       readings=out.readings, factor=out.factor, instances=out.instances, scope=check.scope)
    except (Exception, CheckTimeout) as exc:  # one failing check never stops the audit
        return Finding(check.id, check.source, statement="(the check raised before stating its claim)",
                       method="exception while checking", status=NOT_CHECKABLE,
                       detail=f"{type(exc).__name__}: {exc} (after {time.perf_counter() - start:.1f} s)",
                       scope=check.scope)
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
