"""Step sizes tuned per estimator (upg_theory.experiments.stepsize): own steps, own seeds, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from tabular_mdps import random_mdp
from upg_theory.experiments import ESTIMATORS, EstimatorConfig, Protocol, prepare_instance
from upg_theory.experiments import execution, stepsize


def _case():
    """A small random MDP; GPOMDP with H = 1 (E||g - ∇J||² = 1.7 at θ0) and Q-PGT (406)."""
    mdp = random_mdp(4, 2, gamma=0.9, rng=np.random.default_rng(7))
    inst = prepare_instance("tiny", mdp, 0.9)
    cfgs = (EstimatorConfig("g1", "gpomdp", horizon=1), next(e for e in ESTIMATORS if e.label == "qpgt"))
    proto = Protocol(iterations=8, batch_size=4, gammas=(0.9,), estimators=cfgs, tuning_runs=3,
                     step_grid=(0.1, 1.0, 10.0))
    return inst, proto


def test_tuned_step_is_each_estimators_own_the_low_variance_one_gets_a_larger_step():
    inst, proto = _case()
    tuned, choices, _ = stepsize.tune_instances([inst], proto, seed=0)
    ch = choices[inst.key]
    # Q-PGT's variance is ~250x GPOMDP(H=1)'s here: the large steps that suit GPOMDP(H=1) make
    # Q-PGT's tuning runs fall below J0 (negative area), so the two choices differ
    assert ch["g1"].factor > ch["qpgt"].factor
    assert tuned[0].eta_for("g1") == ch["g1"].eta != tuned[0].eta_for("qpgt") == ch["qpgt"].eta
    for lab in ("g1", "qpgt"):
        best = max(ch[lab].scores, key=lambda cs: cs[1])
        assert ch[lab].factor == best[0]
        assert ch[lab].eta == pytest.approx(ch[lab].factor / inst.smoothness0, rel=1e-15)


def test_tuning_seeds_are_disjoint_from_every_evaluation_seed():
    labels = [e.label for e in ESTIMATORS]
    evaluation = {(s.entropy, tuple(s.spawn_key)) for lab in labels
                  for s in execution.run_seeds(5, lab, 200)}
    tuning = [s for lab in labels for s in stepsize.tuning_seeds(5, lab, stepsize.TUNING_RUNS)]
    assert not {(s.entropy, tuple(s.spawn_key)) for s in tuning} & evaluation
    # and the generated states differ too (the keys are hashed into the state)
    states = {tuple(s.generate_state(4)) for lab in labels for s in execution.run_seeds(5, lab, 200)}
    assert not {tuple(s.generate_state(4)) for s in tuning} & states
    assert len(tuning) == len(labels) * stepsize.TUNING_RUNS


def test_a_rerun_makes_the_same_step_choice_and_reuses_the_tuning_runs(tmp_path):
    inst, proto = _case()
    first = stepsize.tune_instances([inst], proto, seed=0, folder=tmp_path)
    again = stepsize.tune_instances([inst], proto, seed=0, folder=tmp_path)
    fresh = stepsize.tune_instances([inst], proto, seed=0)
    assert first[1] == again[1] == fresh[1]
    n = len(proto.step_grid) * proto.tuning_runs * len(proto.estimators)
    assert first[2] == {"computed": n, "reused": 0} and again[2] == {"computed": 0, "reused": n}


def test_shared_rule_gives_every_estimator_the_base_step():
    from dataclasses import replace

    inst, proto = _case()
    tuned, choices, counts = stepsize.tune_instances([inst], replace(proto, step_rule="shared"), 0)
    assert counts["computed"] == 0
    assert {tuned[0].eta_for(e.label) for e in proto.estimators} == {inst.eta}
    assert all(c.factor == proto.step_factor for c in choices[inst.key].values())


def test_nu_rule_scales_each_step_by_one_over_nu_as_corollary_3():
    from dataclasses import replace

    from upg_theory import bounds

    inst = prepare_instance("tiny", random_mdp(4, 2, gamma=0.9, rng=np.random.default_rng(7)), 0.9)
    proto = Protocol(gammas=(0.9,), step_rule="nu")
    tuned, choices, counts = stepsize.tune_instances([inst], proto, seed=0)
    ch = choices[inst.key]
    assert counts["computed"] == 0
    # eta_Q / eta_U = nu_U / nu_Q (eq. 29 as printed); only rounding of one division differs
    ratio = bounds.nu("ugpomdp", 0.9) / bounds.nu("qpgt", 0.9)
    assert ch["qpgt"].eta / ch["ugpomdp"].eta == pytest.approx(ratio, rel=1e-12)
    assert ch["gpomdp_H"].eta == inst.eta                 # no nu: the base step
    assert max(c.eta for c in ch.values()) == pytest.approx(inst.eta, rel=1e-15)
    assert tuned[0].step_rule == "nu" and replace(proto, step_rule="shared").step_rule == "shared"
