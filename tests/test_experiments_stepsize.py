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
    # every point tried (the grid and its extensions), 3 runs each
    n = sum(len(c.scores) for c in first[1][inst.key].values()) * proto.tuning_runs
    assert n > len(proto.step_grid) * proto.tuning_runs * len(proto.estimators)   # one extended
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


def test_a_choice_at_the_top_of_the_grid_extends_it_until_an_interior_optimum():
    """Grid (0.03, 0.1): both estimators first choose 0.1, its top; the ladder adds 0.3, 1, ...
    until a smaller point wins (Q-PGT: 0.3 of 0.03-1) or the extensions run out (GPOMDP(H=1))."""
    inst, proto = _case()
    from dataclasses import replace

    _, choices, _ = stepsize.tune_instances([inst], replace(proto, step_grid=(0.03, 0.1)), 0)
    q, g = choices[inst.key]["qpgt"], choices[inst.key]["g1"]
    tried_q = [c for c, _ in q.scores]
    assert tried_q[:2] == [0.03, 0.1] and len(tried_q) > 2          # extended
    assert q.factor not in (min(tried_q), max(tried_q)) and q.edge == ""
    assert q.factor == max(q.scores, key=lambda cs: cs[1])[0]
    # the extensions follow the 1-3-10 ladder of the grid
    assert tried_q[2:] == [0.3, 1.0][:len(tried_q) - 2]
    # GPOMDP(H=1) keeps gaining from larger steps: three extensions, then flagged
    assert [c for c, _ in g.scores] == [0.03, 0.1, 0.3, 1.0, 3.0] and g.edge == "upper"


def test_a_choice_still_at_the_edge_after_the_extensions_is_flagged():
    """Steps 1e-6 of 1/L barely move: the largest point wins at every stage; after
    MAX_EXTENSIONS points the choice is reported as at the upper edge, not silently kept."""
    from dataclasses import replace

    inst, proto = _case()
    _, choices, _ = stepsize.tune_instances([inst], replace(proto, step_grid=(1e-6, 3e-6)), 0)
    for ch in choices[inst.key].values():
        tried = [c for c, _ in ch.scores]
        assert len(tried) == 2 + stepsize.MAX_EXTENSIONS
        assert ch.factor == max(tried) == 1e-4 and ch.edge == "upper"


def test_an_interior_choice_is_not_flagged_and_a_lower_end_is():
    assert stepsize.edge_of({0.1: 1, 0.3: 2, 1.0: 3}, 0.3) == ""
    assert stepsize.edge_of({0.1: 1, 0.3: 2, 1.0: 3}, 0.1) == "lower"
    assert stepsize.edge_of({0.1: 1, 0.3: 2, 1.0: 3}, 1.0) == "upper"
    assert stepsize.edge_of({0.1: 1}, 0.1) == ""          # a one-point grid has no choice to make


def test_ladder_neighbours_continue_the_grid_spacing():
    up = [stepsize.next_factor(c, True) for c in (0.003, 0.01, 0.03, 0.1, 0.3, 1.0)]
    assert up == [0.01, 0.03, 0.1, 0.3, 1.0, 3.0]
    down = [stepsize.next_factor(c, False) for c in (3.0, 1.0, 0.3, 0.01)]
    assert down == [1.0, 0.3, 0.1, 0.003]


def test_adam_learning_rates_are_tuned_per_estimator_on_the_tuning_seeds_without_a_1_over_L():
    from dataclasses import replace

    inst, proto = _case()
    adam = replace(proto, optimizer="adam", adam_grid=(0.01, 0.1, 1.0))
    tuned, choices, counts = stepsize.tune_instances([inst], adam, seed=0)
    for lab, ch in choices[inst.key].items():
        assert ch.eta == ch.factor                       # Adam's rate itself, not c / L0
        assert tuned[0].eta_for(lab) == ch.eta
        assert {c for c, _ in ch.scores} >= {0.01, 0.1, 1.0}
    # the Adam runs are other runs than the SGD ones (the optimiser is in the run key)
    sgd = stepsize.tuning_tasks([inst], proto, 0, None)
    ada = stepsize.tuning_tasks([inst], replace(adam, adam_grid=proto.step_grid), 0, None)
    assert {t.spec_hash for _, _, t in sgd}.isdisjoint({t.spec_hash for _, _, t in ada})
    assert all(t.optimizer == "adam" for _, _, t in ada)


def test_nu_rule_is_refused_with_adam():
    from dataclasses import replace

    inst, proto = _case()
    with pytest.raises(ValueError, match="nu"):
        stepsize.tune_instances([inst], replace(proto, optimizer="adam", step_rule="nu"), 0)


def test_pilot_sd_is_the_spread_of_the_tuning_runs_at_the_chosen_step():
    # recomputed by training the tuning streams again, outside the tuning code
    from upg_theory.experiments import curves, training

    inst, proto = _case()
    _, choices, _ = stepsize.tune_instances([inst], proto, seed=0)
    for cfg in proto.estimators:
        ch = choices[inst.key][cfg.label]
        est = cfg.make(inst.gamma)
        areas = [curves.auc_iterations(curves.normalise(
                     training.train(inst.mdp, inst.theta0, est, ch.eta, proto.iterations,
                                    proto.batch_size, s).J, inst.J0, inst.J_star))
                 for s in stepsize.tuning_seeds(0, cfg.label, proto.tuning_runs)]
        # the same runs and the same sums: equal up to the order of numpy's reductions
        assert ch.pilot_sd == pytest.approx(float(np.std(areas, ddof=1)), rel=1e-12, abs=1e-15)
        assert ch.pilot_sd > 0
