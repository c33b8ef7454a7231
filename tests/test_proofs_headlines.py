"""The headline rule of a finding with several readings, and the tally by headline and by reading.

Rule (:func:`proofs_check.findings.headline_status`): a reading that is the paper's own printed
sentence or display (``Reading.explicit``) and fails -- any decided verdict other than ``holds`` --
sets the headline; otherwise the kindest reading does.  Kinder readings stay in the finding.
"""

from __future__ import annotations

import json

import pytest

from proofs_check import Finding, Reading, headline_status, readings_summary, run_all, summary, to_json
from proofs_check.registry import outcome_readings, reading
from proofs_check.primitives import Verdict
from proofs_check.report import tally_line

HOLDS, LOOSELY, INCONSISTENT, REFUTED, NC = "holds", "holds_loosely", "inconsistent", "refuted", "not_checkable"


def test_a_failing_printed_reading_heads_the_finding_over_a_kinder_reading():
    rs = (Reading("kind", HOLDS), Reading("printed", INCONSISTENT, explicit=True))
    assert headline_status(rs) == INCONSISTENT


def test_without_a_failing_printed_reading_the_kindest_reading_heads():
    assert headline_status((Reading("printed", HOLDS, explicit=True), Reading("strict", REFUTED))) == HOLDS
    assert headline_status((Reading("a", REFUTED), Reading("b", LOOSELY))) == LOOSELY
    # an undecided printed reading does not head the finding while another reading is decided
    assert headline_status((Reading("printed", NC, explicit=True), Reading("b", REFUTED))) == REFUTED


def test_the_least_kind_of_several_failing_printed_readings_heads():
    rs = (Reading("a", LOOSELY, explicit=True), Reading("b", REFUTED, explicit=True), Reading("c", HOLDS))
    assert headline_status(rs) == REFUTED


def test_a_finding_headed_by_the_kindest_reading_against_a_failing_printed_one_is_rejected():
    rs = (Reading("kind", HOLDS), Reading("printed", INCONSISTENT, explicit=True))
    with pytest.raises(ValueError, match="headline"):
        Finding("x.y", "src", "st", "m", HOLDS, readings=rs)
    assert Finding("x.y", "src", "st", "m", INCONSISTENT, readings=rs).status == INCONSISTENT


def test_outcome_readings_marks_printed_readings_and_heads_by_them():
    out = outcome_readings("st", "m", (reading("kinder", Verdict(True, "p")),
                                       reading("as printed", Verdict(False, "p"), fail_status=INCONSISTENT,
                                               explicit=True)))
    assert out.status == INCONSISTENT
    assert "Reading 'as printed' (printed): inconsistent" in out.detail
    assert "Reading 'kinder': holds" in out.detail


def test_explicit_survives_json_and_older_records_without_it_load_as_not_explicit():
    f = Finding("x.y", "src", "st", "m", INCONSISTENT,
                readings=(Reading("kind", HOLDS), Reading("printed", INCONSISTENT, explicit=True)))
    back = Finding.from_dict(json.loads(json.dumps(f.to_dict())))
    assert back == f and [r.explicit for r in back.readings] == [False, True]
    old = {"id": "x.y", "source": "s", "statement": "st", "method": "m", "status": HOLDS,
           "readings": [{"label": "a", "status": HOLDS}, {"label": "b", "status": REFUTED}]}
    assert [r.explicit for r in Finding.from_dict(old).readings] == [False, False]
    with pytest.raises(ValueError, match="explicit"):
        Reading("a", HOLDS, explicit="yes")


def _demo_findings():
    return [Finding("a.one", "s", "st", "m", HOLDS),
            Finding("a.two", "s", "st", "m", INCONSISTENT,
                    readings=(Reading("k", HOLDS), Reading("p", INCONSISTENT, explicit=True), Reading("q", REFUTED))),
            Finding("a.three", "s", "st", "m", LOOSELY, readings=(Reading("k", LOOSELY), Reading("q", REFUTED)))]


