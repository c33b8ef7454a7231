"""``experiments --scheduler``: the runs on a Dask cluster give the local run's files, and an
address where no scheduler answers is refused in one line before anything is written."""

from __future__ import annotations

import filecmp

import numpy as np
import pytest

from tabular_mdps import random_mdp
from upg_theory.cli import main
from upg_theory.experiments import run_experiments
from upg_theory.experiments.protocol import ESTIMATORS, Protocol
from upg_theory.experiments.suite import ExperimentMDP


def _tiny():
    labels = ("gpomdp_H", "ugpomdp")
    proto = Protocol(iterations=4, batch_size=4, runs=10, gammas=(0.9,), grid=9,
                     estimators=tuple(e for e in ESTIMATORS if e.label in labels))
    mdp = ExperimentMDP("tiny", random_mdp(3, 2, gamma=0.9, rng=np.random.default_rng(5)), "tiny")
    return proto, [mdp]


def _data_files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*")
                  if p.is_file() and p.suffix in (".npz", ".csv", ".json", ".md"))


def test_runs_on_a_dask_cluster_write_the_local_runs_files(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")
    proto, mdps = _tiny()
    run_experiments(tmp_path / "local", seed=2, protocol=proto, mdps=mdps, quiet=True, figures=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        run_experiments(tmp_path / "dask", seed=2, protocol=proto, mdps=mdps, quiet=True,
                        figures=False, jobs=2, scheduler=cluster.scheduler_address)
    local, remote = _data_files(tmp_path / "local"), _data_files(tmp_path / "dask")
    assert local == remote and local
    differ = [str(f) for f in local if not filecmp.cmp(tmp_path / "local" / f, tmp_path / "dask" / f,
                                                        shallow=False)]
    assert not differ, differ


def test_an_unreachable_scheduler_is_refused_before_anything_is_written(capsys, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")

    def refuse(address, timeout=None, **kwargs):
        raise OSError(f"Timed out trying to connect to {address}")

    async def refuse_comm(address, timeout=None, **kwargs):
        refuse(address)

    monkeypatch.setattr(distributed, "Client", refuse)
    monkeypatch.setattr(distributed.comm, "connect", refuse_comm)   # the probe before the client
    out = tmp_path / "exp"
    code = main(["experiments", "--quick", "--quiet", "--scheduler", "tcp://192.0.2.1:8786",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "tcp://192.0.2.1:8786" in err, err
    assert not out.exists()
