"""``verify --mdp`` hands the decision to the cost model (upg_theory/verify/cost.py): a large file
is planned case by case instead of refused by a dense fixed-horizon estimate, and only a file on
which no estimator case could run is refused up front, in one line, before any folder exists."""

from __future__ import annotations

import argparse

import pytest

import upg_theory.verify as verify_pkg
from tabular_mdps import random_mdp, save_mdp
from upg_theory import cli
from upg_theory.verify import cost
from upg_theory.verify import runner as runner_mod


def _run(capsys, argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _reached(monkeypatch):
    """Replace the run itself: record that verify got past its up-front checks."""
    calls = []
    monkeypatch.setattr(verify_pkg, "run_verify", lambda args: calls.append(args) or 0)
    return calls


def test_a_file_of_4000_states_and_4_actions_is_left_to_the_cost_model(monkeypatch):
    # the file, random_mdp(4000, 4, gamma=0.95, branching=3): read from its header only
    monkeypatch.setattr("tabular_mdps.io.peek_mdp", lambda path: (4000, 4, 0.95))
    memory, operations = cli._fixed_horizon_cost(4000, 4, 20)
    assert operations > cli.MAX_OPERATIONS            # what the previous up-front check refused
    for quick in (True, False):
        cli._check_verify_cost(["user.npz"], argparse.Namespace(quick=quick))  # does not raise


def test_verify_quick_mdp_is_not_refused_up_front_by_the_fixed_horizon_estimate(
        capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "MAX_OPERATIONS", 1.0)   # the old check would refuse any file
    monkeypatch.setattr(cli, "MAX_MEMORY_BYTES", 1)
    calls = _reached(monkeypatch)
    path = tmp_path / "m.npz"
    save_mdp(random_mdp(50, 4, gamma=0.95, branching=3, rng=0), path)
    code, _, err = _run(capsys, ["verify", "--quick", "--quiet", "--mdp", path,
                                 "--out", tmp_path / "r"])
    assert code == 0 and err == "" and len(calls) == 1


def test_a_file_no_estimator_case_could_handle_gets_one_line_and_exit_2_before_any_folder(
        capsys, tmp_path, monkeypatch):
    # 1 MB per case: below the two dense copies of P every case holds (16 S^2 A bytes = 1.3 MB)
    monkeypatch.setattr(cost, "QUICK_BUDGET", cost.Budget(30.0, 1 << 20))

    def never(*a, **k):
        raise AssertionError("verify started")

    monkeypatch.setattr(runner_mod, "make_executor", never)
    monkeypatch.setattr("tabular_mdps.load_mdp", never)      # refused before loading the file
    path = tmp_path / "m.npz"
    save_mdp(random_mdp(100, 4, gamma=0.95, branching=3, rng=0), path)
    out = tmp_path / "report"
    code, stdout, err = _run(capsys, ["verify", "--quick", "--quiet", "--mdp", path, "--out", out])
    assert code == 2 and stdout == "" and len(err.strip().splitlines()) == 1
    assert "m.npz" in err and "no estimator case" in err and "budget 30 CPU s" in err and "> " not in err
    assert not out.exists()


def test_check_mdp_does_not_run_the_default_horizon_estimate(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "MAX_OPERATIONS", 1.0)   # verify's old refusal would fire
    calls = []
    monkeypatch.setattr("upg_theory.check.run_check", lambda args: calls.append(args) or 0)
    path = tmp_path / "m.npz"
    save_mdp(random_mdp(20, 2, gamma=0.95, rng=0), path)
    code, _, err = _run(capsys, ["check", "mod:factory", "--mdp", path, "--out", tmp_path / "c"])
    assert code == 0 and err == "" and len(calls) == 1


def test_check_refuses_a_monte_carlo_of_a_billion_steps_per_trajectory(capsys, tmp_path):
    path = tmp_path / "long.npz"
    save_mdp(random_mdp(3, 2, gamma=1 - 1e-9, rng=0), path)
    code, _, err = _run(capsys, ["check", "mod:factory", "--mdp", path, "--out", tmp_path / "c"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "long.npz" in err and "transitions" in err
    assert not (tmp_path / "c").exists()
