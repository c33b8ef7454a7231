"""Mutation testing of the audit (:mod:`proofs_check.mutants`) and the ``upg-theory proofs`` output.

* every check of a paper claim is killed by at least one mutant of its printed statement (the
  audit can fail everywhere it says something);
* the survivors are classified by computation: a mutant is equivalent only with a proof by the
  audit's own route, invalid only when it does not evaluate; a mutant the check cannot tell from
  the printed statement is a survivor with its reason, never "equivalent" (see also
  tests/test_proofs_mutants_score.py for the score of the whole audit);
* the mutation operators produce the perturbations they name, and a check that never looks at a
  printed statement is reported as unkilled;
* ``upg-theory proofs`` prints the legend once and the tally by verdict with no duplicate claim;
  ``proofs --mutants --json FILE`` writes through the atomic writer, bad targets exit 2 with one line.
"""

from __future__ import annotations

import json

import mpmath as mp
import pytest
import sympy as sp

import tabular_mdps.io
from proofs_check import VERDICTS
from proofs_check.audit import all_checks
from proofs_check.mutants import (format_mutants, mutants_of, mutants_summary, run_mutants, score_check)
from proofs_check import figures_claims as fc
from proofs_check.notation import GAMMA, GAMMA_X, alpha, f1_closed, f2_closed, gamma, x
from proofs_check.primitives import Domain, Verdict, prove_equal, prove_inequality, prove_series
from proofs_check.registry import Check, outcome
from proofs_check.sites import declare
from upg_theory.cli import main


# ------------------------------------------------------------------------------------------
# the audit can fail
# ------------------------------------------------------------------------------------------
def test_every_paper_claim_check_is_killed_by_at_least_one_mutant():
    scores = run_mutants(stop_at_first_kill=True)
    summary = mutants_summary(scores)
    checks, _ = all_checks()
    assert [s.id for s in scores] == [c.id for c in checks if c.scope == "paper"]  # one per paper claim
    assert not summary["unkilled"], format_mutants(scores)
    # decided since its ranking is proved for every gamma (it was the one undecided claim)
    assert "sec5.half_beats_zero_per_fig2" not in summary["undecided"]
    assert not any(s.id.startswith("bounds.") for s in scores)  # toolkit checks are not claims


def test_mutation_operators_make_the_perturbations_they_name():
    g = gamma
    found = {op: d for op, d, _ in mutants_of(3 / (1 - g) ** 3 + g)}
    assert {"coefficient", "exponent", "drop factor", "swap sign"} <= set(found)
    values = [v for _, _, v in mutants_of(3 / (1 - g) ** 3)]
    assert 4 / (1 - g) ** 3 in values and 2 / (1 - g) ** 3 in values       # changed coefficient
    assert 3 / (1 - g) ** 2 in values and 3 / (1 - g) ** 4 in values       # changed exponent
    assert [v for _, _, v in mutants_of(sp.Symbol("K"), "upper")] == [sp.Symbol("K") + 1]  # off by one
    assert mutants_of(sp.oo, "upper") == []
    assert [v for _, _, v in mutants_of(sp.Lt(1, g))] [0] == sp.Gt(1, g)   # reversed comparison
    assert [v for _, _, v in mutants_of("0.95")] == ["0.0500000000000000000000000000000",
                                                      "0.475000000000000000000000000000"]


def test_a_series_check_is_killed_by_an_off_by_one_in_its_bound():
    k = sp.Symbol("k", integer=True, nonnegative=True)
    K = sp.Symbol("K", integer=True, nonnegative=True)
    from proofs_check.primitives import Domain
    dom = Domain("K = 0, 1, ...", box=GAMMA.box, integers={K: (0, 6)})
    check = Check("demo.geometric", "nowhere", lambda: outcome(
        "Sum(gamma**k, (k, 0, K)) = (1 - gamma**(K+1))/(1 - gamma)",
        prove_series(gamma**k, k, (1 - gamma ** (K + 1)) / (1 - gamma), dom, upper=K)))
    score = score_check(check, max_mutants=40)
    assert any("off by one" in d for d in score.killers), score


