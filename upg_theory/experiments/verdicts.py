"""The verdict words of the training experiments, imported from one place.

Every finding of :mod:`upg_theory.experiments` uses these names only, so a change of the
project's verdict vocabulary (:mod:`upg_theory.checks.result`) is a change of this file alone.

* :data:`HOLDS` -- the claimed difference is significant in the claimed direction (or, for an
  equivalence / non-inferiority claim, the confidence interval lies inside the margin);
* :data:`REFUTED` -- significant in the opposite direction (or outside the margin);
* :data:`NOT_SIGNIFICANT` -- neither at the stated family-wise level: *no significant
  difference*, which is not a refutation;
* :data:`NOT_CHECKABLE` -- the instance cannot test the claim (e.g. ``J* = J(theta_0)``).
"""

from __future__ import annotations

from .. import verdicts as _claims
from ..checks.result import HOLDS, INCONCLUSIVE, NOT_APPLICABLE, VIOLATED

__all__ = ["HOLDS", "REFUTED", "NOT_SIGNIFICANT", "NOT_CHECKABLE", "EXPERIMENT_VERDICTS",
           "DISPLAY", "SUMMARY_WORDS", "display", "combine"]

REFUTED = VIOLATED
NOT_SIGNIFICANT = INCONCLUSIVE
NOT_CHECKABLE = NOT_APPLICABLE

EXPERIMENT_VERDICTS = (HOLDS, REFUTED, NOT_SIGNIFICANT, NOT_CHECKABLE)

#: How each verdict reads in the report and on the terminal.
DISPLAY = {HOLDS: "holds", REFUTED: "refuted", NOT_SIGNIFICANT: "no significant difference",
           NOT_CHECKABLE: "not checkable"}


#: The words of the ``verify`` summary (the graded claim vocabulary of :mod:`upg_theory.verdicts`)
#: for these verdicts; "no significant difference" has a line of its own in the report's legend.
SUMMARY_WORDS = {HOLDS: _claims.HOLDS, REFUTED: _claims.REFUTED,
                 NOT_SIGNIFICANT: "no significant difference", NOT_CHECKABLE: _claims.NOT_CHECKABLE}


def display(verdict: str) -> str:
    """The reader-facing words of a verdict."""
    return DISPLAY.get(verdict, verdict)

# worst first: one refutation decides; "no significant difference" beats "holds"
_SEVERITY = (REFUTED, NOT_SIGNIFICANT, HOLDS, NOT_CHECKABLE)


def combine(verdicts) -> str:
    """The worst of several verdicts (refuted > not significant > holds > not checkable).

    An empty input, or one made only of :data:`NOT_CHECKABLE`, gives :data:`NOT_CHECKABLE`.
    """
    return _claims.first_in_order(verdicts, _SEVERITY, NOT_CHECKABLE)
