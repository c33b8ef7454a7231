"""Throughput of the vectorised trajectory engine against the RNG ceiling and a per-step loop.

Run: ``python benchmarks/bench_sampling.py [--scale 1.0] [--repeat 3]``

In one run, in process CPU seconds (the machine may be shared; ratios taken in one run are what
count), it prints

* the raw random-number rate ``Generator.random(out=buf)`` (float64 uniforms per second): the
  ceiling of an engine needing one uniform per transition;
* the rate (transitions = state-action pairs visited, per second) of ``monte_carlo`` of every
  registered estimator -- gradient estimates and their streaming moments included -- on a dense
  50 x 5 MDP at gamma = 0.99 and on a dense 200 x 8 MDP at gamma = 0.9;
* a straightforward per-step Python loop (``rng.choice`` for every state and action, the score of
  every step added to a running sum: Algorithm 2) on the first MDP;
* the two target ratios: UGPOMDP rate / RNG rate on 50 x 5 (target >= 0.06) and on 200 x 8
  (target >= 0.02). Each ratio is the best over ``--repeat`` pairs of back-to-back measurements
  (RNG, then engine), so a burst of load from other processes affects both sides of a pair.

BLAS is limited to one thread before numpy loads (the engine uses no BLAS; the exact quantities of
the setup do), unless ``OPENBLAS_NUM_THREADS`` is already set.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

if __name__ == "__main__":  # before numpy loads its BLAS
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from tabular_mdps import SoftmaxPolicy, random_mdp  # noqa: E402
from upg_theory import estimators  # noqa: E402

__all__ = ["raw_random_rate", "engine_rate", "loop_rate", "main"]

CLOCK = time.process_time

#: (label, S, A, gamma, trajectories at --scale 1) of the two benchmark MDPs
CASES = (("50x5 g0.99", 50, 5, 0.99, 60_000), ("200x8 g0.9", 200, 8, 0.9, 300_000))
#: (registry name, parameters) of every estimator timed
ESTIMATORS = (("ugpomdp", {}), ("alpha_ugpomdp", {"alpha": 0.5}), ("qpgt", {}),
              ("alpha_qpgt", {"alpha": 0.5}), ("rpg", {}), ("gpomdp", {}), ("pgt", {}),
              ("reinforce", {}))
TARGETS = {"50x5 g0.99": 0.06, "200x8 g0.9": 0.02}


def raw_random_rate(size: int = 2**22, rounds: int = 2) -> float:
    """Float64 uniforms per CPU second of ``Generator.random(out=buf)``."""
    rng = np.random.default_rng(0)
    buf = np.empty(size)
    rng.random(out=buf)
    t0 = CLOCK()
    for _ in range(rounds):
        rng.random(out=buf)
    return rounds * size / (CLOCK() - t0)


def engine_rate(est, mdp, pol, n: int) -> tuple[float, float]:
    """(transitions per CPU second, transitions) of ``est.monte_carlo`` with ``n`` trajectories."""
    t0 = CLOCK()
    mc = est.monte_carlo(mdp, pol, n, rng=0)
    dt = CLOCK() - t0
    T = mc.mean_length * mc.n
    return T / dt, T


def loop_rate(mdp, pol, n_traj: int, seed: int = 0) -> float:
    """Per-step Python loop: rng.choice for s and a, dense score vectors, Algorithm 2."""
    rng = np.random.default_rng(seed)
    S, A = mdp.n_states, mdp.n_actions
    P, r, rho, pi = mdp.P, mdp.r, mdp.rho, pol.probs
    scores = pol.scores
    steps = 0
    t0 = CLOCK()
    for _ in range(n_traj):
        H = rng.geometric(1.0 - mdp.gamma)
        s = rng.choice(S, p=rho)
        a = rng.choice(A, p=pi[s])
        v = scores[s, a].copy()
        G = r[s, a] * v
        for _t in range(H - 1):
            s = rng.choice(S, p=P[s, a])
            a = rng.choice(A, p=pi[s])
            v += scores[s, a]
            G += r[s, a] * v
        steps += H
    return steps / (CLOCK() - t0)


def _case(label, S, A, gamma, n, repeat):
    mdp = random_mdp(S, A, gamma=gamma, rng=1)
    pol = SoftmaxPolicy(np.random.default_rng(2).standard_normal((S, A)))
    out = {}
    for name, params in ESTIMATORS:
        est = estimators.make(name, **params)
        est.monte_carlo(mdp, pol, 4096, rng=123)  # warm-up: tables, allocator
        best_ratio, best_rate, T = 0.0, 0.0, 0.0
        for _ in range(repeat):
            raw = raw_random_rate()
            rate, T = engine_rate(est, mdp, pol, n)
            best_ratio, best_rate = max(best_ratio, rate / raw), max(best_rate, rate)
        out[name] = (best_rate, best_ratio, T)
    return mdp, pol, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0, help="multiplies the trajectory counts")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--loop-trajectories", type=int, default=200)
    args = ap.parse_args(argv)
    load = f", load average {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else ""
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"{os.cpu_count()} logical CPUs{load}; process CPU time, best of {args.repeat}")
    raw = max(raw_random_rate() for _ in range(args.repeat))
    print(f"\nGenerator.random(out=buf): {raw:.3g} uniforms / CPU s (the ceiling)")
    ratios, rates = {}, {}
    first = None
    for label, S, A, gamma, n in CASES:
        n = max(4096, int(n * args.scale))
        mdp, pol, res = _case(label, S, A, gamma, n, args.repeat)
        first = first or (mdp, pol)
        print(f"\n{label}: S = {S}, A = {A}, gamma = {gamma}, {n} trajectories per run")
        print(f"  {'estimator':16s} {'transitions/s':>14s} {'/ RNG rate':>11s} {'transitions':>12s}")
        for name, (rate, ratio, T) in res.items():
            print(f"  {name:16s} {rate:14.3g} {ratio:11.4f} {T:12.3g}")
        ratios[label] = res["ugpomdp"][1]
        rates[label] = res["ugpomdp"][0]
    loop = loop_rate(*first, args.loop_trajectories)
    ug = CASES[0][0]
    print(f"\nper-step Python loop (Algorithm 2, rng.choice), {CASES[0][0]}: {loop:.3g} transitions/s; "
          f"engine (ugpomdp) / loop = {rates[ug] / loop:.0f}x")
    print("\ntargets (ugpomdp rate / RNG rate, measured back to back):")
    for label, target in TARGETS.items():
        r = ratios[label]
        print(f"  {label:12s} {r:.4f}  target >= {target:.2f}: {'met' if r >= target else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
