"""Tests of the sympy audit of the paper's derivations (:mod:`proofs_check`).

* every check reports the status established independently (by hand derivation, see the comments
  on each refuted / corrected finding);
* negative controls: a deliberately altered identity, a wrong inequality and a wrong constant, fed
  through the same primitives, are refuted (the checker can say no);
* the record and its renderers (ids, statuses, JSON round trip, Markdown rows);
* robustness: a raising check, a missing or a wrong ``upg_theory.bounds``.

The full audit runs once per module (fixture) and prints its run time.
"""

from __future__ import annotations

import json
import re
import sys
import time
import types

import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

from proofs_check import (STATUSES, Finding, format_table, from_json, run_all, summary, to_json,
                          to_markdown)
from proofs_check.audit import all_checks
from proofs_check.corollary3 import _GAMMA_P, EQ51, _eq50
from proofs_check.notation import GAMMA, XP, gamma, k, p, t, x
from proofs_check.primitives import (Domain, prove_equal, prove_inequality, prove_limit, prove_order,
                                     prove_series)
from proofs_check.registry import Check, outcome, outcome_with_correction, run_check

# ------------------------------------------------------------------------------------------
# Expected statuses, established independently of the code
# ------------------------------------------------------------------------------------------
# Steps that fail as printed but hold after a local correction, with the final result intact.
MISPRINT = {
    # (56) prints ||log pi||^2 on the right; the identity needs ||grad log pi||^2 (cross terms vanish
    # because E_a[grad log pi] = 0). By hand on a 1-step example: E(log pi)^2 != E||grad log pi||^2.
    "lemma6.eq56": "misprint",
    # (39), 4th line: gamma^(alpha t) r_t gamma^(alpha t/2) v_t = gamma^(3 alpha t/2) r_t v_t, not
    # gamma^(alpha t) r_t v_t; the split must be gamma^(alpha t/2) r_t * gamma^(alpha t/2) v_t.
    "theorem8.part3.eq39.line4": "misprint",
    # (39), 7th line: the inner sum over t' (from Lemma 6) is dropped; without it the line is smaller
    # than the line before, e.g. k = 1: x e_0 + (e_0 + e_1) x vs e_0 + x e_1.
    "theorem8.part3.eq39.line7": "misprint",
    # (39), last line: by (57), sum_t x^t (t+1) = A_k/(1-x) with A_k the printed bracket, so the
    # product is (1-x^(k+1)) A_k/(1-x)^2; the printed line lacks 1/(1-x)^2 (it is smaller than the
    # line before by (1-x)^2 < 1). The next display carries exactly that factor.
    "theorem8.part3.eq39.line9": "misprint",
    # (*), 2nd line: (p^k - gamma^(k+alpha))(1 - x^(k+1))/(1-x) contributes -gamma^(k+alpha)/(1-x)
    # twice (p^k x^(k+1) = gamma^(k+alpha)); printed coefficient -1, correct -2 (3rd line uses -2).
    "theorem8.part3.star.line2": "misprint",
    # Corollary 3: eps^2 m/(2 L nu) <= m/(L(m-1)) <=> m <= 1 + 2 nu/eps^2, so m <= 2 nu/eps^2 is
    # sufficient, not implied (m = 2 nu/eps^2 + 1/2 satisfies the premise).
    "corollary3.batch_condition": "misprint",
    # Corollary 1: with eta = eps/(2LC) the term LC eta/(2 - LB eta) of (15) is >= eps/4 (A = B = 0: RHS of (15)
    # = 1/(eta K) + eps/4 > eps^2 for eps < 1/4); eta = eps^2/(2LC) makes it <= eps^2/2 (tests/test_proofs_coverage.py).
    "corollary1.eq17": "misprint",
    # The display after Theorem 6 writes Var[||G_hat||^2] for E||G_hat - G||^2 (two-point counterexample in
    # tests/test_proofs_coverage.py); the bound nu/m stands for the total variance.
    "theorem6.batch_variance": "misprint",
}

