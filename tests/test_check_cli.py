"""``upg-theory check MODULE:FACTORY``, ``verify --theta`` and ``moments --bound``."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from tabular_mdps import SoftmaxPolicy, load_mdp, random_mdp, save_mdp
from upg_theory.cli import main
from upg_theory.testing import nu_bound

MODULE = textwrap.dedent('''
    from tabular_mdps import evaluate
    from upg_theory.estimators import TrajectoryEstimator
    from upg_theory.exact_moments import rule_moments
    from upg_theory.sampling import GeometricHorizon, TrajectoryRule


    def ugpomdp_v():
        est = TrajectoryEstimator("ugpomdp_v", lambda mdp: TrajectoryRule(
            "tail", 1.0, GeometricHorizon(1 - mdp.gamma),
            baseline=lambda mdp, pol: evaluate(mdp, pol).V), unbiased=True)
        est.nu_family = ("ugpomdp", None)
        return est


    def double_discount():
        return TrajectoryEstimator("double", lambda mdp: TrajectoryRule(
            "tail", mdp.gamma, GeometricHorizon(1 - mdp.gamma)), unbiased=True)


    def lying_moments():
        """Samples UGPOMDP but claims the moments of a 0.9-gamma horizon: only Monte Carlo sees it."""
        return TrajectoryEstimator(
            "lying", lambda mdp: TrajectoryRule("tail", 1.0, GeometricHorizon(1 - mdp.gamma)),
            lambda mdp, pol: rule_moments(mdp, pol, TrajectoryRule(
                "tail", 1.0, GeometricHorizon(1 - 0.9 * mdp.gamma))))


    def not_an_estimator():
        return 42
''')


@pytest.fixture()
def module(tmp_path):
    path = tmp_path / "mine.py"
    path.write_text(MODULE)
    return path


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_check_passes_ugpomdp_with_a_state_baseline_from_a_module_file(module, tmp_path, capsys):
    code, out, _ = _run(capsys, ["check", f"{module}:ugpomdp_v", "--out", tmp_path / "r"])
    assert code == 0, out
    doc = json.loads((tmp_path / "r" / "results.json").read_text())
    assert len(doc["cases"]) == 3 and all(not c["failures"] for c in doc["cases"])
    assert all(0 < c["bound"]["ratio"] < 1 for c in doc["cases"])        # eq. (29) declared
    assert "holds" in (tmp_path / "r" / "REPORT.md").read_text()


@pytest.mark.parametrize("factory, why", [("double_discount", "declared unbiased"),
                                          ("lying_moments", "Monte Carlo disagrees")])
def test_check_exits_1_when_a_check_fails(module, tmp_path, capsys, factory, why):
    code, out, _ = _run(capsys, ["check", f"{module}:{factory}", "--out", tmp_path / "r"])
    assert code == 1 and why in out


@pytest.mark.parametrize("spec, needle", [
    ("nosuch_module_xyz:f", "cannot import 'nosuch_module_xyz': ModuleNotFoundError"),
    ("{module}:missing", "has no name 'missing'"),
    ("{module}:not_an_estimator", "expected an estimator"),
    ("{module}", "expected MODULE:FACTORY"),
    ("{broken}:f", "cannot import"),
])
def test_check_bad_input_is_one_line_and_exit_2(module, tmp_path, capsys, spec, needle):
    broken = tmp_path / "broken.py"
    broken.write_text("def f(:\n")
    code, _, err = _run(capsys, ["check", spec.format(module=module, broken=broken),
                                 "--out", tmp_path / "r"])
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "r").exists()


def test_check_on_a_given_mdp_with_given_logits(module, tmp_path, capsys):
    mdp = random_mdp(3, 2, gamma=0.8, rng=4)
    save_mdp(mdp, tmp_path / "m.npz")
    theta = np.random.default_rng(0).standard_normal((3, 2))
    np.save(tmp_path / "t.npy", theta)
    code, out, _ = _run(capsys, ["check", f"{module}:ugpomdp_v", "--mdp", tmp_path / "m.npz",
                                 "--theta", tmp_path / "t.npy", "--out", tmp_path / "r"])
    assert code == 0, out
    case = json.loads((tmp_path / "r" / "results.json").read_text())["cases"][0]
    pol = SoftmaxPolicy(theta)
    assert case["bound"]["nu"] == pytest.approx(nu_bound("ugpomdp", load_mdp(tmp_path / "m.npz"),
                                                         pol), rel=1e-15)


@pytest.mark.parametrize("command", ["verify", "check"])
def test_theta_without_mdp_is_refused(module, tmp_path, capsys, command):
    np.save(tmp_path / "t.npy", np.zeros((3, 2)))
    argv = [command] + ([f"{module}:ugpomdp_v"] if command == "check" else ["--quick"])
    code, _, err = _run(capsys, argv + ["--theta", tmp_path / "t.npy", "--out", tmp_path / "r"])
    assert code == 2 and "--theta needs --mdp" in err
    assert not (tmp_path / "r").exists()


def test_verify_theta_sets_the_logits_of_the_mdp_files(tmp_path):
    from upg_theory.verify.suite import build_mdps

    save_mdp(random_mdp(3, 2, gamma=0.8, rng=4), tmp_path / "m.npz")
    theta = np.arange(6.0).reshape(3, 2)
    np.save(tmp_path / "t.npy", theta)
    got = build_mdps(seed=0, files=[str(tmp_path / "m.npz")], theta=str(tmp_path / "t.npy"))
    (s,) = got.values()
    assert np.array_equal(s.theta, theta) and "logits from" in s.description
    np.save(tmp_path / "bad.npy", np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        build_mdps(seed=0, files=[str(tmp_path / "m.npz")], theta=str(tmp_path / "bad.npy"))


def test_moments_bound_prints_nu_and_the_ratio(tmp_path, capsys):
    mdp = random_mdp(4, 2, gamma=0.9, rng=0)
    save_mdp(mdp, tmp_path / "m.npz")
    code, out, _ = _run(capsys, ["moments", "--mdp", tmp_path / "m.npz", "--estimator", "rpg",
                                 "--bound", "--json"])
    doc = json.loads(out)
    nu = nu_bound("rpg", mdp, SoftmaxPolicy(np.zeros((4, 2))))
    assert code == 0 and doc["bound"]["nu"] == pytest.approx(nu, rel=1e-15)
    assert doc["bound"]["ratio"] == pytest.approx(doc["second_moment"] / nu, rel=1e-15)
    code, out, _ = _run(capsys, ["moments", "--mdp", tmp_path / "m.npz", "--estimator", "gpomdp",
                                 "--bound"])
    assert code == 0 and "nu (eq. 29)      : none" in out


def test_check_runs_the_module_file_the_readme_shows(tmp_path, capsys):
    """The README's `cat > mine.py <<'PY' ... PY` block, written out and checked as printed."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    body = re.search(r"cat > mine\.py <<'PY'\n(.*?)\nPY\n", readme, flags=re.S).group(1)
    (tmp_path / "mine.py").write_text(body + "\n")
    code, out, _ = _run(capsys, ["check", f"{tmp_path / 'mine.py'}:ugpomdp_v",
                                 "--out", tmp_path / "r"])
    assert code == 0, out
    assert "3 of 3 MDPs hold" in out


@pytest.mark.parametrize("name", ["results.json", "REPORT.md"])
def test_check_never_overwrites_a_file_it_did_not_write(module, tmp_path, capsys, name):
    out = tmp_path / "mine"
    out.mkdir()
    (out / name).write_text("my own notes\n")
    code, _, err = _run(capsys, ["check", f"{module}:ugpomdp_v", "--out", out])
    assert code == 2 and "was not written by upg-theory check" in err
    assert (out / name).read_text() == "my own notes\n"
    # a report of an earlier check in the same folder is its own: rewritten without complaint
    (out / name).unlink()
    assert _run(capsys, ["check", f"{module}:ugpomdp_v", "--out", out])[0] == 0
    assert _run(capsys, ["check", f"{module}:ugpomdp_v", "--out", out])[0] == 0
