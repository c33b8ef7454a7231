"""``upg-theory verify``: the main job end to end, reproducibility, --jobs, interrupt and resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from upg_theory.cli import main
from upg_theory.verify import INTERRUPT_AFTER_ENV
from upg_theory.verdicts import VERDICTS
from upg_theory.verify.suite import ESTIMATOR_CONFIGS

REPORT_FILES = ("REPORT.md", "results.json", "findings.json", "timings.json")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("verify") / "report"
    code = main(["verify", "--quick", "--quiet", "--seed", "7", "--out", str(out)])
    return code, out


def test_verify_quick_exits_0_and_writes_every_listed_file(quick_run):
    code, out = quick_run
    assert code == 0
    for name in REPORT_FILES:
        assert (out / name).stat().st_size > 0
    doc = json.loads((out / "results.json").read_text())
    json.loads((out / "findings.json").read_text())
    figures = doc["meta"]["figures"]
    assert figures and all((out / "figures" / f).stat().st_size > 0 for f in figures)
    for name in doc["meta"]["mdps"]:
        assert (out / "mdps" / f"{name}.npz").exists()
    assert set(doc["cases"]) == set(doc["meta"]["cases"])
    report = (out / "REPORT.md").read_text()
    assert report.index("## Summary") < report.index("## MDPs of the suite")
    for f in figures:
        if f.endswith(".png"):
            assert f"figures/{f}" in report


def test_verify_summary_has_a_verdict_for_every_estimator(quick_run):
    _, out = quick_run
    summary = json.loads((out / "results.json").read_text())["summary"]
    by_id = {row["id"]: row for row in summary}
    for label, _, _ in ESTIMATOR_CONFIGS:
        row = by_id[f"unbiased.{label}"]
        assert row["verdict"] in VERDICTS  # the graded vocabulary of upg_theory.verdicts
        assert row["consistent"]
    # the unbiased estimators are unbiased, the truncated ones are not (Lemmas 1-2 vs eqs. 6-8)
    for label in ("ugpomdp", "alpha_ugpomdp_0.5", "qpgt", "alpha_qpgt_0.25", "rpg", "gpomdp"):
        assert by_id[f"unbiased.{label}"]["verdict"] == "holds"


def test_verify_results_are_identical_for_the_same_seed_and_any_jobs(quick_run, tmp_path):
    _, out = quick_run
    out2 = tmp_path / "again"
    assert main(["verify", "--quick", "--quiet", "--seed", "7", "--jobs", "2", "--out", str(out2)]) == 0
    assert (out2 / "results.json").read_bytes() == (out / "results.json").read_bytes()


def test_verify_interrupt_then_resume_equals_an_uninterrupted_run(quick_run, tmp_path, monkeypatch):
    _, out = quick_run
    out3 = tmp_path / "interrupted"
    monkeypatch.setenv(INTERRUPT_AFTER_ENV, "5")
    assert main(["verify", "--quick", "--quiet", "--seed", "7", "--out", str(out3)]) == 130
    assert not (out3 / "results.json").exists()
    finished = sorted((out3 / "cases").glob("*.json"))
    assert len(finished) == 5
    for f in finished:  # every file left behind is complete
        json.loads(f.read_text())
    assert not list(out3.rglob("*.tmp"))
    monkeypatch.delenv(INTERRUPT_AFTER_ENV)
    assert main(["verify", "--quick", "--quiet", "--seed", "7", "--resume", "--out", str(out3)]) == 0
    assert (out3 / "results.json").read_bytes() == (out / "results.json").read_bytes()


def test_verify_different_seeds_give_different_monte_carlo(quick_run, tmp_path):
    """A power check of the reproducibility test above: the seed really reaches the samplers."""
    from upg_theory.verify.runner import run_cases
    from upg_theory.verify.suite import build_cases, build_mdps, payload

    mdps = build_mdps(seed=7, quick=True)
    cases = [c for c in build_cases(mdps, quick=True) if c.kind == "estimator"][:1]
    pay = {n: payload(m) for n, m in mdps.items()}
    a, _ = run_cases(cases, pay, seed=7, out=tmp_path / "a")
    b, _ = run_cases(cases, pay, seed=8, out=tmp_path / "b")
    cid = cases[0].id
    assert a[cid]["exact"] == b[cid]["exact"]
    assert not np.array_equal(a[cid]["mc"]["mean"], b[cid]["mc"]["mean"])


def test_verify_cases_on_a_dask_cluster_equal_the_serial_results(tmp_path):
    """The runner's Executor interface carries over to Dask distributed unchanged."""
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")
    from upg_theory.verify.runner import run_cases
    from upg_theory.verify.suite import build_cases, build_mdps, payload

    mdps = build_mdps(seed=3, quick=True)
    cases = [c for c in build_cases(mdps, quick=True) if c.kind in ("estimator", "smoothness")][:4]
    pay = {n: payload(m) for n, m in mdps.items()}
    serial, _ = run_cases(cases, pay, seed=3, out=tmp_path / "serial")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        remote, _ = run_cases(cases, pay, seed=3, out=tmp_path / "dask",
                              scheduler=cluster.scheduler_address)
    assert remote == serial


def test_verify_runs_on_degenerate_mdps(tmp_path):
    """Zero rewards (grad J = 0, L = 0) and a one-state one-action MDP are valid input, not errors."""
    from tabular_mdps import FiniteMDP, random_mdp, save_mdp

    m = random_mdp(3, 2, gamma=0.9, rng=0)
    save_mdp(FiniteMDP(m.P, np.zeros((3, 2)), m.rho, 0.9), tmp_path / "zero.npz")
    save_mdp(FiniteMDP(np.ones((1, 1, 1)), np.ones((1, 1)), np.ones(1), 0.5), tmp_path / "one.npz")
    out = tmp_path / "report"
    assert main(["verify", "--quick", "--quiet", "--out", str(out), "--mdp",
                 str(tmp_path / "zero.npz"), str(tmp_path / "one.npz")]) == 0
    summary = {r["id"]: r for r in json.loads((out / "results.json").read_text())["summary"]}
    assert summary["corollary2.eq20"]["verdict"] == "not_checkable"   # L = 0: eq. (20) is trivial
    assert summary["unbiased.gpomdp"]["verdict"] == "not_checkable"   # no gradient, so no bias to see
    assert summary["unbiased.ugpomdp"]["verdict"] == "holds"


def test_a_failing_case_is_an_internal_error_with_exit_1(tmp_path, monkeypatch, capsys):
    """A bug inside a case is not bad input: exit 1, one line, the other cases' files kept."""
    from upg_theory.verify import cases

    def broken(params, payload, seed):
        raise ValueError("deliberately broken case")

    monkeypatch.setitem(cases.CASE_KINDS, "smoothness", broken)
    out = tmp_path / "report"
    code = main(["verify", "--quick", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and "smoothness" in err and "Traceback" not in err
    assert not (out / "results.json").exists()
    assert list((out / "cases").glob("estimator.*.json"))