# A printed "=" that is a valid "<=" (or a constant relaxed by a factor): the factor printed/exact.
LOOSELY = {
    # Part V and the RPG row of (29): f2(sqrt g)/(1-g)^2 = (1+g)/((1-g)^3 (1 - g sqrt g)) vs 2/(...).
    "theorem8.part5.nu": "holds_loosely",
    # UGPOMDP row 3/(1-g)^3 vs lim_(alpha->0) f1(g^alpha) = (1+2g)/(1-g)^3.
    "f1f2.eq29.ugpomdp_row_vs_alpha0_limit": "holds_loosely",
    # Q-PGT row 2/(1-g)^4 vs lim_(alpha->0) f2(g^alpha)/(1-g)^2 = (1+g)/(1-g)^4.
    "f1f2.eq29.qpgt_row_vs_alpha0_limit": "holds_loosely",
}

# Printed claims that are false in their natural reading (the detail says what still stands).
REFUTED = {
    # nu_[61]/nu_RPG -> 3 (Remark 9): a constant factor, not an order of 1/(1-g).
    "remark9.order_improvement_over_61": "refuted",
    # (1-g)^3 f1(g^alpha) -> (3+alpha)/(1+alpha)^2, which depends on alpha (3 at 0, 1 at 1).
    "sec4_2.alpha_no_impact_as_gamma_to_1": "refuted",
    # f1(1)/f1(g) = (1+2g)(1-g)^3/((1-g)^3) = 1 + 2g -> 3, not 1.
    "sec4_2.ugpomdp_matches_gpomdp": "refuted",
    # (1-g)^4 nu1 E[H] at g = 0.95: 2.90, 2.69, 3.02, 4.77 for alpha = 0, .25, .5, .75 (computed by
    # hand from (1+g-g^2-g^(2+a))/((1-g)^2 (1-g^(1+a))^2 (1-g^(1-a)))): alpha = 0.75 is the worst.
    "sec5.pendulum_alpha075_better": "refuted",
    # f1(1)/f1(g) = 1 + 2g = 2.98 at g = 0.99: the bound for UGPOMDP exceeds GPOMDP's.
    "sec5.fig3_variance_expectation": "refuted",
    # S1(0) < S1(1/2) for every gamma (positivity in y = sqrt(g); 3.8 % and 4.2 % at 0.99, 0.95): Fig. 2
    # ranks UGPOMDP ahead, the opposite of the observation it is said to validate (as for Fig. 3).
    "sec5.half_beats_zero_per_fig2": "refuted",
}

# Claims that need what the paper does not give (none at present).
NOT_CHECKABLE: dict = {}

# Claims with several natural readings: headline and the verdict of each reading, in the order the
# finding lists them (each derived in tests/test_proofs_regrades.py).  The headline is the verdict of
# a failing reading that is the paper's own printed statement, else the kindest reading's.
READINGS = {
    "corollary3.eq52": ("inconsistent", ("holds", "inconsistent", "refuted")),
    "corollary3.eq53": ("inconsistent", ("holds", "inconsistent", "refuted")),
    "corollary3.horizon_text.qpgt": ("holds", ("holds", "holds_loosely")),
    "corollary3.horizon_text.rpg": ("inconsistent", ("inconsistent", "holds_loosely")),
    "corollary3.ugpomdp_best_near_1": ("holds", ("holds", "refuted")),
    "remark9.limit": ("holds", ("holds", "holds")),
    "remark10.limit": ("holds", ("holds", "refuted")),
    "sec4_2.best_alpha_for_nu_depends_on_gamma": ("refuted", ("holds", "refuted", "holds")),
    "fig2.optimal_alpha_vs_gamma": ("holds", ("holds", "refuted")),
    "fig2.alpha_half_good_choice": ("holds_loosely", ("holds_loosely", "refuted")),
    "fig7.sample_complexity_increasing_in_alpha": ("holds", ("holds", "refuted")),
    "remark10.qpgt_below_rpg_any_gamma": ("holds", ("holds", "holds", "holds")),
}

