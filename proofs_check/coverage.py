"""The coverage table: every numbered statement of the paper -> the findings that audit it.

Each row names one item of the paper -- a numbered lemma, proposition, theorem, corollary,
remark, assumption, algorithm or displayed equation (``"eq. (N)"``), plus the unnumbered
passages (figures, sections) that carry audited claims -- and either the findings that decide
it or a one-line reason why it is not a claim (a definition, a listing, a pointer to future work).
A finding is named by its id or by a prefix pattern ``"prefix.*"`` (every id starting with
``prefix.``); :func:`coverage_rows` expands the patterns against the ids of an audit run, and
:func:`unmatched_patterns` lists the names that match nothing.

:func:`coverage_markdown` renders the table for the README; :func:`proofs_check.report.to_json`
stores it under ``"coverage"`` in ``findings.json``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CoverageRow", "COVERAGE", "coverage_rows", "unmatched_patterns", "coverage_markdown", "items"]


@dataclass(frozen=True)
class CoverageRow:
    """One item of the paper and how the audit covers it.

    Attributes
    ----------
    item : str
        ``"Lemma 3"``, ``"eq. (15)"``, ``"Fig. 2"``, ...
    findings : tuple of str
        Finding ids or ``"prefix.*"`` patterns (empty when ``reason`` says why there is no claim).
    reason : str
        Why the item is not a claim (a definition, an algorithm listing, ...); empty when audited.
    """

    item: str
    findings: tuple = ()
    reason: str = ""

    def __post_init__(self):
        if bool(self.findings) == bool(self.reason):
            raise ValueError(f"coverage row {self.item!r} needs findings or a reason, not both or neither")


def _r(item, *findings, reason=""):
    return CoverageRow(item, tuple(findings), reason)


_DEF = "a definition"
#: The table, in the paper's order within each kind.
COVERAGE = (
    # ---- lemmas, propositions, theorems, corollaries, remarks ----------------------------
    _r("Lemma 1", "lemma1.*"),
    _r("Lemma 2", "lemma2.*"),
    _r("Lemma 3", "lemma3.smoothness", "bounds.smoothness_constant"),
    _r("Lemma 4", "lemma4.*"),
    _r("Lemma 5", "lemma5.*"),
    _r("Lemma 6", "lemma6.eq56"),
    _r("Lemma 7", "lemma7.*"),
    _r("Proposition 1", "prop1.*"),
    _r("Theorem 6", "theorem8.*", "f1f2.eq29.*", "theorem6.batch_variance"),
    _r("Theorem 8", "theorem8.*", "f1f2.*", "lemma6.eq56"),
    _r("Corollary 1", "corollary1.eq17"),
    _r("Corollary 2", "corollary2.*"),
    _r("Corollary 3", "corollary3.*"),
    _r("Remark 1", "sec2_2.truncation_bias", "lemma1.unbiased", "lemma1.qpgt_unbiased", "lemma1.pmf"),
    _r("Remark 2", reason="alternative estimators left for future work; no claim is made about them"),
    _r("Remark 7", "lemma1.qpgt_unbiased", "lemma2.qhat_unbiased", "corollary3.horizon_text.rpg"),
    _r("Remark 9", "remark9.*"),
    _r("Remark 10", "remark10.*", "fig6.*", "fig7.*"),
    _r("Assumption 3", reason="an assumption (L-smoothness of J); Lemma 3 establishes it, see lemma3.smoothness"),
    _r("Assumption 4", reason="an assumption (expected smoothness, eq. 14); Theorem 6 establishes it for alpha-UPG"),
    _r("Assumption 5", reason="an assumption on the policy (eq. 18); its consequences are Lemmas 3 and 5"),
    # ---- algorithms ---------------------------------------------------------------------
    _r("Algorithm 1", "lemma1.pmf", "lemma1.expected_horizon"),
    _r("Algorithm 2", "sec2_2.eq22_eq23", "lemma1.unbiased"),
    _r("Algorithm 3", "sec2_2.eq22_eq23"),
    _r("Algorithm 4", "lemma1.qpgt_unbiased", "corollary3.horizon_text.qpgt"),
    _r("Algorithm 5", "lemma2.pmf", "lemma2.expected_horizon"),
    _r("Algorithm 6", "lemma2.ugpomdp_unbiased"),
    _r("Algorithm 7", "lemma2.qhat_unbiased", "corollary3.horizon_text.rpg"),
    # ---- displayed equations ---------------------------------------------------------------
    _r("eq. (1)", reason=f"{_DEF} (the value function V, with Q and d_rho in the same paragraph)"),
    _r("eq. (2)", "lemma4.eq2", "lemma4.proof.future_actions"),
    _r("eq. (3)", "lemma4.eq3"),
    _r("eq. (4)", "lemma4.eq4"),
    _r("eq. (5)", "lemma4.eq5", "lemma4.proof.visitation"),
    _r("eq. (6)", "sec2_2.truncation_bias"),
    _r("eq. (7)", "sec2_2.truncation_bias", "sec2_2.pgt_equals_gpomdp"),
    _r("eq. (8)", "sec2_2.pgt_equals_gpomdp", "sec2_2.truncation_bias"),
    _r("eq. (9)", "lemma1.qpgt_unbiased"),
    _r("eq. (10)", reason=f"{_DEF} (the PG iteration; its use in the proof of Proposition 1 is prop1.proof.descent)"),
    _r("eq. (11)", "lemma1.unbiased", "lemma1.exchange", "lemma1.tail_weight"),
    _r("eq. (12)", "lemma2.ugpomdp_unbiased", "sec3_2.alpha_to_1_recovers_gpomdp"),
    _r("eq. (13)", "lemma2.qhat_unbiased", "lemma1.qpgt_unbiased"),
    _r("eq. (14)", reason=f"{_DEF} (Assumption 4; instantiated with A = 0, B = 1 - 1/m, C = nu/m in corollary2.eq20)"),
    _r("eq. (15)", "prop1.eq15"),
    _r("eq. (16)", "prop1.eq16"),
    _r("eq. (17)", "corollary1.eq17"),
    _r("eq. (18)", reason=f"{_DEF} (Assumption 5; its consequences are lemma5.* and theorem8.part1.assumption5)"),
    _r("eq. (19)", "theorem8.eq32", "theorem8.part1.final", "theorem8.part2.eq38", "theorem8.part3.final_value",
       "theorem8.part4.eq44", "theorem8.part5.nu"),
    _r("eq. (20)", "corollary2.eq20", "corollary3.eq20_relaxation"),
    _r("eq. (21)", "lemma4.eq2"),
    _r("eq. (22)", "sec2_2.eq22_eq23"),
    _r("eq. (23)", "sec2_2.eq22_eq23"),
    _r("eq. (24)", "lemma2.qhat_unbiased", "lemma1.qpgt_unbiased"),
    _r("eq. (25)", "prop1.eq25", "prop1.proof.descent"),
    _r("eq. (26)", "prop1.eq26"),
    _r("eq. (27)", "prop1.eq27_eq28"),
    _r("eq. (28)", "prop1.eq27_eq28"),
    _r("eq. (29)", "f1f2.eq29.*", "theorem8.part5.nu", "theorem8.part1.final", "theorem8.part2.eq38",
       "theorem8.part3.final_value", "theorem8.part4.eq44", "bounds.nu.*"),
    _r("eq. (30)", "f1f2.f1.*", "theorem8.part3.f1_form", "bounds.f1"),
    _r("eq. (31)", "f1f2.f2.*", "theorem8.part4.eq43.line9", "bounds.f2"),
    _r("eq. (32)", "theorem8.eq32"),
    _r("eq. (33)", "theorem8.part1.*"),
    _r("eq. (34)", reason=f"{_DEF} (Q-hat of Algorithm 4; its moments are decided in theorem8.part2.*)"),
    _r("eq. (35)", "theorem8.part2.eq35"),
    _r("eq. (36)", reason="(34) re-indexed from s_0 = s_(H1-1) by the Markov property; no new claim"),
    _r("eq. (37)", "theorem8.part2.r_max", "theorem8.part2.final"),
    _r("eq. (38)", "theorem8.part2.eq38"),
    _r("eq. (39)", "theorem8.part3.*"),
    _r("eq. (40)", reason=f"{_DEF} (Q-hat of Algorithm 7; its mean is lemma2.qhat_unbiased)"),
    _r("eq. (41)", "theorem8.part2.eq35"),
    _r("eq. (42)", reason="(40) re-indexed from s_0 = s_(H1-1) by the Markov property; no new claim"),
    _r("eq. (43)", "theorem8.part4.eq43.*", "theorem8.part4.final_value"),
    _r("eq. (44)", "theorem8.part4.eq44"),
    _r("eq. (45)", "corollary3.eq20_relaxation"),
    _r("eq. (46)", "corollary3.eq46"),
    _r("eq. (47)", "corollary3.eq47"),
    _r("eq. (48)", "corollary3.eq49"),
    _r("eq. (49)", "corollary3.eq49", "corollary3.batch_condition", "corollary3.stepsize_choice"),
    _r("eq. (50)", "corollary3.eq50", "corollary3.horizon_text.*", "corollary3.horizon_order.*"),
    _r("eq. (51)", "corollary3.eq51", "corollary3.eq51.*"),
    _r("eq. (52)", "corollary3.eq52", "corollary3.eq52.*"),
    _r("eq. (53)", "corollary3.eq53"),
    _r("eq. (54)", "lemma5.eq54"),
    _r("eq. (55)", "lemma5.eq55"),
    _r("eq. (56)", "lemma6.eq56"),
    _r("eq. (57)", "lemma7.eq57", "lemma7.proof.s1.*"),
    _r("eq. (58)", "lemma7.eq58", "lemma7.eq58.*"),
    _r("eq. (59)", "lemma7.eq59", "lemma7.eq59.*", "lemma7.proof.s2.*"),
    _r("eq. (60)", "lemma7.eq60", "lemma7.eq60.*", "lemma7.proof.s3.*"),
    # ---- unnumbered passages with audited claims -------------------------------------------
    _r("Section 3.2 (after Lemma 2)", "lemma2.expected_horizon_monotone", "sec3_2.alpha_to_1_recovers_gpomdp"),
    _r("Section 4.2 (after Theorem 6)", "sec4_2.*", "theorem6.batch_variance", "remark9.limit"),
    _r("Fig. 1", "fig1.*", "sec4_2.alpha_no_impact_as_gamma_to_1", "sec4_2.ugpomdp_matches_gpomdp"),
    _r("Section 4.2 (after Corollary 3)", "corollary3.ugpomdp_best_near_1", "corollary3.qpgt_below_rpg",
       "remark9.order_improvement_over_61"),
    _r("Fig. 2", "fig2.*"),
    _r("Section 5 (Figs. 3-4)", "sec5.*"),
    _r("Figs. 6-7", "fig6.*", "fig7.*", "remark10.qpgt_larger_variance_than_rpg", "remark10.qpgt_below_rpg_any_gamma"),
)


def items() -> tuple:
    """The item names of :data:`COVERAGE`, in order."""
    return tuple(row.item for row in COVERAGE)


def _expand(name: str, ids) -> list:
    if name.endswith(".*"):
        prefix = name[:-1]
        return [i for i in ids if i.startswith(prefix)]
    return [name] if name in ids else []


def unmatched_patterns(ids) -> list:
    """``[(item, name)]`` for every finding name of the table that matches no id of ``ids``."""
    ids = list(ids)
    return [(row.item, name) for row in COVERAGE for name in row.findings if not _expand(name, ids)]


def coverage_rows(ids) -> list:
    """The table with its patterns expanded against ``ids`` (the ids of an audit run).

    Parameters
    ----------
    ids : iterable of str
        Finding ids, in report order.

    Returns
    -------
    list of dict
        ``{"item", "findings", "reason"}`` per row; ``findings`` lists ids (each once, report order).
    """
    ids = list(ids)
    out = []
    for row in COVERAGE:
        found: list = []
        for name in row.findings:
            found += [i for i in _expand(name, ids) if i not in found]
        out.append({"item": row.item, "findings": found, "reason": row.reason})
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def coverage_markdown(ids) -> str:
    """The coverage table as Markdown (for the README): item, audited by, or why it is not a claim.

    Parameters
    ----------
    ids : iterable of str
        Finding ids of an audit run (patterns are expanded against them).
    """
    lines = ["| item of the paper | findings | not a claim because |", "| --- | --- | --- |"]
    for row in coverage_rows(ids):
        found = ", ".join(f"`{i}`" for i in row["findings"])
        lines.append(f"| {_cell(row['item'])} | {found} | {_cell(row['reason'])} |")
    return "\n".join(lines) + "\n"
