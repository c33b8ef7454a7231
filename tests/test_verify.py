"""``upg-theory verify``: the main job end to end, reproducibility, --jobs, interrupt and resume."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from upg_theory.cli import main
from upg_theory.verify import INTERRUPT_AFTER_ENV
from upg_theory.verdicts import VERDICTS
from upg_theory.verify.suite import ESTIMATOR_CONFIGS

REPORT_FILES = ("REPORT.md", "results.json", "findings.json", "timings.json")

#: Environment variables that set BLAS / OpenMP thread counts.
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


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


def _verify_in_subprocess(out, jobs: int, threads: str | None):
    """``verify --quick --seed 7`` in a fresh interpreter; ``threads`` None = no thread variable."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    if threads is not None:
        env.update({"OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads,
                    "MKL_NUM_THREADS": threads})
    return subprocess.Popen([sys.executable, "-m", "upg_theory.cli", "verify", "--quick", "--quiet",
                             "--seed", "7", "--jobs", str(jobs), "--out", str(out)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def test_verify_results_are_identical_for_the_same_seed_any_jobs_and_any_blas_threads(quick_run,
                                                                                      tmp_path):
    """results.json is byte-identical for --jobs 1 / 2, with and without thread variables.

    The reference ran in this process, in whatever environment the tests run in; one run has no
    thread variable at all (a plain shell: BLAS picks a thread per core), one asks for two BLAS
    threads in the main process.
    """
    _, out = quick_run
    runs = {"jobs 2, no thread variables": _verify_in_subprocess(tmp_path / "plain", 2, None),
            "jobs 1, OPENBLAS_NUM_THREADS=2": _verify_in_subprocess(tmp_path / "threads", 1, "2")}
    folders = {"jobs 2, no thread variables": tmp_path / "plain",
               "jobs 1, OPENBLAS_NUM_THREADS=2": tmp_path / "threads"}
    for name, proc in runs.items():
        _, err = proc.communicate(timeout=1800)
        assert proc.returncode == 0, f"{name}: {err.decode()}"
    for name, folder in folders.items():
        assert (folder / "results.json").read_bytes() == (out / "results.json").read_bytes(), name


def test_cases_run_with_one_blas_thread_in_process(tmp_path, monkeypatch):
    """The pin that makes the bits independent of the environment is in force inside a case."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from upg_theory.verify import cases
    from upg_theory.verify.runner import Case, run_cases

    def threads(params, payload, seed):
        return {"threads": sorted({lib["num_threads"] for lib in threadpool_info()})}

    monkeypatch.setitem(cases.CASE_KINDS, "threads", threads)
    with threadpool_limits(limits=2):     # lift the test session's own one-thread limit
        res, _ = run_cases([Case("threads", "threads")], {}, seed=0, out=tmp_path)
    assert res["threads"]["threads"] in ([1], [])   # [] only if no BLAS is loaded at all


def test_verify_interrupt_then_resume_equals_an_uninterrupted_run(quick_run, tmp_path, monkeypatch,
                                                                   capsys):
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
    # a file of the user's own, and a case file of another run (the --resume cache)
    for stale in ("mdps/garnet_old.npz", "figures/fig99.png", "cases/estimator.gone.ugpomdp.json"):
        (out3 / stale).parent.mkdir(parents=True, exist_ok=True)
        (out3 / stale).write_text("{}")
    capsys.readouterr()
    assert main(["verify", "--quick", "--quiet", "--seed", "7", "--resume", "--out", str(out3)]) == 0
    assert (out3 / "results.json").read_bytes() == (out / "results.json").read_bytes()
    err = capsys.readouterr().err
    # files no run wrote are left in place and named; the resume cache keeps other cases, named
    assert (out3 / "mdps" / "garnet_old.npz").read_text() == "{}"
    assert (out3 / "figures" / "fig99.png").read_text() == "{}"
    assert "mdps/garnet_old.npz" in err and "figures/fig99.png" in err
    assert "estimator.gone.ugpomdp.json" in err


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


#: Case kinds that do not read the suite's MDPs (they audit the paper's formulas on their own
#: instances); a test about the MDPs given with --mdp can leave them out.
MDP_INDEPENDENT_KINDS = ("tightness", "stochastic_rewards", "proofs", "experiments")


def test_verify_runs_on_degenerate_mdps(tmp_path, monkeypatch):
    """Zero rewards (grad J = 0, L = 0) and a one-state one-action MDP are valid input, not errors."""
    from tabular_mdps import FiniteMDP, random_mdp, save_mdp
    from upg_theory.verify import suite

    real = suite.build_cases
    monkeypatch.setattr(suite, "build_cases", lambda *a, **k: [
        c for c in real(*a, **k) if c.kind not in MDP_INDEPENDENT_KINDS])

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


# ----------------------------------------------------------------------------- --resume validity
def _toy_cases(monkeypatch, calls):
    from upg_theory.verify import cases
    from upg_theory.verify.runner import Case

    def toy(params, payload, seed):
        calls.append(params["k"])
        return {"k": params["k"], "draw": float(np.random.default_rng(seed).random())}

    monkeypatch.setitem(cases.CASE_KINDS, "toy", toy)
    return [Case(f"toy.{k}", "toy", {"k": k}) for k in range(3)]


def test_resume_reuses_valid_case_files(tmp_path, monkeypatch):
    """Power check of the tests below: an untouched file is reused, not recomputed."""
    from upg_theory.verify.runner import run_cases

    calls: list = []
    cs = _toy_cases(monkeypatch, calls)
    first, _ = run_cases(cs, {}, seed=1, out=tmp_path)
    again, _ = run_cases(cs, {}, seed=1, out=tmp_path, resume=True)
    assert calls == [0, 1, 2] and again == first


def _bad_case_contents(path):
    doc = json.loads(path.read_text())
    edited = json.loads(path.read_text())
    edited["result"]["draw"] = 0.5
    return {
        "a list": b"[1, 2, 3]",
        "no result": json.dumps({"spec_hash": doc["spec_hash"], "id": doc["id"]}).encode(),
        "result null": json.dumps({**doc, "result": None}).encode(),
        "non-UTF-8": b"\xff\xfe\x00garbage\x80",
        "hand-edited": json.dumps(edited).encode(),
        "truncated": path.read_bytes()[:20],
        "400-digit number": b'{"spec_hash": ' + b"9" * 5000 + b"}",
        "endless": None,   # a link to /dev/zero
    }


@pytest.mark.parametrize("kind", ["a list", "no result", "result null", "non-UTF-8", "hand-edited",
                                  "truncated", "400-digit number", "endless"])
def test_resume_recomputes_an_invalid_case_file_with_a_note_naming_it(tmp_path, monkeypatch, capsys,
                                                                      kind):
    from upg_theory.verify.runner import run_cases

    calls: list = []
    cs = _toy_cases(monkeypatch, calls)
    first, _ = run_cases(cs, {}, seed=1, out=tmp_path)
    path = tmp_path / "cases" / "toy.1.json"
    content = _bad_case_contents(path)[kind]
    if content is None:
        if not os.path.exists("/dev/zero"):
            pytest.skip("no /dev/zero on this system: the endless-file case needs it")
        path.unlink()
        path.symlink_to("/dev/zero")
    else:
        path.write_bytes(content)
    capsys.readouterr()
    again, _ = run_cases(cs, {}, seed=1, out=tmp_path, resume=True)
    err = capsys.readouterr().err
    assert calls == [0, 1, 2, 1]          # only the damaged case ran again
    assert again == first                  # and gave the same result
    assert str(path) in err and "recomputing" in err
    assert json.loads(path.read_text())["result"] == first["toy.1"]   # the file is repaired


@pytest.mark.parametrize("what", ["code_fingerprint", "package_version"])
def test_resume_recomputes_everything_after_a_change_of_code_or_version(tmp_path, monkeypatch, capsys,
                                                                        what):
    from upg_theory.verify import case as case_mod
    from upg_theory.verify.runner import run_cases

    calls: list = []
    cs = _toy_cases(monkeypatch, calls)
    run_cases(cs, {}, seed=1, out=tmp_path)
    monkeypatch.setattr(case_mod, what, lambda: "changed")
    run_cases(cs, {}, seed=1, out=tmp_path, resume=True)
    assert calls == [0, 1, 2, 0, 1, 2]
    assert capsys.readouterr().err.count("another specification, seed, version or code") == 3


def test_the_source_fingerprint_changes_with_every_source_edit(tmp_path):
    from upg_theory.verify.case import code_fingerprint, source_fingerprint

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    base = source_fingerprint([pkg])
    (pkg / "a.py").write_text("x = 2\n")
    edited = source_fingerprint([pkg])
    (pkg / "sub" / "b.py").write_text("")
    added = source_fingerprint([pkg])
    (pkg / "notes.txt").write_text("not code")
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "a.py").write_text("cache")
    assert len({base, edited, added}) == 3
    assert source_fingerprint([pkg]) == added     # data files and caches do not count
    assert len(code_fingerprint()) == 16          # the installed packages have a fingerprint


# ----------------------------------------------------------------------------- layers
def _imports(path, package: str) -> set[str]:
    """Every module ``path`` imports (top-level and inside functions), resolved to full names."""
    import ast

    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}
    return out


def _modules():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    mods = {}
    for pkg in ("tabular_mdps", "upg_theory"):
        for path in (root / pkg).rglob("*.py"):
            rel = path.relative_to(root).with_suffix("")
            name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
            package = name if rel.name == "__init__" else ".".join(rel.parts[:-1])
            mods[name] = (path, package)
    return mods


APPLICATION = ("upg_theory.cli", "upg_theory.verify", "upg_theory.experiments", "upg_theory.check")


def _is_application(module: str) -> bool:
    """In the application layer (``upg_theory.check`` is; ``upg_theory.checks`` is library)."""
    return any(module == p or module.startswith(p + ".") for p in APPLICATION)


def test_the_library_never_imports_the_application_layer():
    mods = _modules()
    for name, (path, package) in mods.items():
        if _is_application(name):
            continue
        bad = {m for m in _imports(path, package) if _is_application(m)}
        assert not bad, f"{name} imports {bad}"
    # power check: upg_theory.checks is library, and importing the check command from it is caught
    assert not _is_application("upg_theory.checks.estimator_check")
    assert _is_application("upg_theory.check") and _is_application("upg_theory.verify.runner")


def test_the_verify_modules_have_no_import_cycle():
    """Imports inside functions count too: suite/runner/cases/case form a one-way chain."""
    mods = {n: v for n, v in _modules().items() if n.startswith("upg_theory.verify.")}
    graph = {n: {m for m in _imports(p, pkg) if m in mods and m != n} for n, (p, pkg) in mods.items()}

    def reaches(a, b, seen=()):
        return any(c == b or (c not in seen and reaches(c, b, seen + (c,))) for c in graph[a])

    cycles = [n for n in graph if reaches(n, n)]
    assert not cycles, {n: graph[n] for n in cycles}
    # power check of the detector: the old runner <-> suite pair is a cycle
    graph["upg_theory.verify.case"] = graph["upg_theory.verify.case"] | {"upg_theory.verify.runner"}
    assert reaches("upg_theory.verify.runner", "upg_theory.verify.runner")


def test_progress_is_one_line_per_stage_when_stderr_is_not_a_terminal(tmp_path, monkeypatch, capsys):
    from upg_theory.verify.runner import run_cases

    cs = _toy_cases(monkeypatch, [])
    run_cases(cs, {}, seed=1, out=tmp_path / "loud", quiet=False, desc="toy cases")
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "upg-theory: toy cases: 3 to run" and err[1].startswith("upg-theory: toy cases: done")
    run_cases(cs, {}, seed=1, out=tmp_path / "quiet", quiet=True)
    assert capsys.readouterr().err == ""


def test_a_temporary_file_left_by_a_killed_run_is_removed_by_the_next(tmp_path, monkeypatch):
    from upg_theory.verify.runner import run_cases

    cs = _toy_cases(monkeypatch, [])
    (tmp_path / "cases").mkdir()
    leftover = tmp_path / "cases" / ".toy.1.json.k3j9x.tmp"
    leftover.write_bytes(b'{"spec_hash": "12')
    other = tmp_path / "cases" / "notes.tmp"      # not a name the atomic writer makes: kept
    other.write_text("mine")
    run_cases(cs, {}, seed=1, out=tmp_path, resume=True)
    assert not leftover.exists() and other.exists()
