"""The verdict vocabulary of the audit (re-exported from :mod:`upg_theory.verdicts`, where it is
defined once for the audit, the ``verify`` report and the README)."""

from upg_theory.verdicts import (HOLDS, HOLDS_LOOSELY, INCONSISTENT, LEGEND, MISPRINT, NOT_CHECKABLE,
                                 REFUTED, VERDICTS, kindest, legend_markdown, legend_text, tally,
                                 tally_text)

__all__ = ["HOLDS", "HOLDS_LOOSELY", "MISPRINT", "INCONSISTENT", "REFUTED", "NOT_CHECKABLE", "VERDICTS",
           "LEGEND", "kindest", "legend_text", "legend_markdown", "tally", "tally_text"]