VERIFIED = [
    "lemma7.eq57",
    "lemma7.eq58",
    "lemma7.eq58.from_eq57",
    "lemma7.eq59",
    "lemma7.eq59.bound",
    "lemma7.eq60",
    "lemma7.eq60.bound",
    "lemma7.proof.s1.shift",
    "lemma7.proof.s1.difference",
    "lemma7.proof.s1.geometric",
    "lemma7.proof.s1.divide",
    "lemma7.proof.s2.shift",
    "lemma7.proof.s2.difference",
    "lemma7.proof.s2.split",
    "lemma7.proof.s2.bound",
    "lemma7.proof.s2.divide",
    "lemma7.proof.s3.shift",
    "lemma7.proof.s3.difference",
    "lemma7.proof.s3.factor",
    "lemma7.proof.s3.reindex",
    "lemma7.proof.s3.split",
    "lemma7.proof.s3.value",
    "lemma7.proof.s3.divide",
    "lemma1.pmf",
    "lemma1.expected_horizon",
    "lemma1.exchange",
    "lemma1.tail_weight",
    "lemma1.unbiased",
    "lemma1.qpgt_unbiased",
    "lemma2.pmf",
    "lemma2.expected_horizon",
    "lemma2.expected_horizon_monotone",
    "lemma2.tail_weight",
    "lemma2.exponent",
    "lemma2.exchange",
    "lemma2.ugpomdp_unbiased",
    "lemma2.qhat_unbiased",
    # tests/test_proofs_coverage.py recomputes each of these independently
    "lemma4.eq2",
    "lemma4.eq3",
    "lemma4.eq4",
    "lemma4.eq5",
    "lemma4.proof.future_actions",
    "lemma4.proof.visitation",
    "sec2_2.eq22_eq23",
    "sec2_2.pgt_equals_gpomdp",
    "sec2_2.truncation_bias",
    "sec3_2.alpha_to_1_recovers_gpomdp",
    "prop1.proof.descent",
    "prop1.eq25",
    "prop1.eq26",
    "prop1.eq27_eq28",
    "prop1.eq15",
    "prop1.eq16",
    "corollary2.eq20",
    "lemma3.smoothness",
    "lemma5.eq54",
    "lemma5.eq55",
    "theorem8.eq32",
    "theorem8.part1.cauchy_schwarz",
    "theorem8.part1.r_max",
    "theorem8.part1.assumption5",
    "theorem8.part1.inner_sum",
    "theorem8.part1.final",
    "theorem8.part2.eq35",
    "theorem8.part2.r_max",
    "theorem8.part2.final",
    "theorem8.part2.eq38",
    "theorem8.part3.eq39.cauchy_schwarz",
    "theorem8.part3.eq39.r_max",
    "theorem8.part3.eq39.geometric",
    "theorem8.part3.eq39.line8",
    "theorem8.part3.eq39.eq57",
    "theorem8.part3.star.line1",
    "theorem8.part3.star.line2.exponent",
    "theorem8.part3.star.line3",
    "theorem8.part3.upper_bound_display",
    "theorem8.part3.f1_form",
    "theorem8.part3.final_value",
    "theorem8.part4.eq43.r_max",
    "theorem8.part4.eq43.line5",
    "theorem8.part4.eq43.line6",
    "theorem8.part4.eq43.line7",
    "theorem8.part4.eq43.line8",
    "theorem8.part4.eq43.line9",
    "theorem8.part4.final_value",
    "theorem8.part4.eq44",
    "theorem8.part5.line1",
    "theorem8.part5.line2",
    "theorem8.part5.line3",
    "theorem8.part5.line4",
    "theorem8.part5.line5",
    "f1f2.f1.closed_form",
    "f1f2.f2.closed_form",
    "f1f2.f1.limit_x_to_1",
    "f1f2.f1.limit_x_to_gamma",
    "f1f2.f2.limit_x_to_1",
    "f1f2.f2.limit_x_to_gamma",
    "f1f2.f1.positive",
    "f1f2.f2.positive",
    "corollary3.eq20_relaxation",
    "corollary3.eq46",
    "corollary3.eq47",
    "corollary3.eq49",
    "corollary3.stepsize_choice",
    "corollary3.eq50",
    "corollary3.eq51",
    "corollary3.horizon_order.rpg",
    "corollary3.eq51.batch_range",
    "corollary3.eq51.stepsize_range",
    "corollary3.eq52.batch_range",
    "corollary3.eq52.stepsize_range",
    "corollary3.qpgt_below_rpg",
    "remark9.line1",
    "remark9.line2",
    "remark9.line3",
    "remark9.line4",
    "remark9.line5",
    "remark9.line6",
    "remark9.line7",
    "remark10.line1",
    "remark10.line2",
    "remark10.line3",
    "remark10.line4",
    "remark10.line5",
    "fig1.nu1_decreasing_in_alpha",
    "fig1.nu1_extremes",
    "fig1.nu1_increasing_in_gamma",
    "fig1.horizontal_contours",
    "sec4_2.qpgt_nu_larger_by_order",
    "fig2.optimal_alpha_interior",
    "fig2.worst_as_alpha_to_1",
    "fig2.horizontal_contours",
    "sec5.acrobot_alpha075_worse",
    "fig6.nu2_decreasing_in_alpha",
    "fig6.nu2_increasing_in_gamma",
    "remark10.qpgt_larger_variance_than_rpg",
    "bounds.f1",
    "bounds.f1.extension_at_1",
    "bounds.f2",
    "bounds.f2.extension_at_1",
    "bounds.nu.ugpomdp",
    "bounds.nu.qpgt",
    "bounds.nu.alpha_ugpomdp",
    "bounds.nu.alpha_qpgt",
    "bounds.nu.rpg",
    "bounds.expected_horizon.ugpomdp.lemma",
    "bounds.expected_horizon.qpgt.lemma",
    "bounds.expected_horizon.alpha_ugpomdp.lemma",
    "bounds.expected_horizon.alpha_qpgt.lemma",
    "bounds.expected_horizon.rpg.lemma",
    "bounds.expected_horizon.ugpomdp.corollary3",
    "bounds.expected_horizon.qpgt.corollary3",
    "bounds.expected_horizon.rpg.corollary3",
    "bounds.expected_horizon.ugpomdp.sampled",
    "bounds.expected_horizon.alpha_ugpomdp.sampled",
    "bounds.expected_horizon.qpgt.sampled",
    "bounds.expected_horizon.alpha_qpgt.sampled",
    "bounds.expected_horizon.rpg.sampled",
    "bounds.smoothness_constant",
    "bounds.remark9_factor",
    "bounds.remark10_factor",
]