def test_tally_counts_claims_by_headline_and_lists_readings_by_verdict():
    fs = _demo_findings()
    assert summary(fs) == {HOLDS: 1, LOOSELY: 1, "misprint": 0, INCONSISTENT: 1, REFUTED: 0, NC: 0}
    assert readings_summary(fs) == {HOLDS: 1, LOOSELY: 1, "misprint": 0, INCONSISTENT: 1, REFUTED: 2, NC: 0}
    line = tally_line(fs)
    assert line.startswith("3 claims of the paper by headline: 1 holds, 1 holds_loosely, 0 misprint, "
                           "1 inconsistent, 0 refuted, 0 not_checkable")
    assert line.endswith("; 5 readings of the 2 claims read several ways: 1 holds, 1 holds_loosely, "
                         "1 inconsistent, 2 refuted")
    doc = json.loads(to_json(fs))
    assert doc["summary"] == summary(fs) and doc["readings_summary"] == readings_summary(fs)


@pytest.fixture(scope="module")
def regraded():
    prefixes = ("corollary3", "sec4_2.best_alpha", "remark9.limit", "remark10", "fig2", "fig7")
    return {f.id: f for prefix in prefixes for f in run_all(prefix=prefix)}


def test_regraded_audit_heads_inconsistent_where_the_paper_contradicts_itself(regraded):
    # the proof prints E[H] = 2/(1-gamma) (Q-PGT) and 2/(1-sqrt(gamma)) (RPG), the constants use one horizon;
    # it prints E[H1] = 1/(1-sqrt(gamma)) where Algorithm 7 draws H1 - 1 ~ Geom(1 - gamma)
    for fid in ("corollary3.eq52", "corollary3.eq53", "corollary3.horizon_text.rpg"):
        f = regraded[fid]
        assert f.status == INCONSISTENT, fid
        printed = [r for r in f.readings if r.explicit and r.status == INCONSISTENT]
        assert printed and any(r.status in (HOLDS, LOOSELY) for r in f.readings), fid   # kinder reading kept


def test_best_alpha_sentence_is_headed_by_its_plain_reading_not_by_a_complement(regraded):
    f = regraded["sec4_2.best_alpha_for_nu_depends_on_gamma"]
    assert f.status == REFUTED
    plain = [r for r in f.readings if r.explicit]
    assert [r.status for r in plain] == [HOLDS, REFUTED]          # "no explicit best alpha"; "it depends on gamma"
    assert "argmin nu1 = 0.99" in plain[1].detail                  # the grid minimiser sits at the edge alpha -> 1


def test_every_printed_reading_quotes_the_paper(regraded):
    assert sum(r.explicit for f in regraded.values() for r in f.readings) >= 10
    for f in regraded.values():
        for r in f.readings:
            if r.explicit:
                assert "'" in r.label or '"' in r.label or "printed" in r.label, (f.id, r.label)


def test_verify_summary_heads_a_claim_by_its_failing_printed_reading_and_tallies_the_readings():
    from upg_theory.verify.report import summarise
    f = Finding("a.two", "eq. (52)", "s", "m", INCONSISTENT,
                readings=(Reading("Lemma horizon", HOLDS), Reading("text horizon", INCONSISTENT, explicit=True)))
    rows = {r["id"]: r for r in summarise({"proofs": {"findings": [f.to_dict()]}})}
    assert rows["proofs.a.two"]["verdict"] == INCONSISTENT
    assert rows["proofs.a.two"]["numbers"] == "Lemma horizon: holds | text horizon (printed): inconsistent"
    audit = rows["proofs.audit"]
    assert audit["verdict"] == "tally"
    assert audit["numbers"] == ("1 claims: 0 holds, 0 holds_loosely, 0 misprint, 1 inconsistent, "
                                "0 refuted, 0 not_checkable (by headline); 2 readings of the 1 claims read several ways: "
                                "1 holds, 1 inconsistent")


def test_report_legend_gives_inconsistent_one_meaning_and_monte_carlo_its_own_word_and_explains_tally():
    from upg_theory.verify.report import VERDICT_LEGEND
    (summary_title, summary_words), (_, section_words) = VERDICT_LEGEND
    summary_words, section_words = dict(summary_words), dict(section_words)
    assert "two statements of the paper disagree" in summary_words[INCONSISTENT]
    assert INCONSISTENT not in section_words      # the sections' Monte Carlo word is another one
    assert section_words["mc_disagrees"].startswith("Monte Carlo disagrees")
    assert "toolkit" in section_words["mc_disagrees"]
    assert summary_words["tally"].startswith("not a verdict")
    assert "no significant difference" in summary_words
