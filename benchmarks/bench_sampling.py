"""Throughput of the vectorised trajectory engine against a per-step loop and the RNG ceiling.

Run: ``python benchmarks/bench_sampling.py [--n 100000] [--repeat 3]``

Measures transitions (state-action pairs visited) per second of ``ugpomdp.monte_carlo`` on a random
dense MDP with S = 50, A = 5, gamma = 0.99 (10^5 trajectories, gradient estimates and their
streaming moments included), and prints it side by side with

(a) a straightforward per-step Python loop in the style of typical RL code: ``rng.choice`` for every
    state and action and the score vector of every step added to a running sum (Algorithm 2), timed
    on fewer trajectories (the rate does not depend on their number);
(b) the raw ``Generator.random`` rate: the number of float64 uniforms per second, i.e. the rate an
    engine needing one uniform per transition could never exceed.

Times are the best of ``--repeat`` runs (the machine may be shared); the median is shown too.
Targets: >= 1e7 transitions per second on one core and >= 100x the per-step loop.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

from tabular_mdps import SoftmaxPolicy, random_mdp
from upg_theory import estimators


def _best(fn, repeat, clock=time.perf_counter):
    times = []
    out = None
    for _ in range(repeat):
        t0 = clock()
        out = fn()
        times.append(clock() - t0)
    return min(times), float(np.median(times)), out


def engine_rate(mdp, pol, n, repeat, name="ugpomdp", clock=time.perf_counter, **params):
    est = estimators.make(name, **params)
    est.monte_carlo(mdp, pol, min(n, 8192), rng=123)  # warm-up (allocator, tables)
    best, med, mc = _best(lambda: est.monte_carlo(mdp, pol, n, rng=0), repeat, clock)
    transitions = mc.mean_length * mc.n
    return transitions / best, transitions / med, transitions, best


def loop_rate(mdp, pol, n_traj, seed=0, clock=time.perf_counter):
    """Per-step Python loop: rng.choice for s and a, dense score vectors, Algorithm 2."""
    rng = np.random.default_rng(seed)
    S, A = mdp.n_states, mdp.n_actions
    P, r, rho, pi = mdp.P, mdp.r, mdp.rho, pol.probs
    scores = pol.scores  # (S, A, d)
    gamma = mdp.gamma
    steps = 0
    t0 = clock()
    for _ in range(n_traj):
        H = rng.geometric(1.0 - gamma)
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
    return steps / (clock() - t0), steps


def raw_random_rate(repeat, size=2**22, clock=time.perf_counter):
    rng = np.random.default_rng(0)
    buf = np.empty(size)
    rng.random(out=buf)
    best, _, _ = _best(lambda: [rng.random(out=buf) for _ in range(8)], repeat, clock)
    return 8 * size / best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000, help="trajectories for the engine")
    ap.add_argument("--loop-trajectories", type=int, default=300,
                    help="trajectories for the per-step loop (its rate is scaled, not its count)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--extra", action="store_true", help="also time other estimators and sizes")
    args = ap.parse_args(argv)

    load = f", load average {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else ""
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"{os.cpu_count()} logical CPUs (one core used){load}")
    mdp = random_mdp(50, 5, gamma=0.99, rng=1)
    pol = SoftmaxPolicy(np.random.default_rng(2).standard_normal((50, 5)))
    print(f"\nS = 50, A = 5, gamma = 0.99, ugpomdp.monte_carlo, n = {args.n}, best of {args.repeat}")
    w = 46
    results = {}
    for label, clock in (("wall clock", time.perf_counter), ("process CPU time", time.process_time)):
        eng, eng_med, T, secs = engine_rate(mdp, pol, args.n, args.repeat, clock=clock)
        loop, loop_steps = loop_rate(mdp, pol, args.loop_trajectories, clock=clock)
        raw = raw_random_rate(args.repeat, clock=clock)
        results[label] = (eng, loop, raw)
        print(f"\n[{label}]  ({T:.3g} transitions, best {secs:.2f} s)")
        print(f"{'':{w}s} {'transitions / s':>16s}  {'engine / this':>13s}")
        print(f"{'vectorised engine (best; median)':{w}s} {eng:16.3g}  {'1':>13s}   "
              f"(median {eng_med:.3g})")
        print(f"{'(a) per-step loop, rng.choice (' + str(loop_steps) + ' steps)':{w}s} {loop:16.3g}  "
              f"{eng / loop:13.0f}x")
        print(f"{'(b) Generator.random, uniforms / s (ceiling)':{w}s} {raw:16.3g}  {eng / raw:13.3f}")
    eng, loop, _ = results["wall clock"]
    print(f"\ntarget >= 1e7 transitions/s (wall clock): {'met' if eng >= 1e7 else 'NOT met'};  "
          f"target >= 100x per-step loop: {'met' if eng / loop >= 100 else 'NOT met'}")

    if args.extra:
        print("\nother estimators / sizes (best of repeats):")
        cases = [("gpomdp", {"horizon": 100}, mdp, pol), ("qpgt", {}, mdp, pol),
                 ("alpha_ugpomdp", {"alpha": 0.5}, mdp, pol)]
        big = random_mdp(20_000, 4, gamma=0.99, branching=5, rng=3, sparse=True)
        big_pol = SoftmaxPolicy(np.random.default_rng(4).standard_normal((20_000, 4)))
        cases.append(("ugpomdp", {}, big, big_pol))
        for name, params, m, p in cases:
            rate, _, T, secs = engine_rate(m, p, args.n // 4, args.repeat, name, **params)
            print(f"  {name:14s} {str(params):18s} S={m.n_states:<7d} A={m.n_actions} "
                  f"{'sparse' if m.is_sparse else 'dense '}  {rate:10.3g} transitions/s "
                  f"({T:.3g} in {secs:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
