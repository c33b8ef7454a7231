"""Adam as the optimiser of a training run (upg_theory.experiments.optimizers): its update is
the hand-written reference recursion, and train(..., optimizer="adam") follows it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tabular_mdps import SoftmaxPolicy, random_mdp
from upg_theory import estimators
from upg_theory.experiments import optimizers, training


def _reference_adam(theta0, grads, lr, b1=0.9, b2=0.999, eps=1e-8):
    """Kingma & Ba's Algorithm 1 as an ascent, coordinate by coordinate in plain Python floats."""
    theta = [float(x) for x in theta0]
    m = [0.0] * len(theta)
    v = [0.0] * len(theta)
    out = []
    for t, g in enumerate(grads, start=1):
        for i, gi in enumerate(g):
            m[i] = b1 * m[i] + (1 - b1) * gi
            v[i] = b2 * v[i] + (1 - b2) * gi * gi
            m_hat = m[i] / (1 - b1 ** t)
            v_hat = v[i] / (1 - b2 ** t)
            theta[i] = theta[i] + lr * m_hat / (math.sqrt(v_hat) + eps)
        out.append(list(theta))
    return out


def test_adam_step_matches_the_hand_written_reference_recursion():
    rng = np.random.default_rng(0)
    grads = rng.standard_normal((30, 4)) * np.array([1e-3, 1.0, 50.0, 0.0])
    opt = optimizers.Adam(0.05)
    theta = np.zeros(4)
    ref = _reference_adam(theta, grads.tolist(), 0.05)
    for g, want in zip(grads, ref):
        theta = opt.step(theta, g)
        # the same IEEE operations in the same order (numpy element-wise vs Python floats;
        # (1-b2)*(g*g) vs (1-b2)*g*g may differ in the last bit): a few ulps of |theta| ~ 1
        assert np.max(np.abs(theta - np.array(want))) < 1e-14


def test_adams_first_step_is_the_learning_rate_times_the_sign_of_the_gradient():
    """Independent of the recursion: after one update m_hat = g and v_hat = g^2, so each logit
    moves by lr g/(|g| + eps) -- lr sign(g) up to eps/|g| (1e-8 relative for |g| = 1)."""
    g = np.array([1.0, -1.0, 3.0, 0.0])
    theta = optimizers.Adam(0.01).step(np.zeros(4), g)
    assert np.allclose(theta[:3], 0.01 * np.sign(g[:3]), rtol=1e-7, atol=0)
    assert theta[3] == 0.0


def test_train_with_adam_follows_the_reference_update_of_its_own_batches():
    """train's iterates equal the reference recursion fed with the batch means that the same
    seed draws (the straightforward loop: estimator.sample on each iterate's policy)."""
    mdp = random_mdp(4, 3, gamma=0.9, rng=np.random.default_rng(5))
    est = estimators.make("ugpomdp")
    K, m, lr = 6, 5, 0.1
    tr = training.train(mdp, np.zeros((4, 3)), est, lr, K, m, np.random.SeedSequence(2),
                        theta_every=1, optimizer="adam")
    rng = np.random.default_rng(np.random.SeedSequence(2))
    theta, grads = np.zeros(12), []
    for k in range(K):
        g = est.sample(mdp, SoftmaxPolicy(theta.reshape(4, 3)), m, rng=rng).grads.mean(axis=0)
        grads.append(g.tolist())
        theta = np.array(_reference_adam(np.zeros(12), grads, lr)[-1])
        assert np.max(np.abs(tr.thetas[k + 1].ravel() - theta)) < 1e-13   # ulps, as above
    assert np.ptp(tr.J) > 0


def test_unknown_optimizer_is_refused():
    with pytest.raises(ValueError, match="optimizer"):
        training.train(random_mdp(3, 2, gamma=0.9, rng=0), np.zeros((3, 2)),
                       estimators.make("ugpomdp"), 0.1, 2, 2, 0, optimizer="rmsprop")


def test_experiments_with_adam_tune_and_record_adams_learning_rate(tmp_path):
    """run_experiments(optimizer="adam") -- the --optimizer adam of the CLI -- trains with Adam:
    the protocol in instances.json says so and each step is an Adam rate of the grid (no 1/L)."""
    import json

    from upg_theory.experiments import ESTIMATORS, ExperimentMDP, Protocol, run_experiments

    proto = Protocol(iterations=3, batch_size=2, runs=6, gammas=(0.9,), grid=5,
                     estimators=tuple(e for e in ESTIMATORS if e.label in ("gpomdp_H", "ugpomdp")),
                     adam_grid=(0.01, 0.1))
    mdp = ExperimentMDP("tiny", random_mdp(3, 2, gamma=0.9, rng=np.random.default_rng(7)), "tiny")
    s = run_experiments(tmp_path, seed=1, protocol=proto, mdps=[mdp], quiet=True, figures=False,
                        optimizer="adam")
    meta = json.loads((tmp_path / "instances.json").read_text())
    assert meta["protocol"]["optimizer"] == "adam"
    for st in meta["instances"]["tiny@g0.9"]["steps"].values():
        assert st["eta"] == st["factor"] and {0.01, 0.1} <= {c for c, _ in st["tuning_scores"]}
    assert s["counts"]["computed"] == 12


def test_cli_experiments_accepts_only_sgd_or_adam():
    from upg_theory import cli

    parser = cli.build_parser()
    assert parser.parse_args(["experiments", "--optimizer", "adam"]).optimizer == "adam"
    assert parser.parse_args(["experiments"]).optimizer == "sgd"
    with pytest.raises(SystemExit):
        parser.parse_args(["experiments", "--optimizer", "rmsprop"])
