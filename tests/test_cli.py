"""The everyday subcommands (exact, moments, sample, proofs) and their handling of bad input.

Every bad input must give exit code 2, exactly one line on stderr naming the problem, no
traceback, and no file written.
"""

from __future__ import annotations

import json
import pickle
import re

import numpy as np
import pytest

from tabular_mdps import SoftmaxPolicy, policy_gradient, random_mdp, save_mdp
from upg_theory.cli import main


@pytest.fixture(scope="module")
def mdp_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("mdp") / "m.npz"
    save_mdp(random_mdp(3, 2, gamma=0.8, rng=1), path)
    return path


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _assert_one_line_error(code, err, *needles):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]


def test_exact_json_reports_the_exact_gradient(capsys, mdp_file):
    code, out, _ = _run(capsys, ["exact", "--mdp", mdp_file, "--json"])
    assert code == 0
    doc = json.loads(out)
    from tabular_mdps import load_mdp

    mdp = load_mdp(mdp_file)
    grad = policy_gradient(mdp, SoftmaxPolicy(np.zeros((3, 2))))
    # the CLI prints floats with repr precision: the round trip is exact up to the last bit
    assert np.allclose(doc["grad_J"], grad, rtol=0, atol=1e-15)
    assert doc["J"] <= doc["J_star"] + 1e-9  # J* is an LP optimum, accurate to ~1e-10


def test_moments_json_shows_ugpomdp_is_unbiased(capsys, mdp_file):
    code, out, _ = _run(capsys, ["moments", "--mdp", mdp_file, "--estimator", "ugpomdp", "--json"])
    assert code == 0
    doc = json.loads(out)
    # exact moments come from linear solves with condition ~1/(1-gamma) = 5: rounding only
    assert doc["bias_norm"] < 1e-12
    assert doc["second_moment"] >= doc["variance"] >= 0


def test_sample_is_reproducible_from_its_seed(capsys, mdp_file):
    argv = ["sample", "--mdp", mdp_file, "--estimator", "rpg", "--n", "2000", "--seed", "3", "--json"]
    code1, out1, _ = _run(capsys, argv)
    code2, out2, _ = _run(capsys, argv)
    assert code1 == code2 == 0
    assert out1 == out2


def test_theta_file_changes_the_policy(capsys, mdp_file, tmp_path):
    theta = np.arange(6.0).reshape(3, 2)
    np.save(tmp_path / "theta.npy", theta)
    code, out, _ = _run(capsys, ["exact", "--mdp", mdp_file, "--theta", tmp_path / "theta.npy", "--json",
                                 "--optimal-method", "pi"])
    assert code == 0
    from tabular_mdps import load_mdp

    grad = policy_gradient(load_mdp(mdp_file), SoftmaxPolicy(theta))
    assert np.allclose(json.loads(out)["grad_J"], grad, rtol=0, atol=1e-15)  # repr round trip


