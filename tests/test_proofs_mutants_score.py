"""The mutation score of the whole audit means something (slow: one run of every mutant, ~2 minutes).

``upg-theory proofs --mutants`` classifies every mutant (proofs_check.mutants.classify): killed,
equivalent (with the proof route), invalid (it does not evaluate) or survived (with the reason).
Here, on the whole audit:

* killed / (total - equivalent - invalid) >= 0.97 and every decided check is killed at least once;
* no survivor belongs to the blind spots a referee found (grid boxes not following their premises,
  hand-written factors, Corollary 3's batch condition, the best-alpha sentence, half_beats_zero),
  nor to the mutated mpmath formulas nu1, nu2, E[H] of the contour checks or their slope logic;
* every survivor carries its reason and every equivalent mutant its route, and the counts add up.
"""

from __future__ import annotations

import pytest

from proofs_check.mutants import mutants_summary, mutation_score, run_mutants

#: The target of issue 23 item 6 for the share of the killable mutants that are killed.
TARGET = 0.97

#: Checks whose blind spots the referee listed: none of their mutants may survive.
BLIND_SPOT_CHECKS = (
    "theorem8.part1.r_max", "theorem8.part1.assumption5", "theorem8.part2.r_max", "theorem8.part3.eq39.r_max",
    "theorem8.part4.eq43.r_max",                                  # grid boxes following the premise
    "f1f2.eq29.ugpomdp_row_vs_alpha0_limit", "f1f2.eq29.qpgt_row_vs_alpha0_limit", "theorem8.part5.nu",  # factors
    "corollary3.batch_condition", "sec4_2.best_alpha_for_nu_depends_on_gamma", "sec5.half_beats_zero_per_fig2",
    "fig1.horizontal_contours", "fig2.horizontal_contours",       # the mpmath formulas and the slope logic
)


@pytest.fixture(scope="module")
def scores():
    return run_mutants()


@pytest.mark.slow
def test_the_audit_kills_at_least_97_percent_of_the_mutants_that_can_be_killed(scores):
    summary = mutants_summary(scores)
    assert summary["mutants_killed"] + summary["mutants_equivalent"] + summary["mutants_invalid"] \
        + summary["mutants_survived"] == summary["mutants_total"]
    assert mutation_score(scores) >= TARGET, (summary["score"], summary["survivors"])
    assert not summary["unkilled"]


@pytest.mark.slow
def test_no_mutant_survives_in_a_check_with_a_known_blind_spot(scores):
    by_id = {s.id: s for s in scores}
    assert set(BLIND_SPOT_CHECKS) <= set(by_id)
    survivors = {fid: by_id[fid].survivors for fid in BLIND_SPOT_CHECKS if by_id[fid].survivors}
    assert not survivors, survivors
    contour = by_id["fig1.horizontal_contours"].killers + by_id["fig2.horizontal_contours"].killers
    assert any("as plotted" in k for k in contour) and any("level-set slope" in k for k in contour)


@pytest.mark.slow
def test_every_survivor_has_a_reason_and_every_equivalent_mutant_a_route(scores):
    summary = mutants_summary(scores)
    assert all(e["reason"] for e in summary["survivors"] + summary["invalid"])
    assert all(e["route"] for e in summary["equivalent"])
