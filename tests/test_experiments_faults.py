"""Faults of the experiments' runner: stale run files after a code or version change, --jobs
beyond the cores, temporary files of killed runs, workers left alive by SIGTERM / SIGKILL."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tabular_mdps import random_mdp
from upg_theory.experiments import ESTIMATORS, ExperimentMDP, Protocol, execution, run_experiments
from upg_theory.verify import case as verify_case


def _tiny():
    labels = ("gpomdp_H", "ugpomdp")
    proto = Protocol(iterations=3, batch_size=2, runs=6, gammas=(0.9,), grid=5,
                     estimators=tuple(e for e in ESTIMATORS if e.label in labels))
    mdp = ExperimentMDP("tiny", random_mdp(3, 2, gamma=0.9, rng=np.random.default_rng(7)), "tiny")
    return proto, [mdp]


def _run(out):
    proto, mdps = _tiny()
    return run_experiments(out, seed=1, protocol=proto, mdps=mdps, quiet=True, figures=False)


@pytest.mark.parametrize("what", ["code_fingerprint", "package_version"])
def test_a_rerun_after_a_code_or_version_change_reuses_no_run(tmp_path, monkeypatch, what):
    first = _run(tmp_path)
    assert first["counts"] == {"computed": 12, "reused": 0}
    assert _run(tmp_path)["counts"] == {"computed": 0, "reused": 12}   # unchanged code: resume
    # the same key function verify's cases use; a different value stands for an edited source
    # file (or another installed version)
    monkeypatch.setattr(verify_case, what, lambda: "changed")
    assert _run(tmp_path)["counts"] == {"computed": 12, "reused": 0}


def test_jobs_1000_starts_no_more_workers_than_the_usable_cores(tmp_path, monkeypatch):
    from upg_theory.verify import executors

    asked = []

    def recording(jobs=1, scheduler=None):
        asked.append(jobs)
        return executors.SerialExecutor()

    monkeypatch.setattr(executors, "make_executor", recording)
    monkeypatch.setattr(execution, "usable_cores", lambda: 2)
    proto, mdps = _tiny()
    s = run_experiments(tmp_path, seed=1, jobs=1000, protocol=proto, mdps=mdps, quiet=True,
                        figures=False)
    # one pool per round of step-size tuning runs (the grid, then its extensions), one for the
    # evaluation runs: every one capped
    assert len(asked) >= 2 and set(asked) == {2} and s["counts"]["computed"] == 12


def test_a_rerun_sweeps_the_temporary_file_of_a_run_killed_mid_write(tmp_path):
    _run(tmp_path)
    stale = tmp_path / "runs" / ".tiny__g0.9__ugpomdp__r00.npz.abc123.tmp"   # atomic_write's name
    stale.write_bytes(b"half a file")
    victim = next((tmp_path / "runs").glob("*.npz"))
    victim.unlink()                              # the run that was being written
    assert _run(tmp_path)["counts"] == {"computed": 1, "reused": 11}
    assert not list((tmp_path / "runs").glob("*.tmp"))


_SCRIPT = """
import sys
import numpy as np
from tabular_mdps import random_mdp
from upg_theory.experiments import ESTIMATORS, ExperimentMDP, Protocol, execution, run_experiments
proto = Protocol(iterations=400, batch_size=8, runs=40, gammas=(0.99,), grid=5,
                 estimators=tuple(e for e in ESTIMATORS if e.label in ("gpomdp_H", "ugpomdp")))
mdp = ExperimentMDP("m", random_mdp(6, 3, gamma=0.9, rng=np.random.default_rng(1)), "m")
run_experiments(sys.argv[1], jobs=2, protocol=proto, mdps=[mdp], quiet=True, figures=False)
"""


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killing_experiments_with_two_jobs_leaves_no_worker_alive(tmp_path, sig):
    psutil = pytest.importorskip("psutil")
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT, str(tmp_path / "out")])
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + 60    # spawn-started workers import numpy/scipy: seconds
    workers = []
    while time.monotonic() < deadline and len(workers) < 2:
        time.sleep(0.2)
        workers = [c for c in parent.children(recursive=True) if "resource_tracker" not in
                   " ".join(c.cmdline())]
    assert len(workers) >= 2, "the pool never started"
    proc.send_signal(sig)
    proc.wait(timeout=30)
    # verify's workers poll their parent every PARENT_POLL_SECONDS (0.2 s) and die with it by
    # PR_SET_PDEATHSIG: 10 s is ample on a loaded host
    gone, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive, [p.pid for p in alive]


class _Shape:
    """Only the size of an MDP: the checks must refuse it before touching anything else."""

    def __init__(self, S, A):
        self.n_states, self.n_actions = S, A


@pytest.mark.parametrize("S, A, needle", [(10 ** 6, 2, "dense copy of P"),
                                          (2000, 4, "dense Hessian")])
def test_an_mdp_too_large_is_refused_before_the_output_folder_is_made(tmp_path, S, A, needle):
    from upg_theory.errors import UserInputError

    proto, _ = _tiny()
    out = tmp_path / "out"
    with pytest.raises(UserInputError, match=needle) as e:
        run_experiments(out, protocol=proto, mdps=[ExperimentMDP("big", _Shape(S, A), "big")],
                        quiet=True, figures=False)
    assert "\n" not in str(e.value) and "big" in str(e.value)
    assert not out.exists()


def test_an_mdp_file_says_its_own_gamma_and_the_gammas_the_runs_used(tmp_path):
    import json

    from tabular_mdps import save_mdp

    f = tmp_path / "mine.npz"
    save_mdp(random_mdp(3, 2, gamma=0.8, rng=np.random.default_rng(2)), f)
    proto, _ = _tiny()
    out = tmp_path / "out"
    run_experiments(out, protocol=proto, mdp_files=[str(f)], quiet=True, figures=False)
    meta = json.loads((out / "instances.json").read_text())["instances"]
    (inst,) = meta.values()
    assert inst["gamma"] == 0.9                        # the protocol's γ ran
    assert "γ = 0.8 is not used" in inst["description"] and "γ = 0.9" in inst["description"]
    assert "γ = 0.8 is not used" in (out / "EXPERIMENTS.md").read_text()


def _data_files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*")
                  if p.is_file() and p.suffix in (".npz", ".csv", ".json", ".md"))


def test_runs_on_a_dask_cluster_write_the_local_runs_files(tmp_path):
    """``experiments --scheduler``: the runs on a Dask cluster give the local run's files."""
    import filecmp

    distributed = pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")
    proto, mdps = _tiny()
    run_experiments(tmp_path / "local", seed=2, protocol=proto, mdps=mdps, quiet=True, figures=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        run_experiments(tmp_path / "dask", seed=2, protocol=proto, mdps=mdps, quiet=True,
                        figures=False, jobs=2, scheduler=cluster.scheduler_address)
    local, remote = _data_files(tmp_path / "local"), _data_files(tmp_path / "dask")
    assert local == remote and local
    assert not [str(f) for f in local if not filecmp.cmp(tmp_path / "local" / f,
                                                         tmp_path / "dask" / f, shallow=False)]


def test_an_unreachable_scheduler_is_refused_before_anything_is_written(capsys, tmp_path,
                                                                        unreachable_dask):
    from upg_theory.cli import main

    out = tmp_path / "exp"
    code = main(["experiments", "--quick", "--quiet", "--scheduler", "tcp://192.0.2.1:8786",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "tcp://192.0.2.1:8786" in err, err
    assert not out.exists()