# ----------------------------------------------------------------------------- bad input
def _bad_files(tmp_path):
    """A malformed MDP file of each kind, with a word the error message must contain."""
    mdp = random_mdp(3, 2, gamma=0.5, rng=0)
    P, r, rho = np.array(mdp.P), np.array(mdp.r), np.array(mdp.rho)
    files = {}
    np.savez(tmp_path / "shape.npz", P=P[:, :, :2], r=r, rho=rho, gamma=0.5)
    files["bad shape"] = (tmp_path / "shape.npz", "P")
    Pn = P.copy()
    Pn[1, 0, 2] = np.nan
    np.savez(tmp_path / "nan.npz", P=Pn, r=r, rho=rho, gamma=0.5)
    files["NaN"] = (tmp_path / "nan.npz", "P[1, 0, 2]")
    Ps = P.copy()
    Ps[2, 1] *= 0.97
    np.savez(tmp_path / "rows.npz", P=Ps, r=r, rho=rho, gamma=0.5)
    files["rows not summing to 1"] = (tmp_path / "rows.npz", "P[2, 1, :] sums to")
    np.savez(tmp_path / "pickle.npz", P=np.array([{"evil": 1}], dtype=object), r=r, rho=rho, gamma=0.5)
    files["pickle inside"] = (tmp_path / "pickle.npz", "pickle.npz")
    good = tmp_path / "good.npz"
    save_mdp(mdp, good)
    (tmp_path / "trunc.npz").write_bytes(good.read_bytes()[:100])
    files["truncated"] = (tmp_path / "trunc.npz", "trunc.npz")
    (tmp_path / "keys.json").write_text(json.dumps({"P": P.tolist(), "reward": r.tolist(),
                                                    "rho": rho.tolist(), "gamma": 0.5}))
    files["wrong JSON keys"] = (tmp_path / "keys.json", "r")
    (tmp_path / "gamma.json").write_text(json.dumps({"P": P.tolist(), "r": r.tolist(),
                                                     "rho": rho.tolist(), "gamma": 1.0}))
    files["gamma >= 1"] = (tmp_path / "gamma.json", "gamma")
    (tmp_path / "raw.pkl").write_bytes(pickle.dumps({"P": P}))
    files["not an MDP file"] = (tmp_path / "raw.pkl", "raw.pkl")
    return files


BAD_KINDS = ["bad shape", "NaN", "rows not summing to 1", "pickle inside", "truncated",
             "wrong JSON keys", "gamma >= 1", "not an MDP file"]


@pytest.mark.parametrize("kind", BAD_KINDS)
@pytest.mark.parametrize("command", ["exact", "moments", "verify"])
def test_malformed_mdp_file_gives_one_line_and_exit_2(capsys, tmp_path, kind, command):
    path, needle = _bad_files(tmp_path)[kind]
    out_dir = tmp_path / "report"
    if command == "exact":
        argv = ["exact", "--mdp", path]
    elif command == "moments":
        argv = ["moments", "--mdp", path, "--estimator", "ugpomdp"]
    else:
        argv = ["verify", "--quick", "--quiet", "--mdp", path, "--out", out_dir]
    code, out, err = _run(capsys, argv)
    _assert_one_line_error(code, err, needle)
    assert not out_dir.exists()  # nothing half-written


@pytest.mark.parametrize("argv, needle", [
    (["--estimator", "gpomdpp"], "gpomdpp"),
    (["--estimator", "alpha_ugpomdp", "--alpha", "1.0"], "alpha"),
    (["--estimator", "alpha_qpgt", "--alpha", "-0.1"], "alpha"),
    (["--estimator", "gpomdp", "--horizon", "0"], "horizon"),
])
def test_bad_estimator_options_give_one_line_and_exit_2(capsys, mdp_file, argv, needle):
    for cmd in (["moments"], ["sample", "--n", "10"]):
        code, _, err = _run(capsys, cmd + ["--mdp", mdp_file] + argv)
        _assert_one_line_error(code, err, needle)


def test_unwritable_proofs_output_gives_one_line_and_exit_2(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = _run(capsys, ["proofs", "--json", blocker / "sub" / "f.json"])
    _assert_one_line_error(code, err, "not writable")


def test_usage_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["moments", "--estimator", "ugpomdp"])  # --mdp missing
    assert exc.value.code == 2
    _, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "--mdp" in err


# ----------------------------------------------------------------------------- help and defaults
def _subparsers():
    import argparse

    from upg_theory.cli import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices


COMMANDS = sorted(_subparsers())