def test_a_check_that_ignores_the_printed_statement_is_reported_unkilled():
    vacuous = Check("demo.vacuous", "nowhere", lambda: outcome("anything", Verdict(True, "asserted")))
    honest = Check("demo.honest", "nowhere", lambda: outcome("g^2 = g g", prove_equal(gamma**2, gamma * gamma, GAMMA)))
    scores = [score_check(vacuous), score_check(honest)]
    assert scores[0].killed == 0 and scores[0].sites == 0
    assert scores[1].killed >= 1
    assert mutants_summary(scores)["unkilled"] == ["demo.vacuous"]
    assert "demo.vacuous" in format_mutants(scores)


# ------------------------------------------------------------------------------------------
# classifying the survivors: equivalent only with a proof, never by a list
# ------------------------------------------------------------------------------------------
def _by_kind(score):
    return {"equivalent": list(score.equivalent), "invalid": list(score.invalid), "survived": list(score.survivors)}


def _one_site(check, operator, contains=""):
    """The entries of ``check``'s score whose mutation uses ``operator`` (and contains ``contains``)."""
    score = score_check(check, max_mutants=60)
    kinds = _by_kind(score)
    return score, {kind: [e for e in es if e["mutation"].startswith(operator) and contains in e["mutation"]]
                   for kind, es in kinds.items()}


def test_a_weakened_inequality_still_proved_true_is_equivalent_with_its_proof_route():
    # 0 <= 1 + gamma^2: "1 -> 2" gives 0 <= 2 + gamma^2, proved by the same positivity argument
    check = Check("demo.positive", "nowhere", lambda: outcome("0 <= 1 + g^2", prove_inequality(0, 1 + gamma**2, GAMMA)))
    score, found = _one_site(check, "coefficient", "1 -> 2")
    assert found["equivalent"] and not found["survived"], score
    assert "positivity" in found["equivalent"][0]["route"]


def test_a_proven_equality_read_as_le_is_equivalent_and_a_failing_one_is_killed():
    plain = Check("demo.eq", "nowhere", lambda: outcome("g^2 = g g", prove_equal(gamma**2, gamma * gamma, GAMMA)))
    _, found = _one_site(plain, "relation")
    assert len(found["equivalent"]) == 2 and all("implied by the printed '='" in e["route"] for e in found["equivalent"])

    # a "=" that fails as printed while the "<=" holds: the relation mutant changes the verdict, a kill
    loose = Check("demo.loose", "nowhere", lambda: outcome("g^2 = g", prove_equal(gamma**2, gamma, GAMMA)))
    score = score_check(loose, max_mutants=60)
    assert any("'=' printed for '<='" in k for k in score.killers), score
    ge = [e for e in score.equivalent if e["mutation"].startswith("relation")]
    # g^2 >= g fails as g^2 = g does: the same (false) truth value, by a counterexample
    assert [e["mutation"] for e in ge] == ["relation: '=' printed for '>='"] and "false" in ge[0]["route"]


def test_a_site_whose_verdict_changes_while_the_finding_does_not_survives_with_its_reason():
    def ignores_second():
        v = prove_equal(gamma**2, gamma * gamma, GAMMA)
        prove_equal(gamma + gamma, 2 * gamma, GAMMA)   # decided, never used: a blind spot
        return outcome("g^2 = g g", v)
    score = score_check(Check("demo.ignored", "nowhere", ignores_second), max_mutants=60)
    second = [e for e in score.survivors if e["site"].startswith("site 1")]
    assert second and all("does not act on this statement" in e["reason"] for e in second)
    assert not any(e["site"].startswith("site 1") and "relation" not in e["mutation"] for e in score.equivalent)


def test_a_mutant_confirmed_only_on_a_grid_is_a_survivor_not_equivalent():
    # no positivity substitution: prove_inequality decides on its numeric grid only
    grid_only = Domain("0 < gamma < 1 (grid)", box=GAMMA.box)
    check = Check("demo.grid", "nowhere", lambda: outcome("0 <= 1 + g^2", prove_inequality(0, 1 + gamma**2, grid_only)))
    score, found = _one_site(check, "coefficient", "1 -> 2")
    assert found["survived"] and not found["equivalent"], score
    assert "only confirmed numerically" in found["survived"][0]["reason"]


