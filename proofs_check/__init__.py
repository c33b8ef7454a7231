"""Sympy audit of the derivations of "Unbiased Policy Gradient with Random Horizon".

Every displayed step of Lemma 7, Lemmas 1-2, Theorem 8 (Parts I-V), eqs. (30)-(31), Corollary 3,
Remarks 9-10, and the statements about Figs. 1, 2, 6, 7 is checked, and the float64 constants of
:mod:`upg_theory.bounds` are compared with the verified expressions.  The result is a list of
:class:`Finding` records::

    from proofs_check import run_all, to_markdown, summary
    findings = run_all()
    print(summary(findings))

Statuses: ``verified``, ``refuted``, ``verified_after_correction`` (fails as printed, holds after
the correction given in ``detail``) and ``not_checkable``.
"""

from .audit import run_all
from .findings import STATUSES, Finding
from .report import format_table, from_json, summary, to_json, to_markdown

__all__ = ["run_all", "Finding", "STATUSES", "to_json", "from_json", "to_markdown", "format_table", "summary"]