HOLDS = VERIFIED  # the remaining claims hold as printed
EXPECTED = {**{fid: "holds" for fid in VERIFIED}, **MISPRINT, **LOOSELY, **REFUTED, **NOT_CHECKABLE,
            **{fid: head for fid, (head, _) in READINGS.items()}}


# ------------------------------------------------------------------------------------------
# the audit, run once
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def findings():
    start = time.perf_counter()
    result = run_all()
    print(f"\nfull proofs_check audit: {len(result)} findings in {time.perf_counter() - start:.1f} s "
          f"({summary(result)})")
    return result


@pytest.fixture(scope="module")
def by_id(findings):
    return {f.id: f for f in findings}


def test_expected_table_lists_each_id_once():
    tables = [set(VERIFIED), set(MISPRINT), set(LOOSELY), set(REFUTED), set(NOT_CHECKABLE), set(READINGS)]
    assert len(VERIFIED) == len(set(VERIFIED))
    assert sum(map(len, tables)) == len(set().union(*tables))


def test_audit_reports_exactly_the_expected_findings(by_id):
    assert set(by_id) == set(EXPECTED), (sorted(set(by_id) - set(EXPECTED)), sorted(set(EXPECTED) - set(by_id)))


@pytest.mark.parametrize("finding_id", sorted(EXPECTED))
def test_finding_has_established_status(by_id, finding_id):
    f = by_id[finding_id]
    assert f.status == EXPECTED[finding_id], f"{finding_id}: {f.status} ({f.method}; {f.detail})"
    if finding_id in READINGS:
        assert tuple(r.status for r in f.readings) == READINGS[finding_id][1], (finding_id, f.readings)
    else:
        assert not f.readings, finding_id


