"""θ kept in the run files and the exact moments along the training paths (path_moments)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tabular_mdps import SoftmaxPolicy, evaluate, random_mdp
from upg_theory.experiments import (ESTIMATORS, ExperimentMDP, Protocol, prepare_instance,
                                    run_experiments, train)
from upg_theory.experiments import path_moments, store
from upg_theory.experiments.training import RunTrace, kept_iterations


def _mdp():
    return random_mdp(4, 2, gamma=0.9, rng=np.random.default_rng(7))


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("path")
    # six ranked estimators: the ranking claim's exact test can reach 0.05 (2/6! < 0.05)
    labels = ("ugpomdp", "alpha_ugpomdp_0.25", "alpha_ugpomdp_0.5", "alpha_ugpomdp_0.75", "qpgt",
              "rpg")
    # K = 4 with theta_every = 2 keeps iterates 0, 2, 4; one grid point: no tuning choice
    proto = Protocol(iterations=4, batch_size=3, runs=4, gammas=(0.9,), grid=5, theta_every=2,
                     step_grid=(0.1,), tuning_runs=1,
                     estimators=tuple(e for e in ESTIMATORS if e.label in labels))
    s = run_experiments(out, seed=2, protocol=proto, mdps=[ExperimentMDP("tiny", _mdp(), "tiny")],
                        quiet=True, figures=False)
    return out, proto, s


def test_theta_kept_in_run_files_round_trips_bitwise_and_reproduces_the_stored_J(small_run):
    out, proto, s = small_run
    inst = s["instances"][0]
    files = sorted((out / "runs").glob("*.npz"))
    # the power design may raise the runs: count what was computed
    assert len(files) == s["counts"]["computed"] and len(files) % len(proto.estimators) == 0
    for f in files:
        z = store.read_npz(f)
        assert z["theta_iterations"].tolist() == [0, 2, 4]
        assert z["thetas"].shape == (3, 4, 2) and np.array_equal(z["thetas"][0], inst.theta0)
        for j, k in enumerate(z["theta_iterations"]):
            # the same linear solve as in train: equal up to rounding of the solver
            J = evaluate(inst.mdp, SoftmaxPolicy(z["thetas"][j])).J
            assert J == pytest.approx(z["J"][k], rel=1e-12, abs=1e-12)
    # the run file holds exactly what train returned (npz stores float64 bit for bit)
    t = store.load_run(files[0], str(store.read_npz(files[0])["spec_hash"]))
    tr = train(inst.mdp, inst.theta0, ESTIMATORS[2].make(0.9), 0.5, 3, 2, 11, theta_every=2)
    store.save_run(out / "rt.npz", "h", tr.J, tr.interactions, tr.theta_iterations, tr.thetas)
    back = store.load_run(out / "rt.npz", "h")
    assert np.array_equal(back[2], tr.theta_iterations) and np.array_equal(back[3], tr.thetas)
    assert t is not None and t[3].shape == (3, 4, 2)


def test_exact_var_times_length_at_a_stored_theta_equals_a_direct_computation(small_run):
    out, proto, s = small_run
    inst = s["instances"][0]
    path = json.loads((out / "path_moments.json").read_text())["instances"][0]
    p = path["path_policies"][-1]
    z = store.read_npz(out / "runs" / f"tiny__g0.9__{p['source']}__r{p['run']:02d}.npz")
    theta = z["thetas"][list(z["theta_iterations"]).index(p["k"])]
    for cfg in proto.estimators:
        m = cfg.make(inst.gamma).moments(inst.mdp, SoftmaxPolicy(theta))
        direct = (m.second_moment - m.mean @ m.mean) * m.expected_length
        # the same exact moments, through JSON (17 significant digits): rounding level
        assert p["criteria"][cfg.label]["var_x_length"] == pytest.approx(direct, rel=1e-12)


def test_ranking_tables_carry_the_order_along_the_path_and_the_pair_findings(small_run):
    out, proto, s = small_run
    (table,) = s["tables"]
    assert sorted(table["order_path"]) == sorted(proto.labels())
    names = {f["name"] for f in s["path_findings"]}
    assert names == {"remark10.qpgt_below_rpg", "sec5.alpha05_below_ugpomdp"}
    md = (out / "EXPERIMENTS.md").read_text()
    assert "## Exact moments along the path" in md and "Remark 10" in md


def test_pair_verdict_separates_everywhere_from_nowhere_from_depends_on_theta():
    assert path_moments.pair_verdict([0.5, 0.9]) == path_moments.HOLDS_EVERYWHERE
    assert path_moments.pair_verdict([1.0, 2.0]) == path_moments.FAILS_EVERYWHERE
    assert path_moments.pair_verdict([0.5, 1.5]) == path_moments.DEPENDS


def test_public_train_call_without_theta_still_works():
    inst = prepare_instance("tiny", _mdp(), 0.9)
    tr = train(inst.mdp, inst.theta0, ESTIMATORS[2].make(0.9), inst.eta, 3, 2, 0)
    assert tr.J.shape == (4,) and tr.thetas.shape == (0, 4, 2)
    assert RunTrace(tr.J, tr.interactions).thetas is None
    assert kept_iterations(75, 5).tolist() == list(range(0, 76, 5))
    assert kept_iterations(7, 5).tolist() == [0, 5, 7]
