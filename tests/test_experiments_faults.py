"""Faults of the experiments' runner: stale run files after a code or version change."""

from __future__ import annotations

import numpy as np
import pytest

from tabular_mdps import random_mdp
from upg_theory.experiments import ESTIMATORS, ExperimentMDP, Protocol, run_experiments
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