def test_holds_loosely_reports_its_factor(findings):
    for f in findings:
        if f.status == "holds_loosely":
            assert f.factor and f.factor in f.headline, f.id


def test_toolkit_consistency_is_not_counted_as_a_claim_of_the_paper(findings):
    toolkit = {f.id for f in findings if f.scope == "toolkit"}
    assert toolkit == {f.id for f in findings if f.id.startswith("bounds.")}
    assert sum(summary(findings).values()) == len(findings) - len(toolkit)


# ------------------------------------------------------------------------------------------
# the record and the renderers
# ------------------------------------------------------------------------------------------
def test_finding_ids_are_unique_dotted_and_follow_registration_order(findings):
    ids = [f.id for f in findings]
    assert len(ids) == len(set(ids))
    assert all(part for fid in ids for part in fid.split("."))
    checks, failures = all_checks()
    assert not failures
    assert [c.id for c in checks] == ids  # ids come from registration, not from the run: stable


def test_every_status_is_allowed(findings):
    assert {f.status for f in findings} <= set(STATUSES)


def test_every_finding_names_source_statement_and_method(findings):
    for f in findings:
        assert f.source and f.statement and f.method, f.id


def test_every_failing_step_explains_itself(findings):
    for f in findings:
        if f.status not in ("holds",):
            assert len(f.detail) > 40, f.id
        if f.status == "misprint":
            assert "Correction:" in f.detail, f.id


def test_to_json_round_trips(findings):
    text = to_json(findings)
    assert from_json(text) == findings
    doc = json.loads(text)
    assert doc["summary"] == summary(findings)
    assert from_json(json.dumps([f.to_dict() for f in findings])) == findings


def test_to_markdown_has_a_row_per_finding(findings):
    md = to_markdown(findings)
    rows = [line for line in md.splitlines() if line.startswith("| `")]
    assert len(rows) == len(findings)
    assert md.count("**Verdicts.**") == 1  # the legend, once
    ordered = [f for f in findings if f.scope == "paper"] + [f for f in findings if f.scope == "toolkit"]
    for f, row in zip(ordered, rows):
        assert row.startswith(f"| `{f.id}` |")
        assert row.count(" | ") == 5  # six cells: '|' inside cells is escaped


def test_format_table_prints_the_legend_once_and_tallies_the_papers_claims(findings):
    text = format_table(findings)
    for f in findings:
        assert f.id in text
    assert text.count("Verdicts:") == 1 and text.index("Verdicts:") < text.index(findings[0].id)
    paper = [f for f in findings if f.scope == "paper"]
    counts = {v: sum(f.status == v for f in paper) for v in STATUSES}
    tally = f"{len(paper)} claims of the paper by headline: " + ", ".join(f"{n} {v}" for v, n in counts.items())
    assert any(line.startswith(tally + "; ") and "readings of the" in line for line in text.splitlines())
    # the toolkit section comes after the paper's tally, with its own count
    assert text.index(tally) < text.index("Toolkit consistency") < text.index("toolkit checks by headline:")


def test_summary_counts_every_finding_once(findings):
    counts = summary(findings)
    assert list(counts) == list(STATUSES)
    paper = [f for f in findings if f.scope == "paper"]
    assert sum(counts.values()) == len(paper)
    expected = {v: sum(1 for f in paper if EXPECTED[f.id] == v) for v in STATUSES}
    assert counts == expected


def test_run_all_rejects_a_non_string_prefix():
    with pytest.raises(ValueError, match="prefix"):
        run_all(prefix=3)


def test_finding_rejects_an_unknown_status():
    with pytest.raises(ValueError, match="status"):
        Finding("a.b", "eq. (1)", "Eq(1, 1)", "m", "probably")


