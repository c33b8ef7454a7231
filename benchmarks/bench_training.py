"""Throughput of a PG training run (``upg_theory.experiments.training.train``) against the sampler.

Run: ``python benchmarks/bench_training.py [--iterations 100] [--repeat 3] [--batch 64]``

In one run, in process CPU seconds (the machine may be shared; ratios taken in one run, back to
back, are what count), for UGPOMDP at batch :data:`BATCH` on each MDP of :data:`CASES` -- the
50 x 5 MDP at gamma = 0.99 of ``bench_sampling.py`` and the suite's gridworld and RiverSwim at
the paper's two gammas -- it prints

* the sampler's large-n rate (transitions per CPU second) on the same MDP, at the uniform policy:
  ``monte_carlo`` of :data:`LARGE_N` trajectories (estimates and streaming moments, the rate
  ``bench_sampling.py`` reports) and ``sample`` of as many (the estimates themselves, the work a
  PG batch does);
* ``train``'s rate (transitions sampled per CPU second of the whole run: sampling, estimates,
  the update and the exact J of every iterate), with the fast loop (one sampler per run, updated
  in place) and with the straightforward one (``estimator.sample`` and ``PolicyEvaluation`` per
  iterate, the loop ``train`` had before), and the CPU time per iteration of each;
* the ratios train / monte_carlo and train / sample (target: train / sampler >= 0.5).

Each figure is the best of ``--repeat`` back-to-back rounds (sampler, then both loops). The
two loops' curves are bitwise equal (``tests/test_experiments_training_loop.py``); the first call
of each loop (kernel loading) is not timed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

if __name__ == "__main__":  # before numpy loads its BLAS
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

__all__ = ["CASES", "BATCH", "LARGE_N", "sampler_rates", "train_rate", "main"]

CLOCK = time.process_time
#: (label, builder name, gamma): the MDPs timed
CASES = (("50x5 g0.99", "bench", 0.99), ("gridworld g0.99", "gridworld", 0.99),
         ("gridworld g0.95", "gridworld", 0.95), ("riverswim g0.99", "riverswim", 0.99))
BATCH = 64
LARGE_N = 60_000


def _mdp(which: str, gamma: float):
    from tabular_mdps import random_mdp

    from upg_theory.experiments import suite

    if which == "bench":    # bench_sampling.py's first case
        return random_mdp(50, 5, gamma=gamma, rng=1)
    return {m.name: m for m in suite.default_mdps()}[which].mdp.with_gamma(gamma)


def sampler_rates(est, mdp, n: int = LARGE_N) -> tuple[float, float]:
    """(monte_carlo rate, sample rate) in transitions per CPU second at the uniform policy."""
    from tabular_mdps import SoftmaxPolicy

    pol = SoftmaxPolicy(np.zeros(mdp.shape))
    t0 = CLOCK()
    mc = est.monte_carlo(mdp, pol, n, rng=0)
    rate_mc = mc.mean_length * mc.n / (CLOCK() - t0)
    t0 = CLOCK()
    s = est.sample(mdp, pol, n, rng=0)
    return rate_mc, float(np.sum(s.lengths)) / (CLOCK() - t0)


def train_rate(est, mdp, K: int, m: int, loop: str, seed: int = 0) -> tuple[float, float]:
    """(transitions per CPU second, CPU seconds per iteration) of one ``train`` run."""
    from upg_theory.experiments.training import step_size, train

    theta0 = np.zeros(mdp.shape)
    eta, _ = step_size(mdp, theta0, 0.1)
    t0 = CLOCK()
    tr = train(mdp, theta0, est, eta, K, m, seed, loop=loop)
    dt = CLOCK() - t0
    return float(tr.interactions[-1]) / dt, dt / K


def main(argv=None) -> int:
    from tabular_mdps import SoftmaxPolicy

    from upg_theory import estimators
    from upg_theory.sampling import resolve_backend

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch", type=int, default=BATCH)
    args = ap.parse_args(argv)
    load = f", load average {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else ""
    print(f"train vs sampler, ugpomdp, batch {args.batch}, {args.iterations} iterations, backend "
          f"{resolve_backend('auto')}, best of {args.repeat}{load}")
    print(f"{'MDP':16s} {'mc tr/s':>9s} {'sample':>9s} {'train':>9s} {'/mc':>6s} {'/sample':>8s}"
          f" {'ms/iter':>8s} {'old loop':>9s} {'old/new':>8s}")
    for label, which, gamma in CASES:
        mdp = _mdp(which, gamma)
        est = estimators.make("ugpomdp")
        est.monte_carlo(mdp, SoftmaxPolicy(np.zeros(mdp.shape)), 4096, rng=1)  # warm-up
        for loop in ("fast", "straightforward"):
            train_rate(est, mdp, 3, args.batch, loop)
        best = {"mc": 0.0, "sample": 0.0, "fast": (0.0, 0.0), "old": (0.0, 0.0)}
        for r in range(args.repeat):
            mc, smp = sampler_rates(est, mdp)
            fast = train_rate(est, mdp, args.iterations, args.batch, "fast", seed=r)
            old = train_rate(est, mdp, args.iterations, args.batch, "straightforward", seed=r)
            best["mc"], best["sample"] = max(best["mc"], mc), max(best["sample"], smp)
            best["fast"] = max(best["fast"], fast)
            best["old"] = max(best["old"], old)
        tr = best["fast"][0]
        print(f"{label:16s} {best['mc']:9.3g} {best['sample']:9.3g} {tr:9.3g} "
              f"{tr / best['mc']:6.2f} {tr / best['sample']:8.2f} {best['fast'][1] * 1e3:8.3f} "
              f"{best['old'][1] * 1e3:9.3f} {best['old'][1] / best['fast'][1]:8.2f}")
    print("\nms/iter: CPU time per iteration of train (fast loop; 'old loop': estimator.sample "
          "and PolicyEvaluation per iterate); /mc, /sample: train's rate over the sampler's "
          "large-n rate (target >= 0.5)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
