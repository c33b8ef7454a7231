"""Inputs the arithmetic cannot carry are refused, never answered with a wrong number.

Each test is a fault seen in use: gamma within 1e-16 of 1 gave a state visitation summing to 0.711
(exit 0), the LP raised a traceback for gamma = 1 - 1e-9 and for rewards of 1e18, and exceptions
other than ValueError / OSError printed tracebacks.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tabular_mdps import FiniteMDP, MDPValidationError, SoftmaxPolicy, evaluate, optimal_value
from tabular_mdps import random_mdp
from tabular_mdps.model import SOLVE_ERROR_MAX, gamma_condition
from tabular_mdps.optimal import LPSolverError
from upg_theory.cli import main

EPS = float(np.finfo(np.float64).eps)


def _json_mdp(path, gamma, scale=1.0, S=4, A=2):
    m = random_mdp(S, A, gamma=0.5, rng=3)
    path.write_text(json.dumps({"P": m.P.tolist(), "r": (scale * m.r).tolist(),
                                "rho": m.rho.tolist(), "gamma": gamma}))
    return path


@pytest.mark.parametrize("gamma", [0.9999999999999999, 1 - 1e-12, 1 - 1e-10])
def test_gamma_whose_solves_lose_six_digits_is_refused_naming_the_condition(gamma):
    m = random_mdp(3, 2, gamma=0.5, rng=0)
    with pytest.raises(MDPValidationError, match=r"too close to 1 .*condition number"):
        m.with_gamma(gamma)


def test_the_gamma_limit_is_the_stated_conditioning_bound():
    """Accepted exactly while (1 + gamma)/(1 - gamma) * eps <= SOLVE_ERROR_MAX."""
    m = random_mdp(3, 2, gamma=0.5, rng=0)
    limit = 1.0 - 2.0 * EPS / SOLVE_ERROR_MAX          # (1+g)/(1-g) eps = 1e-6 at ~ this gamma
    below, above = limit - 1e-12, limit + 1e-12        # 1e-12 >> the ulp of gamma (1.1e-16)
    assert gamma_condition(below) * EPS <= SOLVE_ERROR_MAX < gamma_condition(above) * EPS
    assert m.with_gamma(below).gamma == below
    with pytest.raises(MDPValidationError):
        m.with_gamma(above)
    assert m.with_gamma(1 - 1e-9).gamma == 1 - 1e-9     # the stated example of an accepted gamma


def test_the_largest_accepted_gamma_gives_a_visitation_that_sums_to_one():
    """The power check of the refusal: at the limit the solves still keep six digits."""
    g = 1.0 - 2.0 * EPS / SOLVE_ERROR_MAX - 1e-12
    mdp = random_mdp(6, 3, gamma=g, rng=2)
    ev = evaluate(mdp, SoftmaxPolicy(np.zeros((6, 3))))
    # relative error of the solve <= kappa eps = SOLVE_ERROR_MAX (up to a small constant of LU)
    assert abs(ev.state_visitation.sum() - 1.0) <= 10 * SOLVE_ERROR_MAX


def test_exact_with_gamma_one_ulp_below_one_exits_2_in_one_line(capsys, tmp_path):
    path = _json_mdp(tmp_path / "g.json", 0.9999999999999999)
    for method in ("pi", "lp"):
        code = main(["exact", "--mdp", str(path), "--optimal-method", method])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1 and "too close to 1" in err


@pytest.mark.parametrize("scale", [1e18, 1e60, 1e140])
def test_the_lp_solves_mdps_with_huge_rewards_as_policy_iteration_does(scale):
    """The LP used to fail ('Cannot unpack invalid solution') on rewards the model accepts."""
    mdp = random_mdp(6, 3, gamma=0.5, rng=1)
    mdp = mdp.with_rewards(mdp.r * scale)
    lp, pi = optimal_value(mdp, method="lp"), optimal_value(mdp, method="pi")
    # HiGHS's simplex on rewards scaled into [-1, 1] reaches ~1e-12 relative (as at scale 1)
    assert lp.J_star == pytest.approx(pi.J_star, rel=1e-9)


def test_the_lp_near_the_gamma_limit_agrees_with_policy_iteration_to_its_accuracy():
    mdp = random_mdp(6, 3, gamma=1 - 1e-9, rng=1)
    lp, pi = optimal_value(mdp, method="lp"), optimal_value(mdp, method="pi")
    # the LP's absolute feasibility tolerance (1e-7 in HiGHS) on occupancies that sum to 1
    assert lp.J_star == pytest.approx(pi.J_star, rel=1e-6)


def test_an_lp_solver_failure_is_one_line_naming_its_status(capsys, tmp_path, monkeypatch):
    import tabular_mdps.optimal as opt

    def fail(cp, problem, solver, gamma):
        raise LPSolverError(f"LP solver {solver} returned status 'unbounded'; policy iteration "
                            "(method='pi') computes J* by linear solves")

    monkeypatch.setattr(opt, "_solve_lp", fail)
    path = _json_mdp(tmp_path / "m.json", 0.9)
    code = main(["exact", "--mdp", str(path), "--optimal-method", "lp"])
    err = capsys.readouterr().err
    assert code == 1 and err.strip().splitlines() == [
        "upg-theory: error: LP solver HIGHS returned status 'unbounded'; policy iteration "
        "(method='pi') computes J* by linear solves"]


@pytest.mark.parametrize("exc", [RuntimeError("solver blew up\nsecond line"), MemoryError(),
                                 ArithmeticError("x"), KeyError("k")])
def test_every_exception_class_is_one_line_on_the_command_line(capsys, tmp_path, monkeypatch, exc):
    import upg_theory.cli as cli

    def boom(args):
        raise exc

    path = _json_mdp(tmp_path / "m.json", 0.9)
    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    for action in parser._subparsers._group_actions[0].choices.values():
        action.set_defaults(func=boom)
    code = main(["exact", "--mdp", str(path)])
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert code == (2 if isinstance(exc, MemoryError) else 1)
    assert err.startswith("upg-theory: ")
