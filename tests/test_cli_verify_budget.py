"""``verify --budget SECONDS``: the per-case CPU budget of the cost model (upg_theory/verify/
cost.py); a case estimated above it is shrunk before anything runs, the default is unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from tabular_mdps import random_mdp, save_mdp
from upg_theory import cli
from upg_theory.verify import cost, runner, suite
from upg_theory.verify.case import Case


def _args(*extra):
    return cli.build_parser().parse_args(["verify", "--quick", *extra])


def test_budget_defaults_to_the_cost_models_budgets():
    assert _args().budget_seconds is None
    assert runner._budget(_args()) == cost.QUICK_BUDGET
    full = cli.build_parser().parse_args(["verify"])
    assert runner._budget(full) == cost.FULL_BUDGET


def test_a_small_budget_shrinks_a_case_before_any_work(monkeypatch):
    from upg_theory.verify import cases as case_functions

    def boom(*a, **k):
        raise AssertionError("a case ran during planning")

    monkeypatch.setattr(case_functions, "CASE_KINDS", {k: boom for k in case_functions.CASE_KINDS})
    m = random_mdp(200, 4, gamma=0.95, branching=3, rng=0)
    mdps = {"user": suite.SuiteMDP("user", m, np.zeros((200, 4)), "test MDP")}
    case = Case("convergence.user", "convergence", {"K": 30, "R": 4, "m": 4}, mdp="user")
    first = cost.estimate(case, cost.MDPSize.of(m)).seconds
    assert 5.0 < first < cost.QUICK_BUDGET.seconds         # fits the default, not 5 s
    run, _, notes = runner.plan_cases([case], mdps, _args())
    assert run == [case] and notes == []
    run, estimates, notes = runner.plan_cases([case], mdps, _args("--budget", "5"))
    shrunk, = run
    assert shrunk.params["shrunk"]["budget_seconds"] == 5.0
    assert shrunk.params["K"] < 30 or shrunk.params["R"] < 4
    assert estimates[case.id].seconds <= 5.0
    assert len(notes) == 1 and "budget 5 s; shrunk" in notes[0]


@pytest.mark.parametrize("text", ["0", "-1", "nan", "inf"])
def test_a_budget_that_is_not_a_positive_number_is_one_line_and_exit_2(capsys, tmp_path, text):
    out = tmp_path / "r"
    code = cli.main(["verify", "--quick", "--quiet", "--budget", text, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--budget" in err
    assert not out.exists()


def test_a_budget_no_estimator_case_fits_refuses_the_file_up_front(capsys, tmp_path):
    path = tmp_path / "m.npz"
    save_mdp(random_mdp(20, 2, gamma=0.9, rng=0), path)
    out = tmp_path / "r"
    code = cli.main(["verify", "--quick", "--quiet", "--budget", "1e-6", "--mdp", str(path),
                     "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "budget 1e-06 CPU s" in err and "m.npz" in err
    assert not out.exists()