def test_a_declared_value_the_verdict_ignores_is_a_survivor_even_if_the_detail_shows_it():
    def hard_coded():   # the status is written by hand; the number only reaches the detail
        v = declare(sp.Rational(1, 2), "alpha = 0.5")
        return outcome("alpha = 1/2 is good", Verdict(True, "asserted", f"alpha = {v}"))
    score = score_check(Check("demo.hard_coded", "nowhere", hard_coded), max_mutants=60)
    assert score.tried >= 1 and score.killed == 0 and not score.equivalent
    assert all("not shown that the verdict depends on it" in e["reason"] for e in score.survivors)

    def ignored():
        declare(sp.Rational(1, 2), "alpha = 0.5")
        return outcome("alpha = 1/2 is good", Verdict(True, "asserted"))
    score = score_check(Check("demo.ignored_value", "nowhere", ignored), max_mutants=60)
    assert score.survivors and all("does not use it" in e["reason"] for e in score.survivors)


def test_a_declared_value_the_verdict_depends_on_has_equivalent_mutants_only_beside_a_kill():
    def depends():  # "1/2 < 1": the mutants 1/4 (still < 1) and ... are decided by the check's evaluation
        v = declare(sp.Rational(1, 2), "a printed number below 1")
        return outcome("v < 1", Verdict(bool(v < 1), "comparison", f"v = {v}"))
    score = score_check(Check("demo.depends", "nowhere", depends), max_mutants=60)
    assert score.killed >= 0 and not score.survivors or score.killed == 0
    if score.killed:
        assert all("re-decided at the mutated value" in e["route"] for e in score.equivalent)
    else:   # no mutant changes the verdict: none of them may be called equivalent
        assert not score.equivalent


def test_a_mutant_that_makes_the_series_diverge_is_invalid_not_survived():
    k = sp.Symbol("k", integer=True, nonnegative=True)
    check = Check("demo.series", "nowhere", lambda: outcome(
        "Sum((1-g) g^k) = 1", prove_series((1 - gamma) * gamma**k, k, 1, GAMMA)))
    score, found = _one_site(check, "drop factor", "drop gamma**k")
    assert found["invalid"] and not found["survived"] and not found["equivalent"], score
    assert score.killed >= 1


def test_the_plotted_formulas_as_printed_equal_their_cancellation_free_forms():
    # two routes to the same numbers: the printed sympy expression (lambdified) and the stable form
    with mp.workdps(50):
        for name, stable in (("nu1", fc.nu1), ("nu2", fc.nu2), ("E[H]", fc.expected_horizon)):
            printed = fc.mp_formula(fc.PLOTTED[name])
            for a, g in (("0", "0.9"), ("0.3", "0.99"), ("0.75", "0.999999"), ("0.999", "0.5")):
                a, g = mp.mpf(a), mp.mpf(g)
                # 50 digits; at 1 - g = 1e-6 the printed form cancels ~12 digits: 1e-30 leaves 8 spare
                assert abs(printed(a, g) / stable(a, g) - 1) < mp.mpf("1e-30"), (name, a, g)
    # and symbolically, against the cancelled f1, f2 of eqs. (30), (31)
    assert prove_equal(fc.PLOTTED["nu1"].subs(gamma ** alpha, x), f1_closed(), GAMMA_X).holds is True
    assert prove_equal(fc.PLOTTED["nu2"].subs(gamma ** alpha, x) * (1 - gamma) ** 2, f2_closed(), GAMMA_X).holds is True


def test_mutants_of_the_plotted_formulas_and_of_the_contour_slope_are_killed():
    check = next(c for c in all_checks()[0] if c.id == "fig1.horizontal_contours")
    score = score_check(check, max_mutants=24)
    killed = " ".join(score.killers)
    for label in ("nu1 as plotted", "level-set slope", "slope/(1-gamma)", "limit of the level-set slope"):
        assert label in killed, (label, score)
    assert not score.survivors, score.survivors


#: Checks whose stated reason (a ratio, a term-by-term difference, a closed form, an order) once only
#: reached the detail: a mutant of it changed a site's verdict and nothing else. Now they rest on it.
RESTING_ON_THEIR_REASON = ("theorem8.part3.eq39.line9", "theorem8.part3.star.line2", "theorem8.part3.upper_bound_display",
                           "remark10.limit", "sec4_2.ugpomdp_matches_gpomdp", "corollary3.ugpomdp_best_near_1",
                           "sec5.half_beats_zero_per_fig2")