def test_every_command_is_in_the_parametrised_help_tests():
    assert {"verify", "figures", "proofs", "exact", "moments", "sample", "experiments"} <= set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_shows_the_default_of_every_option(command):
    """Each optional option says its default: the value itself, or what happens without it."""
    import argparse

    sub = _subparsers()[command]
    text = " ".join(sub.format_help().split())
    for action in sub._actions:
        if isinstance(action, argparse._HelpAction) or action.required:
            continue
        helptext = " ".join(sub.formatter_class("x")._get_help_string(action).split())
        assert "default" in helptext, f"{command} {action.option_strings}: {helptext!r}"
        if action.default not in (None, False) and "%(default)" in helptext:
            shown = " ".join(str(helptext % {"default": action.default}).split())
            assert shown in text, shown
    # the printed help really has the values (not only the format strings)
    if command == "sample":
        assert "(default: 100000)" in text and "(default: 0)" in text
    if command == "verify":
        assert "(default: 1)" in text   # --jobs


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_help_starts_with_a_one_line_description(command, monkeypatch):
    from upg_theory.cli import build_parser

    monkeypatch.setenv("COLUMNS", "100")               # argparse wraps at the terminal's width
    sub = _subparsers()[command]
    assert sub.description and "\n" not in sub.description and len(sub.description) <= 76
    lines = [x for x in sub.format_help().splitlines() if x.strip()]
    usage_end = next(i for i, x in enumerate(lines) if not x.startswith(("usage:", " ")))
    assert lines[usage_end] == sub.description        # right after the usage, on one line
    listing = " ".join(build_parser().format_help().split())
    assert f"{command} {sub.description}" in listing   # the same line in `upg-theory --help`


def test_version_prints_the_package_version(capsys):
    import upg_theory

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"upg-theory {upg_theory.__version__}"


def test_plain_upg_theory_prints_its_usage_and_the_commands(capsys):
    code = main([])
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    assert out.startswith("usage: upg-theory")
    for command in COMMANDS:
        assert f"    {command}" in out


def _readme_command_rows() -> dict:
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    table = text[text.index("## Command line"):]
    rows = {}
    for line in table.splitlines():
        if line.startswith("| `upg-theory "):
            usage = line.split("`")[1]
            name = usage.split()[1]
            rows.setdefault(name, "")
            rows[name] += " " + line
        elif rows and not line.startswith("|"):
            break
    return rows


@pytest.mark.parametrize("command", COMMANDS)
def test_the_readme_command_table_lists_every_option(command):
    import argparse

    rows = _readme_command_rows()
    assert command in rows, f"the README's command table has no row for {command}"
    sub = _subparsers()[command]
    for action in sub._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if not action.option_strings:    # a positional argument: its metavar is in the row
            assert action.metavar in rows[command], f"README's row of {command} misses {action.metavar}"
            continue
        long = max(action.option_strings, key=len)
        assert re.search(re.escape(long) + r"(?![\w-])", rows[command]), \
            f"README's row of {command} misses {long}"


def test_the_readme_command_table_lists_the_version_option():
    assert "--version" in _readme_command_rows()["--version"]


def test_moments_horizon_accepts_1e9_and_refuses_it_with_its_memory_estimate(capsys, mdp_file):
    code, _, err = _run(capsys, ["moments", "--mdp", mdp_file, "--estimator", "gpomdp",
                                 "--horizon", "1e9"])
    _assert_one_line_error(code, err, "--horizon 1000000000", "GB")
    code, out, _ = _run(capsys, ["moments", "--mdp", mdp_file, "--estimator", "gpomdp",
                                 "--horizon", "1e1", "--json"])
    assert code == 0 and json.loads(out)["params"]["horizon"] == 10
    with pytest.raises(SystemExit) as exc:
        main(["moments", "--mdp", str(mdp_file), "--estimator", "gpomdp", "--horizon", "2.5"])
    assert exc.value.code == 2


@pytest.mark.parametrize("extra", [[], ["--mutants"]])
def test_proofs_prefix_that_matches_no_check_is_refused(capsys, monkeypatch, extra):
    import proofs_check
    import proofs_check.mutants

    def never(*a, **k):
        raise AssertionError("the audit ran for a prefix that selects nothing")

    monkeypatch.setattr(proofs_check, "run_all", never)
    monkeypatch.setattr(proofs_check.mutants, "run_mutants", never)
    code, out, err = _run(capsys, ["proofs", "--prefix", "nosuch"] + extra)
    _assert_one_line_error(code, err, "--prefix 'nosuch'", "matches no", "theorem8.")
    assert out == ""


