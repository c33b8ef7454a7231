"""Mutation testing of the audit (:mod:`proofs_check.mutants`) and the ``upg-theory proofs`` output.

* every check of a paper claim is killed by at least one mutant of its printed statement (the
  audit can fail everywhere it says something);
* the mutation operators produce the perturbations they name, and a check that never looks at a
  printed statement is reported as unkilled;
* ``upg-theory proofs`` prints the legend once and the tally by verdict with no duplicate claim;
  ``proofs --mutants --json FILE`` writes through the atomic writer, bad targets exit 2 with one line.
"""

from __future__ import annotations

import json

import pytest
import sympy as sp

import tabular_mdps.io
from proofs_check import VERDICTS
from proofs_check.audit import all_checks
from proofs_check.mutants import (format_mutants, mutants_of, mutants_summary, run_mutants, score_check)
from proofs_check.notation import GAMMA, gamma
from proofs_check.primitives import Verdict, prove_equal, prove_series
from proofs_check.registry import Check, outcome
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
    # the only undecided claim is the one whose evidence the paper does not give
    assert summary["undecided"] == ["sec5.half_beats_zero_per_fig2"]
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
    assert doc["schema"] == "upg-theory/proofs-mutants/1"
    assert doc["summary"]["checks_total"] == 1 and doc["summary"]["unkilled"] == []
    assert doc["summary"]["mutants_killed"] >= 1
    assert f"mutation score: {doc['summary']['mutants_killed']}/{doc['summary']['mutants_total']}" in out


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
