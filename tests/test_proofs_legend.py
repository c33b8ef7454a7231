"""One verdict vocabulary with one legend: the audit, REPORT.md, the README findings table.

* the legend names every verdict once, and ``kindest`` picks a finding's headline unless a reading
  that the paper prints fails (tests/test_proofs_headlines.py);
* the measurement verdicts of the checks map into the vocabulary (``mc_disagrees`` of a check is a
  toolkit error, not a statement of the paper; results of earlier versions that called it
  ``inconsistent`` still load, with today's word);
* REPORT.md and the README table print the legend once and only words of the vocabulary;
* findings files written before the vocabulary (``verified`` ...) still load, with today's words.
"""

from __future__ import annotations

import json

import pytest

from proofs_check import Finding, Reading, from_json
from upg_theory.checks.result import VERDICTS as MEASUREMENTS
from upg_theory.checks.result import claim_verdict
from upg_theory.verdicts import (LEGEND, TOOLKIT_ERROR, VERDICTS, kindest, legend_markdown, legend_text,
                                 tally)
from upg_theory.verify.readme import findings_table
from upg_theory.verify.report import render_markdown, summarise


def test_legend_has_one_line_per_verdict_in_report_order():
    assert list(LEGEND) == list(VERDICTS)
    text = legend_text()
    assert [line.split()[0] for line in text.splitlines()[1:]] == list(VERDICTS)
    assert legend_markdown().count("- **") == len(VERDICTS)
    assert TOOLKIT_ERROR in legend_markdown(toolkit=True) and TOOLKIT_ERROR not in legend_markdown()


def test_headline_is_the_kindest_decided_reading_when_no_printed_reading_fails():
    assert kindest(["refuted", "holds_loosely", "inconsistent"]) == "holds_loosely"
    assert kindest(["not_checkable", "refuted"]) == "refuted"
    assert kindest(["not_checkable"]) == "not_checkable"
    with pytest.raises(ValueError, match="verdict"):
        kindest(["verified"])
    with pytest.raises(ValueError, match="headline"):
        Finding("a.b", "s", "st", "m", "refuted", readings=(Reading("r1", "holds"), Reading("r2", "refuted")))


def test_tally_counts_every_verdict_in_order():
    assert tally(["holds", "refuted", "holds"]) == {"holds": 2, "holds_loosely": 0, "misprint": 0,
                                                     "inconsistent": 0, "refuted": 1, "not_checkable": 0}


def test_measurement_verdicts_map_into_the_vocabulary():
    mapped = {v: claim_verdict(v) for v in MEASUREMENTS}
    assert set(mapped.values()) <= set(VERDICTS) | {TOOLKIT_ERROR}
    assert mapped["violated"] == mapped["counterexample"] == "refuted"
    assert mapped["holds"] == mapped["no_counterexample"] == "holds"
    assert mapped["inconclusive"] == mapped["not_applicable"] == "not_checkable"
    assert mapped["mc_disagrees"] == TOOLKIT_ERROR   # exact vs MC disagree: the toolkit's fault
    assert "inconsistent" not in MEASUREMENTS           # the paper's word only
    assert claim_verdict("inconsistent") == TOOLKIT_ERROR   # a results.json of an earlier version
    with pytest.raises(ValueError, match="verdict"):
        claim_verdict("partly")


def _doc(summary_rows, findings):
    return {"summary": summary_rows,
            "meta": {"seed": 0, "quick": True, "versions": {"upg-theory": "0.1.0", "numpy": "x", "python": "y"},
                     "mdps": {}},
            "cases": {"proofs": {"findings": findings}}}


_FINDINGS = [
    {"id": "a.ok", "source": "eq. (1)", "statement": "s", "method": "m", "status": "holds", "detail": ""},
    {"id": "a.loose", "source": "eq. (2)", "statement": "s", "method": "m", "status": "holds_loosely",
     "detail": "larger by 2/(1+gamma)", "factor": "2/(1+gamma)"},
    {"id": "a.typo", "source": "eq. (3)", "statement": "s", "method": "m", "status": "verified_after_correction",
     "detail": "Correction: ..."},
    {"id": "bounds.x", "source": "toolkit", "statement": "s", "method": "m", "status": "holds", "detail": "",
     "scope": "toolkit"},
]


def test_report_counts_the_audit_in_a_tally_row_and_prints_the_legend_once(tmp_path):
    rows = summarise({"proofs": {"findings": _FINDINGS}})
    assert {r["verdict"] for r in rows if r["id"] != "proofs.audit"} <= set(VERDICTS)
    audit = next(r for r in rows if r["id"] == "proofs.audit")
    assert audit["verdict"] == "tally"                          # a count of the claims, not a verdict on them
    assert audit["numbers"].startswith("3 claims: 1 holds, 1 holds_loosely, 1 misprint")
    assert "worst" not in audit["claim"]                        # the toolkit row is not a claim
    assert {r["id"] for r in rows} == {"proofs.audit", "proofs.a.loose", "proofs.a.typo"}
    md = render_markdown(_doc(rows, _FINDINGS), tmp_path)
    assert md.count("## How to read the verdicts") == 1
    for meaning in LEGEND.values():   # each verdict explained exactly once, in the vocabulary's words
        assert md.count(meaning) == 1, meaning
    assert "verified" not in md and "confirmed" not in md


def test_readme_table_prints_the_legend_once_and_maps_earlier_words():
    rows = [{"claim": "c", "source": "s", "verdict": "confirmed", "numbers": "1"},
            {"claim": "d", "source": "s", "verdict": "refuted", "numbers": "2"}]
    table = findings_table(_doc(rows, []))
    assert table.count("**Verdicts.**") == 1
    verdicts = [line.split(" | ")[2].strip("* ") for line in table.splitlines()
                if line.startswith("| c |") or line.startswith("| d |")]
    assert verdicts == ["holds", "refuted"]


def test_findings_files_of_earlier_versions_load_with_todays_words():
    old = [{"id": "x.y", "source": "s", "statement": "st", "method": "m", "status": "verified_after_correction",
            "detail": "Correction: c"},
           {"id": "x.z", "source": "s", "statement": "st", "method": "m", "status": "verified", "detail": ""}]
    assert [f.status for f in from_json(json.dumps(old))] == ["misprint", "holds"]


def test_a_claim_with_a_failing_reading_gets_its_own_summary_row_naming_each_reading():
    two = {"id": "a.two", "source": "eq. (52)", "statement": "s", "method": "m", "status": "holds", "detail": "d",
           "readings": [{"label": "Lemma horizon", "status": "holds", "detail": "", "factor": ""},
                        {"label": "text horizon", "status": "inconsistent", "detail": "32 vs 16", "factor": ""}]}
    rows = summarise({"proofs": {"findings": _FINDINGS[:1] + [two]}})
    [row] = [r for r in rows if r["id"] == "proofs.a.two"]
    assert row["verdict"] == "holds"
    assert row["numbers"] == "Lemma horizon: holds | text horizon: inconsistent"
