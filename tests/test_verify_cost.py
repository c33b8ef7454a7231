"""The cost model of verify (upg_theory/verify/cost.py): estimates, shrinking and refusal before
any case runs, and the built-in suite left exactly as it was."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from tabular_mdps import random_mdp
from upg_theory.verify import cases as case_functions
from upg_theory.verify import cost, runner, suite
from upg_theory.verify.case import Case

#: a user's MDP as in the issue: S = 1000, A = 4, branching 3, gamma = 0.95 (S*A = 4000)
USER_SIZE = cost.MDPSize(S=1000, A=4, nnz=12_000, gamma=0.95)
BIG_SIZE = cost.MDPSize(S=4000, A=4, nnz=48_000, gamma=0.95)


def _convergence_case():
    return Case("convergence.user", "convergence", {"K": 30, "R": 4, "m": 4}, mdp="user")


def _no_work(monkeypatch):
    """Make every case function fail if it is called at all."""
    def boom(*args, **kwargs):
        raise AssertionError("a case ran during planning")
    monkeypatch.setattr(case_functions, "CASE_KINDS", {k: boom for k in case_functions.CASE_KINDS})


def test_cost_model_shrinks_a_case_that_would_exceed_its_budget_before_any_work(monkeypatch):
    _no_work(monkeypatch)
    budget = cost.Budget(seconds=10.0, bytes=2 << 30)
    case = _convergence_case()
    first = cost.estimate(case, USER_SIZE)
    assert first.seconds > budget.seconds
    planned = cost.plan([case], {"user": USER_SIZE}, budget)[0]
    assert not planned.refused and planned.shrunk is not None
    assert planned.estimate.seconds <= budget.seconds
    p = planned.case.params
    assert p["K"] < 30 or p["R"] < 4            # fewer iterations, then fewer runs
    assert p["shrunk"]["estimate_seconds"] == first.seconds
    note, = cost.shrink_notes([planned], budget)
    assert "convergence.user" in note and "shrunk" in note and "PG iterations 30 ->" in note


def test_cost_model_refuses_a_case_whose_smallest_form_exceeds_its_budget():
    budget = cost.Budget(seconds=1.0, bytes=2 << 30)
    case = Case("mse_budget.big", "mse_budget", {"mdp": "big", "budgets": [1e3, 1e6]}, mdp="big")
    planned = cost.plan_case(case, BIG_SIZE, budget)
    assert planned.refused and planned.case is case
    assert planned.estimate.seconds > budget.seconds          # its smallest form
    assert planned.first.seconds > planned.estimate.seconds   # the full one, larger
    note, = cost.shrink_notes([planned], budget)
    assert note.startswith("mse_budget.big: refused, not run: estimated about")


def test_a_case_over_its_memory_budget_is_refused_not_shrunk():
    case = _convergence_case()
    planned = cost.plan_case(case, USER_SIZE, cost.Budget(seconds=1e9, bytes=1 << 20))
    assert planned.refused and planned.shrunk is None


def test_runner_plans_before_any_case_runs_and_leaves_refused_cases_out(monkeypatch):
    _no_work(monkeypatch)
    m = random_mdp(1000, 4, gamma=0.95, branching=3, rng=0)
    mdps = {"user": suite.SuiteMDP("user", m, np.zeros((1000, 4)), "test MDP")}
    cases = [_convergence_case(), Case("smoothness.user", "smoothness", {"n_policies": 2}, mdp="user")]
    args = argparse.Namespace(quick=True, budget_seconds=1e-3)
    run, estimates, notes = runner.plan_cases(cases, mdps, args)
    assert run == []                                         # both refused at 1 ms
    assert set(estimates) == {"convergence.user", "smoothness.user"}
    assert len(notes) == 2 and all("refused" in n for n in notes)
    assert "## Cost model" in runner._cost_section(notes)


@pytest.mark.parametrize("quick", [True, False])
def test_cost_model_leaves_the_built_in_suite_unchanged(quick):
    mdps = suite.build_mdps(seed=0, quick=quick)
    cases = suite.build_cases(mdps, quick=quick)
    args = argparse.Namespace(quick=quick)
    run, _, notes = runner.plan_cases(cases, mdps, args)
    assert notes == [] and all(a is b for a, b in zip(run, cases)) and len(run) == len(cases)
    names, figure_notes = runner._figure_names(mdps, args)
    assert figure_notes == [] and "bias" in names and "tightness" in names
    assert runner._cost_section([]) == ""


def test_shrunk_case_says_so_in_its_result():
    mdps = suite.build_mdps(seed=0, quick=True)
    name = next(iter(mdps))
    note = {"budget_seconds": 1.0, "estimate_seconds": 2.0, "estimate_seconds_after": 0.5,
            "changes": {"n_policies": [2, 0]}}
    params = {"mdp": name, "n_policies": 0, "shrunk": note}
    result, _ = case_functions.execute("smoothness", params, suite.payload(mdps[name]),
                                       np.random.SeedSequence(0))
    assert result["shrunk"] == note


def test_estimates_grow_with_the_mdp_and_the_case_parameters():
    small = cost.MDPSize(S=100, A=4, nnz=1200, gamma=0.95)
    case = _convergence_case()
    assert cost.estimate(case, small).seconds < cost.estimate(case, USER_SIZE).seconds
    longer = Case(case.id, case.kind, {**case.params, "K": 60}, mdp="user")
    assert cost.estimate(case, USER_SIZE).seconds < cost.estimate(longer, USER_SIZE).seconds
    assert cost.figure_seconds("bias", small) < cost.figure_seconds("bias", USER_SIZE)


def test_cases_hold_a_large_sparse_kernel_as_csr_and_a_small_one_dense():
    big = random_mdp(2100, 1, gamma=0.9, branching=2, rng=0)
    payload = suite.payload(suite.SuiteMDP("big", big, np.zeros((2100, 1)), "test"))
    assert case_functions.from_payload(payload)[0].is_sparse
    mdps = suite.build_mdps(seed=0, quick=True)
    assert not case_functions.from_payload(suite.payload(next(iter(mdps.values()))))[0].is_sparse


def test_progress_names_a_long_case_and_its_estimate(capsys):
    bar = runner._Progress(3, "cases", quiet=False)
    est = {"long": cost.Estimate(12.0, 100 << 20), "short": cost.Estimate(0.1, 1 << 20)}
    start = runner._announcer(bar, est)
    start(Case("long", "smoothness"))
    start(Case("short", "smoothness"))
    err = capsys.readouterr().err
    assert "upg-theory: cases: starting long (about 12 CPU s, 105 MB estimated)" in err
    assert "short" not in err