def test_from_json_rejects_a_record_without_status():
    with pytest.raises(ValueError, match="status"):
        from_json(json.dumps([{"id": "a", "source": "", "statement": "", "method": "", "detail": ""}]))


# ------------------------------------------------------------------------------------------
# negative controls: the same primitives say no
# ------------------------------------------------------------------------------------------
def test_negative_control_altered_identity_is_refuted():
    # (58) with the exponent 2 altered to 3: sum (k+1) gamma^k = 1/(1-gamma)^3 is false
    v = prove_series((k + 1) * gamma**k, k, 1 / (1 - gamma) ** 3, GAMMA)
    assert outcome("altered (58)", v).status == "refuted"
    # the tail-weight identity of Lemma 2 without the factor p^t: (1-p) sum_(k>=t) p^k x^t = x^t
    dom = Domain("x, p in (0, 1), t >= 0", box=XP.box, integers={t: (0, 5)}, dependent=XP.dependent)
    v = prove_series((1 - p) * p**k * x**t, k, x**t, dom, lower=t, engine="generating")
    assert outcome("altered tail weight", v).status == "refuted"


def test_negative_control_wrong_inequality_is_refuted():
    # (59) claimed with 1 instead of 2: (1+gamma)/(1-gamma)^3 <= 1/(1-gamma)^3 fails everywhere
    # (decided by the positivity argument)
    v = prove_inequality((1 + gamma) / (1 - gamma) ** 3, 1 / (1 - gamma) ** 3, GAMMA)
    assert v.holds is False and outcome("wrong (59)", v).status == "refuted"
    # a sign-changing difference (no positivity certificate): gamma <= 1/2 on (0, 1), decided by the grid
    v = prove_inequality(gamma, sp.Rational(1, 2), GAMMA)
    assert v.holds is False and "grid" in v.method


def test_negative_control_wrong_constant_is_refuted():
    # (51) printed with 12 instead of 24
    v = prove_equal(_eq50("ugpomdp", 1 / (1 - gamma)), EQ51 / 2, _GAMMA_P)
    assert outcome("(51) with 12", v).status == "refuted"
    # and the true constant is accepted (the control is not vacuous)
    assert prove_equal(_eq50("ugpomdp", 1 / (1 - gamma)), EQ51, _GAMMA_P).holds is True


def test_negative_control_wrong_limit_and_order_are_refuted():
    assert prove_limit((1 + 2 * gamma) / 3, gamma, 1, sp.Rational(4, 3), GAMMA).holds is False
    assert prove_order(1 / (1 - gamma) ** 4, 1 / (1 - gamma) ** 3, (gamma,)).holds is False


def test_correction_outcome_distinguishes_typo_from_error():
    yes = prove_equal(gamma**2, gamma * gamma, GAMMA)
    no = prove_equal(gamma**2, gamma, GAMMA)
    assert outcome_with_correction("s", yes, no, correction="c", consequence="q").status == "holds"
    assert outcome_with_correction("s", no, yes, correction="c", consequence="q").status == "misprint"
    assert outcome_with_correction("s", no, no, correction="c", consequence="q").status == "refuted"


# rationals in (0, 1) keep the identities exact; small integer coefficients keep sympy fast
_coeffs = st.lists(st.integers(-5, 5), min_size=1, max_size=4)


@given(_coeffs, st.integers(1, 5))
def test_identity_checker_accepts_equal_forms_and_rejects_perturbations(coeffs, shift):
    poly = sum(c * gamma**i for i, c in enumerate(coeffs))
    expanded = sp.expand((poly + 1) ** 2 / (1 - gamma))
    factored = (poly + 1) ** 2 / (1 - gamma)
    assert prove_equal(expanded, factored, GAMMA).holds is True
    assert prove_equal(expanded, factored + shift * gamma / (1 - gamma), GAMMA).holds is False


# ------------------------------------------------------------------------------------------
# robustness: a failing check, a missing or wrong upg_theory.bounds
# ------------------------------------------------------------------------------------------
def test_a_raising_check_becomes_not_checkable_with_the_exception_text():
    f = run_check(Check("demo.raises", "nowhere", lambda: 1 / 0))
    assert f.status == "not_checkable" and "ZeroDivisionError" in f.detail


