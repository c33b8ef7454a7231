"""The graded verdict vocabulary of every finding about the paper, with its legend.

One scale serves the symbolic audit (:mod:`proofs_check`, ``Finding.status``), the claim rows of
``upg-theory verify`` (REPORT.md) and the README findings table.  Each word says *what kind* of
statement the paper made and how it fares:

=================  ==========================================================================
``holds``          true as printed ("on N instances" when decided on instances, not proved)
``holds_loosely``  a printed "=" that is really a valid "<=", or a constant relaxed by a
                   stated factor (the factor / slack is reported)
``misprint``       a displayed step fails as printed; the result stands after the correction
``inconsistent``   two statements of the paper disagree (text vs. equation, lemma vs. algorithm)
``refuted``        false in its natural reading, with the counterexample
``not_checkable``  needs something the paper does not give (what is missing is said)
=================  ==========================================================================

A claim with two natural readings carries a verdict for each; its headline is the kinder one
(:func:`kindest`).  ``toolkit_error`` is not a verdict on the paper: it marks a row of
``verify`` where the toolkit's own exact and Monte Carlo answers disagree (``verify`` exits 1).

This module is pure Python (no numpy, no sympy) so that the library, the audit and the report
all import it.
"""

from __future__ import annotations

__all__ = ["HOLDS", "HOLDS_LOOSELY", "MISPRINT", "INCONSISTENT", "REFUTED", "NOT_CHECKABLE",
           "TOOLKIT_ERROR", "VERDICTS", "LEGACY", "LEGEND", "TOOLKIT_LEGEND", "kindest", "legend_text",
           "legend_markdown", "tally", "tally_text", "first_in_order"]

HOLDS = "holds"
HOLDS_LOOSELY = "holds_loosely"
MISPRINT = "misprint"
INCONSISTENT = "inconsistent"
REFUTED = "refuted"
NOT_CHECKABLE = "not_checkable"
#: Not a verdict on the paper: the toolkit's exact and Monte Carlo answers disagree.
TOOLKIT_ERROR = "toolkit_error"

#: The verdicts on the paper's claims, kindest first (the order of every tally).
VERDICTS = (HOLDS, HOLDS_LOOSELY, MISPRINT, INCONSISTENT, REFUTED, NOT_CHECKABLE)

#: Words of earlier findings files and their meaning in this vocabulary.
LEGACY = {"verified": HOLDS, "verified_after_correction": MISPRINT, "confirmed": HOLDS, "partly": HOLDS_LOOSELY,
          "n/a": NOT_CHECKABLE, "corrected": MISPRINT}

#: One line per verdict: what it means.
LEGEND = {
    HOLDS: "true as printed (\"on N instances\" when decided on instances rather than proved)",
    HOLDS_LOOSELY: "a printed \"=\" that is really a valid \"<=\", or a constant relaxed by a stated "
                   "factor (the factor is given)",
    MISPRINT: "a displayed step fails as printed; the result stands after the stated correction",
    INCONSISTENT: "two statements of the paper disagree (text vs. equation, lemma vs. algorithm)",
    REFUTED: "false in its natural reading; the counterexample is given",
    NOT_CHECKABLE: "needs something the paper does not give (what is missing is said)",
}
#: The extra line of the ``verify`` legend.
TOOLKIT_LEGEND = {TOOLKIT_ERROR: "not about the paper: the toolkit's own exact and Monte Carlo answers "
                                 "disagree beyond the stated error rate (verify exits 1); the section "
                                 "tables of REPORT.md call such a check mc_disagrees (Monte Carlo disagrees)"}


def first_in_order(verdicts, order, empty: str) -> str:
    """The verdict of ``verdicts`` that comes first in ``order`` (a severity or kindness scale).

    ``empty`` is returned for an empty input; a word outside ``order`` raises ``ValueError``.
    """
    vs = list(verdicts)
    bad = [v for v in vs if v not in order]
    if bad:
        raise ValueError(f"verdicts must be among {', '.join(order)}; got {bad[0]!r}")
    return min(vs, key=order.index) if vs else empty


def kindest(statuses) -> str:
    """The kindest verdict among ``statuses`` (the headline of a finding with several readings).

    ``not_checkable`` readings are passed over while any reading was decided.

    Raises
    ------
    ValueError
        If ``statuses`` is empty or holds a word outside :data:`VERDICTS`.
    """
    vs = list(statuses)
    if not vs:
        raise ValueError("kindest() needs at least one verdict")
    bad = [v for v in vs if v not in VERDICTS]
    if bad:
        raise ValueError(f"unknown verdict {bad[0]!r}; expected one of {', '.join(VERDICTS)}")
    return min(vs, key=VERDICTS.index)


def _entries(toolkit: bool):
    items = list(LEGEND.items())
    return items + list(TOOLKIT_LEGEND.items()) if toolkit else items


def legend_text(toolkit: bool = False) -> str:
    """The legend as plain text, one ``word  meaning`` line per verdict."""
    entries = _entries(toolkit)
    w = max(len(k) for k, _ in entries)
    return "\n".join(["Verdicts:"] + [f"  {k:<{w}}  {v}" for k, v in entries])


def legend_markdown(toolkit: bool = False) -> str:
    """The legend as a Markdown bullet list (printed once, above a findings table)."""
    return "\n".join(["**Verdicts.**"] + [f"- **{k}** — {v}" for k, v in _entries(toolkit)])


def tally(statuses) -> dict:
    """Counts by verdict, every word of :data:`VERDICTS` present, in that order.

    Raises
    ------
    ValueError
        If a word is outside :data:`VERDICTS`.
    """
    counts = {v: 0 for v in VERDICTS}
    for s in statuses:
        if s not in counts:
            raise ValueError(f"unknown verdict {s!r}; expected one of {', '.join(VERDICTS)}")
        counts[s] += 1
    return counts


def tally_text(statuses) -> str:
    """``"N claims: a holds, b holds_loosely, ..."``."""
    counts = tally(statuses)
    return f"{sum(counts.values())} claims: " + ", ".join(f"{n} {k}" for k, n in counts.items())
