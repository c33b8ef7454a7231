"""Sympy audit of the derivations of "Unbiased Policy Gradient with Random Horizon".

Every displayed step of Lemma 7, Lemmas 1-2, Theorem 8 (Parts I-V), eqs. (30)-(31), Corollary 3,
Remarks 9-10, and the statements about Figs. 1, 2, 6, 7 is checked; Lemma 4 (eqs. 2-5) and Lemmas 3
and 5 are decided exactly on rational finite MDPs (:mod:`~proofs_check.rational_mdp`), eqs. (6)-(8)
and (22)-(23) pathwise and in expectation, Proposition 1 with its proof, Corollaries 1-2 and the
batch-variance display after Theorem 6 symbolically; and the float64 constants of
:mod:`upg_theory.bounds` are compared with the verified expressions.  :mod:`proofs_check.coverage`
maps every numbered item of the paper to its findings.  The result is a list of
:class:`Finding` records::

    from proofs_check import run_all, to_markdown, summary
    findings = run_all()
    print(summary(findings))

Statuses (:mod:`proofs_check.verdicts`, legend in ``LEGEND``): ``holds``, ``holds_loosely``,
``misprint``, ``inconsistent``, ``refuted``, ``not_checkable``.  A claim with two natural readings
carries each (:class:`Reading`); a reading that is the paper's own printed statement
(``explicit``) and fails sets the status (the headline), otherwise the kindest reading does
(:func:`~proofs_check.findings.headline_status`); every reading stays in the record and in
:func:`readings_summary`.  The ``bounds.*`` checks compare the
toolkit with the audit (``scope == "toolkit"``) and are reported apart from the paper's tally.
:func:`proofs_check.mutants.run_mutants` shows that every check of a paper claim can fail.
"""

from .audit import run_all
from .findings import STATUSES, Finding, Reading, headline_status
from .report import format_table, from_json, readings_summary, summary, to_json, to_markdown, toolkit_summary
from .verdicts import LEGEND, VERDICTS, legend_markdown, legend_text

__all__ = ["run_all", "Finding", "Reading", "STATUSES", "VERDICTS", "LEGEND", "legend_text", "legend_markdown",
           "to_json", "from_json", "to_markdown", "format_table", "summary", "readings_summary", "toolkit_summary",
           "headline_status"]