def test_proofs_mutants_prefix_of_toolkit_checks_only_is_refused(capsys, monkeypatch):
    """--mutants scores paper-claim checks only: a prefix of toolkit checks selects none."""
    import proofs_check.mutants

    monkeypatch.setattr(proofs_check.mutants, "run_mutants",
                        lambda *a, **k: pytest.fail("mutants ran"))
    code, _, err = _run(capsys, ["proofs", "--mutants", "--prefix", "bounds_agreement"])
    _assert_one_line_error(code, err, "paper-claim check")


def test_proofs_prefix_of_a_real_check_runs_those_checks(capsys, monkeypatch):
    import proofs_check
    from proofs_check.audit import all_checks

    first = all_checks()[0][0].id
    seen = []
    monkeypatch.setattr(proofs_check, "run_all", lambda prefix=None: seen.append(prefix) or [])
    monkeypatch.setattr(proofs_check, "format_table", lambda findings: "table")
    code, out, _ = _run(capsys, ["proofs", "--prefix", first])
    assert code == 0 and seen == [first] and out.strip() == "table"


def test_moments_gpomdp_prints_the_horizon_it_used(capsys, mdp_file):
    from upg_theory.estimators import default_horizon

    H = default_horizon(0.8)   # the fixture's gamma; round(1/(1-0.8)) = 5
    code, out, _ = _run(capsys, ["moments", "--mdp", mdp_file, "--estimator", "gpomdp"])
    assert code == 0
    assert f"'horizon': {H}" in out and "None" not in out and "default" in out
    code, out, _ = _run(capsys, ["moments", "--mdp", mdp_file, "--estimator", "gpomdp", "--json"])
    assert json.loads(out)["params"]["horizon"] == H
    code, out, _ = _run(capsys, ["moments", "--mdp", mdp_file, "--estimator", "gpomdp", "--horizon", "3"])
    assert "'horizon': 3" in out and "default" not in out


@pytest.mark.parametrize("command", [["moments"], ["sample", "--n", "100"]])
def test_alpha_default_is_said_not_silent(capsys, mdp_file, command):
    base = command + ["--mdp", mdp_file, "--estimator", "alpha_ugpomdp"]
    code, out, _ = _run(capsys, base)
    assert code == 0 and "alpha 0.5 is the default" in out
    code, out, _ = _run(capsys, base + ["--alpha", "0.25"])
    assert code == 0 and "'alpha': 0.25" in out and "default" not in out


@pytest.mark.parametrize("command", ["exact", "figures"])
def test_every_command_runs_with_one_blas_thread_in_every_loaded_blas(monkeypatch, command):
    """Reproducibility and no oversubscription: the CLI pins numpy's and scipy's BLAS to one thread
    for the command's whole run, whatever the environment (the test session's own pin is lifted)."""
    from threadpoolctl import threadpool_info, threadpool_limits

    import upg_theory.cli as cli

    seen = []

    def record(args):
        seen.extend((i["filepath"], i["num_threads"]) for i in threadpool_info()
                    if i["user_api"] == "blas")
        return 0

    monkeypatch.setattr(cli, f"_cmd_{command}", record)
    argv = {"exact": ["exact", "--mdp", "unread.npz"], "figures": ["figures", "--list"]}[command]
    with threadpool_limits(limits=2):
        assert cli.main(argv) == 0
    assert seen and {n for _, n in seen} == {1}, seen
    assert len({p for p, _ in seen}) >= 2  # numpy's and scipy's OpenBLAS are both reached


def test_proofs_command_is_symbolic_and_never_loads_scipy():
    """``proofs`` skips the scipy import the BLAS pin needs for the numeric commands (a third of its
    start-up); the audit itself never reaches scipy, so nothing numeric runs unpinned."""
    import subprocess
    import sys

    child = ("import sys, upg_theory.cli as cli; rc = cli.main(['proofs', '--prefix', 'lemma2.pmf']); "
             "print(rc, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, check=True).stdout
    assert out.split()[-2:] == ["0", "False"], out
