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

``--cost`` (only that section) estimates the CPU time of the default ``upg-theory experiments``
without running it: one run of ``--slice`` updates (default 100) of every (instance, estimator)
of the default suite and protocol, scaled to the protocol's K (the trajectory lengths do not
depend on the policy, so the time per update is about constant along a run) and multiplied by
the runs of each (instance, estimator): R evaluation runs plus ``len(grid) x tuning_runs`` tuning
runs (grid extensions add 3 runs each, not counted). The host reference loop
(``host_speed.py``) is printed before and after, and the estimate is also given scaled to a
quiet host.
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

__all__ = ["CASES", "BATCH", "LARGE_N", "sampler_rates", "train_rate", "cost_section", "main"]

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


def cost_section(K_slice: int = 100) -> None:
    """Print the ``--cost`` estimate (module doc)."""
    from host_speed import QUIET_HOST_SECONDS, describe, reference_loop_seconds

    from upg_theory.experiments import protocol as P, suite, training

    proto = P.DEFAULT
    ref0 = reference_loop_seconds()
    print(describe(ref0))
    per, t_all = {}, CLOCK()
    for m in suite.default_mdps():
        for g in proto.gammas:
            inst = training.prepare_instance(m.name, m.mdp, g, m.description, proto.step_factor)
            for cfg in proto.estimators:
                est = cfg.make(g)
                training.train(inst.mdp, inst.theta0, est, inst.eta, 2, proto.batch_size, 0)
                t0 = CLOCK()
                training.train(inst.mdp, inst.theta0, est, inst.eta, K_slice, proto.batch_size, 1,
                               theta_every=proto.theta_every)
                per[inst.key, cfg.label] = (CLOCK() - t0) / K_slice * proto.iterations
    ref1 = reference_loop_seconds()
    print(describe(ref1))
    tune = len(proto.tuning_grid()) * proto.tuning_runs
    runs = proto.runs + tune
    total = sum(per.values()) * runs
    quiet = total * QUIET_HOST_SECONDS / min(ref0, ref1)
    insts = sorted({k for k, _ in per})
    print(f"\ndefault protocol: batch {proto.batch_size}, K = {proto.iterations}, "
          f"{len(insts)} instances x {len(proto.estimators)} estimators, R = {proto.runs} + "
          f"{tune} tuning runs each; slices of {K_slice} updates took {CLOCK() - t_all:.1f} CPU s")
    print(f"mean CPU s per run: {sum(per.values()) / len(per):.3f}")
    for k in insts:
        print(f"  {k:24s} {sum(v for (i, _), v in per.items() if i == k) * runs / 60:6.2f} CPU min")
    print(f"estimated runs of the default: {total / 60:.1f} CPU min as measured "
          f"({quiet / 60:.1f} on a quiet host), wall about half with --jobs 2")


def main(argv=None) -> int:
    from tabular_mdps import SoftmaxPolicy

    from upg_theory import estimators
    from upg_theory.sampling import resolve_backend

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch", type=int, default=BATCH)
    ap.add_argument("--cost", action="store_true",
                    help="only the cost estimate of the default experiments (module doc)")
    ap.add_argument("--slice", type=int, default=100, help="updates timed per run for --cost")
    args = ap.parse_args(argv)
    if args.cost:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        cost_section(args.slice)
        return 0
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