@pytest.mark.parametrize("fid", RESTING_ON_THEIR_REASON)
def test_a_check_that_states_a_reason_rests_on_it_no_mutant_survives(fid):
    check = next(c for c in all_checks()[0] if c.id == fid)
    score = score_check(check)
    assert score.killed >= 1 and not score.survivors, score.survivors


# ------------------------------------------------------------------------------------------
# the command line
# ------------------------------------------------------------------------------------------
def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_proofs_prints_the_legend_once_and_a_tally_by_verdict_without_duplicates(capsys):
    code, out, _ = _run(capsys, ["proofs", "--prefix", "corollary3.eq5"])
    assert code == 0
    assert out.count("Verdicts:") == 1
    for verdict in VERDICTS:
        assert sum(line.lstrip().startswith(verdict + " ") for line in out.splitlines()[:8]) == 1
    rows = [line.split() for line in out.splitlines()]
    rows = [r for r in rows if len(r) > 1 and r[0] in VERDICTS and r[1].startswith("corollary3.")
            or len(r) > 3 and r[0] in VERDICTS and r[3].startswith("corollary3.")]
    ids = [r[1] if r[1].startswith("corollary3.") else r[3] for r in rows]
    assert len(ids) == len(set(ids)) and not [i for i in ids if i.endswith("_horizon")]  # one row per claim
    assert {"corollary3.eq51", "corollary3.eq52", "corollary3.eq53"} <= set(ids)
    counts = {v: sum(r[0] == v for r in rows) for v in VERDICTS}
    tally = f"{len(ids)} claims of the paper by headline: " + ", ".join(f"{n} {v}" for v, n in counts.items())
    assert any(line == tally or line.startswith(tally + "; ") for line in out.splitlines())


def test_proofs_mutants_json_goes_through_the_atomic_writer(capsys, tmp_path, monkeypatch):
    written = []
    original = tabular_mdps.io.atomic_write

    def recording(path, write):
        written.append(str(path))
        return original(path, write)

    monkeypatch.setattr(tabular_mdps.io, "atomic_write", recording)
    target = tmp_path / "mutants.json"
    code, out, _ = _run(capsys, ["proofs", "--mutants", "--prefix", "lemma1.pmf", "--json", target])
    assert code == 0 and written == [str(target)]
    doc = json.loads(target.read_text())
    assert doc["schema"] == "upg-theory/proofs-mutants/2"
    assert doc["checks_total"] == 1 and doc["unkilled"] == []
    assert doc["mutants_killed"] >= 1
    counts = [doc[k] for k in ("mutants_killed", "mutants_equivalent", "mutants_invalid", "mutants_survived")]
    assert sum(counts) == doc["mutants_total"] == doc["checks"][0]["tried"]
    assert len(doc["survivors"]) == doc["mutants_survived"] and len(doc["equivalent"]) == doc["mutants_equivalent"]
    assert all(set(e) == {"check", "site", "mutation", "reason"} for e in doc["survivors"] + doc["invalid"])
    assert all(set(e) == {"check", "site", "mutation", "route"} for e in doc["equivalent"])
    assert doc["summary"]["mutants_killed"] == doc["mutants_killed"]   # where schema 1 had the counts
    k, e, i, _ = counts
    assert doc["score"] == pytest.approx(k / (doc["mutants_total"] - e - i))
    assert (f"mutation score: {k}/{doc['mutants_total'] - e - i} = {doc['score']:.3f} of the mutants that can be "
            f"killed ({k} of {doc['mutants_total']} mutants killed, {e} equivalent, {i} invalid") in out


@pytest.mark.parametrize("make_target", [lambda d: d, lambda d: d / "a-file" / "sub" / "m.json"],
                         ids=["a folder", "below a file"])
def test_proofs_mutants_bad_json_target_exits_2_with_one_line(capsys, tmp_path, make_target):
    (tmp_path / "a-file").write_text("x")
    target = make_target(tmp_path)
    code, out, err = _run(capsys, ["proofs", "--mutants", "--prefix", "lemma1.pmf", "--json", target])
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "mutation score" not in out          # refused before any work
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_proofs_mutants_refuses_markdown(capsys, tmp_path):
    code, _, err = _run(capsys, ["proofs", "--mutants", "--markdown", tmp_path / "f.md"])
    assert code == 2 and "--markdown" in err and len(err.strip().splitlines()) == 1