def test_a_check_over_its_time_limit_becomes_not_checkable():
    def slow():
        time.sleep(5)
    f = run_check(Check("demo.slow", "nowhere", slow), time_limit=0.2)
    assert f.status == "not_checkable" and "time limit" in f.detail


def test_missing_bounds_module_makes_only_the_agreement_checks_not_checkable(monkeypatch):
    monkeypatch.setitem(sys.modules, "upg_theory.bounds", None)  # import now raises ImportError
    result = run_all(prefix="bounds.")
    assert result and all(f.status == "not_checkable" for f in result)
    assert all("could not be imported" in f.detail for f in result)
    others = run_all(prefix="theorem8.part5.")  # the symbolic checks do not need the module
    assert others and all(f.status == EXPECTED[f.id] for f in others)


def _fake_bounds(nu_factor=1.0, f1=None):
    """A stand-in for upg_theory.bounds built from the paper's closed forms (written independently)."""
    import math

    # written in u = 1 - gamma, v = 1 - x, 1 - gamma x = u + gamma v: no cancellation as gamma -> 1
    def _f1_uv(u, v, g):
        return (u * (1 + 2 * g) + g * g * v) / (u * u * (u + g * v) ** 2)

    def _f2_uv(u, v, g):
        return (1 + g) / (u * (u + g * v))

    def _f1(xx, g):
        return _f1_uv(1 - g, 1 - xx, g)

    def _f2(xx, g):
        return _f2_uv(1 - g, 1 - xx, g)

    def nu(est, g, alpha=None, G2=1.0, r_max=1.0):
        s = G2 * r_max**2 * nu_factor
        u = 1 - g
        if est == "ugpomdp":
            return 3 * s / u**3
        if est == "qpgt":
            return 2 * s / u**4
        if est == "rpg":
            r = math.sqrt(g)
            return 2 * s / (u**3 * (u * (1 + r + g) / (1 + r)))  # 1 - g^(3/2) without cancellation
        if alpha == 0:
            v = 0.0
        elif g == 0:
            v = 1.0
        else:
            v = -math.expm1(alpha * math.log(g))  # 1 - gamma^alpha
        return s * _f1_uv(u, v, g) if est == "alpha_ugpomdp" else s * _f2_uv(u, v, g) / u**2

    mod = types.ModuleType("upg_theory.bounds")
    mod.f1 = f1 or _f1
    mod.f2 = _f2
    mod.nu = nu
    return mod


def test_bounds_agreement_rejects_a_constant_off_by_1e_9(monkeypatch):
    # relative error 1e-9 >> tolerance 1e-12: the agreement check must notice
    monkeypatch.setitem(sys.modules, "upg_theory.bounds", _fake_bounds(nu_factor=1 + 1e-9))
    result = {f.id: f.status for f in run_all(prefix="bounds.nu.")}
    assert set(result.values()) == {"refuted"}


def test_bounds_agreement_accepts_a_correct_independent_implementation(monkeypatch):
    # the closed forms written independently, in a cancellation-free float64 form, agree to ~1e-15:
    # the agreement checks are not so strict that a correct implementation fails
    monkeypatch.setitem(sys.modules, "upg_theory.bounds", _fake_bounds())
    result = {f.id: f.status for f in run_all(prefix="bounds.")}
    for name in ("f1", "f1.extension_at_1", "f2", "f2.extension_at_1", "nu.ugpomdp", "nu.qpgt",
                 "nu.alpha_ugpomdp", "nu.alpha_qpgt", "nu.rpg"):
        assert result[f"bounds.{name}"] == "holds", name
    assert result["bounds.expected_horizon.qpgt.lemma"] == "not_checkable"  # the fake has no such function


