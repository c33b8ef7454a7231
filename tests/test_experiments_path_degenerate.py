"""Exact moments along a training path that reaches a policy deterministic to float64 (tuned
steps saturate the softmax): every estimator's variance is 0 there, and the pair ratios skip it
instead of dividing 0 by 0 (the paper-scale default stopped with ZeroDivisionError)."""

from __future__ import annotations

import numpy as np

from tabular_mdps import random_mdp
from upg_theory.experiments import ESTIMATORS, Protocol, path_moments, prepare_instance


def test_a_saturated_path_policy_is_counted_and_skipped_not_divided():
    labels = ("ugpomdp", "alpha_ugpomdp_0.5", "qpgt", "rpg")
    proto = Protocol(gammas=(0.9,), estimators=tuple(e for e in ESTIMATORS if e.label in labels))
    inst = prepare_instance("tiny", random_mdp(3, 2, gamma=0.9, rng=np.random.default_rng(1)), 0.9)
    saturated = np.array([[400.0, -400.0], [-400.0, 400.0], [400.0, -400.0]])  # exp(-800) = 0
    crit = path_moments.exact_criteria(proto.config("ugpomdp"), inst.mdp, 0.9, saturated)
    assert crit["var_x_length"] == 0.0                      # the case the ratios must skip
    mild = np.full((3, 2), 0.3) * np.array([1.0, -1.0])
    k = path_moments.PATH_EVERY
    path = np.stack([np.zeros((3, 2)), mild, saturated])          # iterates 0, k, 2k
    thetas = {lab: (np.array([0, k, 2 * k]), np.stack([path] * 2)) for lab in labels}
    table = path_moments.path_table(inst, thetas, proto)
    for pair in table["pairs"].values():
        assert pair["n_path_zero_variance"] > 0 and pair["n_path"] > 0
        assert all(np.isfinite(pair["ratios_path"]))
