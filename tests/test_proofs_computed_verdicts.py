"""Nothing in a verdict is hand-written: every factor, correction and status is computed.

Each test breaks the printed input a verdict rests on (a printed row of (29), the conclusion of
the batch-size step, the alpha a sentence names, the ranking it states, a profile, the claimed
order gain) and shows the verdict or its factor follows:

* a factor of ``holds_loosely`` is the simplified ratio printed/exact (eq. (29)'s alpha -> 0 rows,
  Part V's nu, the Q-PGT horizon of Corollary 3's proof);
* a ``misprint`` is graded only after the stated correction is checked to be sufficient (the
  batch-size step of Corollary 3 with the conclusion m <= 3 nu/eps^2 is refuted);
* the statuses of Section 4.2's "alpha = 0.5 is a good choice" and Section 5's "0.5-UGPOMDP
  outperforms UGPOMDP" follow the numbers, and Fig. 7's sampled-horizon reading is decided only
  when its leading-order profile is confirmed;
* Remark 9's order gain is a limit (infinity allowed): a gain of 2 satisfies "better in terms of
  the order".
"""

from __future__ import annotations

import sympy as sp

from proofs_check import corollary3, f1f2, figures_claims, remarks, theorem8
from proofs_check.notation import eps, gamma, nu, y
from proofs_check.registry import loose_factor


def test_the_factor_of_a_loose_bound_is_the_simplified_ratio_printed_over_exact():
    assert loose_factor(3 / (1 - gamma) ** 3, (1 + 2 * gamma) / (1 - gamma) ** 3) == "3/(1+2*gamma)"
    assert loose_factor(2 / (1 - y**3), (1 + y**2) / (1 - y**3), {y: sp.sqrt(gamma)}) == "2/(1+gamma)"


def test_eq29_ugpomdp_row_factor_follows_the_printed_row(monkeypatch):
    assert f1f2.ugpomdp_row_vs_limit().factor == "3/(1+2*gamma)"
    monkeypatch.setattr(f1f2, "UGPOMDP_ROW", 4 / (1 - gamma) ** 3)
    out = f1f2.ugpomdp_row_vs_limit()
    assert out.status == "holds_loosely" and out.factor == "4/(1+2*gamma)"


def test_eq29_qpgt_row_factor_follows_the_printed_row(monkeypatch):
    assert f1f2.qpgt_row_vs_limit().factor == "2/(1+gamma)"
    monkeypatch.setattr(f1f2, "QPGT_ROW", 3 / (1 - gamma) ** 4)
    assert f1f2.qpgt_row_vs_limit().factor == "3/(1+gamma)"


def test_part5_nu_factor_follows_the_printed_nu(monkeypatch):
    assert theorem8.part5_nu().factor == "2/(1+gamma)"
    monkeypatch.setattr(theorem8, "PART5_NU", 3 / ((1 - y**2) ** 3 * (1 - y**3)))
    out = theorem8.part5_nu()
    assert out.status == "holds_loosely" and out.factor == "3/(1+gamma)"


def test_corollary3_batch_misprint_needs_the_printed_conclusion_to_be_sufficient(monkeypatch):
    assert corollary3.batch_condition().status == "misprint"
    monkeypatch.setattr(corollary3, "BATCH_BOUND", 3 * nu / eps**2)
    out = corollary3.batch_condition()
    assert out.status == "refuted", out.detail


def test_alpha_half_good_choice_is_refuted_when_the_named_alpha_has_unbounded_sample_complexity(monkeypatch):
    assert figures_claims.fig2_alpha_half().readings[0].status == "holds_loosely"
    monkeypatch.setattr(figures_claims, "HALF", "1")
    assert figures_claims.fig2_alpha_half().readings[0].status == "refuted"


def test_half_beats_zero_holds_when_fig2_predicts_the_stated_ranking(monkeypatch):
    assert figures_claims.half_vs_zero().status == "refuted"   # Fig. 2 ranks alpha = 0 ahead at every gamma
    monkeypatch.setattr(figures_claims, "HALF_VS_ZERO", ("0", "0.5"))  # "UGPOMDP outperforms 0.5-UGPOMDP"
    assert figures_claims.half_vs_zero().status == "holds"


def test_fig7_sampled_reading_is_undecided_when_its_profile_is_not_confirmed(monkeypatch):
    assert figures_claims._fig7_sampled_reading().status == "refuted"
    a = figures_claims.alpha
    monkeypatch.setattr(figures_claims, "FIG7_SAMPLED_PROFILE", a / (1 - a**2))
    assert figures_claims._fig7_sampled_reading().status == "not_checkable"


def test_remark9_order_gain_is_a_limit_and_a_gain_of_two_satisfies_the_claim(monkeypatch):
    assert remarks.remark9_order().status == "refuted"
    monkeypatch.setattr(remarks, "NU_ZHANG", remarks.NU_PRINTED["rpg"] / (1 - y) ** 2)
    assert remarks.remark9_order().status == "holds"
    monkeypatch.setattr(remarks, "NU_ZHANG", remarks.NU_PRINTED["rpg"] * sp.exp(1 / (1 - y)))
    assert remarks.order_gain(remarks.NU_ZHANG / remarks.NU_PRINTED["rpg"], y) == sp.oo
    assert remarks.remark9_order().status == "holds"