def test_bounds_agreement_rejects_the_cancellation_prone_printed_f1(monkeypatch):
    # eq. (30) as printed, in float64, loses its digits as x -> 1 (and is 0/0 at x = 1)
    def printed(xx, g):
        if xx == 1.0:
            return float("nan")
        return (((1 - xx) ** 2 - (1 - xx) * (xx - g) - (xx - g) ** 2) / ((1 - g) ** 2 * (1 - xx) ** 3)
                + xx * (xx - g) * ((1 - xx) + (1 - g * xx)) / ((1 - xx) ** 3 * (1 - g * xx) ** 2))
    monkeypatch.setitem(sys.modules, "upg_theory.bounds", _fake_bounds(f1=printed))
    result = {f.id: f.status for f in run_all(prefix="bounds.f1")}
    assert result["bounds.f1"] == "refuted"


# checks decided on a symbolic instance of fixed size (not for every size): "holds on N instances"
INSTANCE_BASED = ("lemma1.exchange", "lemma2.exchange", "lemma1.qpgt_unbiased", "lemma2.qhat_unbiased",
                  "theorem8.eq32", "theorem8.part1.cauchy_schwarz", "theorem8.part3.eq39.r_max",
                  "theorem8.part4.eq44")


@pytest.mark.parametrize("finding_id", INSTANCE_BASED)
def test_instance_based_checks_say_on_how_many_instances_they_hold(by_id, finding_id):
    f = by_id[finding_id]
    assert f.status == "holds" and f.instances >= 1
    assert f.headline == f"holds (on {f.instances} instance{'s' if f.instances > 1 else ''})"


_AUDIT_IN_CHILD = """
import json, sys
import mpmath, sympy
from sympy.external.gmpy import GROUND_TYPES
from proofs_check import run_all, to_json
findings = [f for prefix in sys.argv[1:] for f in run_all(prefix=prefix)]
print(json.dumps({"ground": GROUND_TYPES, "mpmath": mpmath.libmp.BACKEND, "findings": to_json(findings)}))
"""


def test_verdicts_do_not_depend_on_the_optional_gmp_arithmetic():
    """The ``fast`` extra's gmpy2 only speeds sympy's and mpmath's integers: the same findings, to the byte,
    on checks that use the polynomial rings (Theorem 8, Part III) and 50-digit mpmath (Fig. 2)."""
    import os
    import subprocess

    pytest.importorskip("gmpy2", reason="gmpy2 (extra 'fast') is not installed: nothing to compare with")
    prefixes = ["theorem8.part3.eq39", "fig2.optimal_alpha"]
    runs = {}
    for name, extra_env in {"gmp": {}, "python": {"SYMPY_GROUND_TYPES": "python", "MPMATH_NOGMPY": "1"}}.items():
        env = {k: v for k, v in os.environ.items() if k not in ("SYMPY_GROUND_TYPES", "MPMATH_NOGMPY")}
        out = subprocess.run([sys.executable, "-c", _AUDIT_IN_CHILD, *prefixes], env={**env, **extra_env},
                             capture_output=True, text=True, check=True).stdout
        runs[name] = json.loads(out)
    assert (runs["gmp"]["ground"], runs["gmp"]["mpmath"]) == ("gmpy", "gmpy")
    assert (runs["python"]["ground"], runs["python"]["mpmath"]) == ("python", "python")
    assert json.loads(runs["gmp"]["findings"]) and runs["gmp"]["findings"] == runs["python"]["findings"]


_PAPER_PLACE = re.compile(r"\b(eqs?\.|Section|Lemmas?|Remark|Appendix|Theorem|Figs?\.|Algorithm|Corollary|Proposition|"
                          r"Assumption)")


def test_every_claim_of_the_paper_cites_where_the_paper_makes_it_and_toolkit_findings_say_they_are_the_toolkits(findings):
    paper = [f for f in findings if f.scope == "paper"]
    toolkit = [f for f in findings if f.scope == "toolkit"]
    assert paper and toolkit
    assert [f.id for f in paper if not _PAPER_PLACE.search(f.source)] == []
    assert [f.id for f in toolkit if "upg_theory.bounds" not in f.source] == []
    text = format_table(findings)
    assert text.index("Toolkit consistency") > max(text.index(f.id) for f in paper)
