"""Throughput of the vectorised trajectory engine against the RNG ceiling and a per-step loop.

Run: ``python benchmarks/bench_sampling.py [--scale 1.0] [--repeat 3] [--backends numpy,numba] [--pg-step]``

In one run, in process CPU seconds (the machine may be shared; ratios taken in one run are what
count), it prints

* the raw random-number rate ``Generator.random(out=buf)`` (float64 uniforms per second): the
  ceiling of an engine needing one uniform per transition;
* for each engine backend (``numpy``; ``numba`` when installed), the rate (transitions = state-action
  pairs visited, per second) of ``monte_carlo`` of every registered estimator -- gradient
  estimates and their streaming moments included -- on a dense 50 x 5 MDP at gamma = 0.99 and on
  a dense 200 x 8 MDP at gamma = 0.9, and the ratio numba / numpy (the two give bitwise the same
  results, so they do the same work);
* a straightforward per-step Python loop (``rng.choice`` for every state and action, the score of
  every step added to a running sum: Algorithm 2) on the first MDP;
* the two target ratios for the best available backend: UGPOMDP rate / RNG rate on 50 x 5
  (target >= 0.06) and on 200 x 8 (target >= 0.02). Each ratio is the best over ``--repeat``
  pairs of back-to-back measurements (RNG, then engine), so a burst of load from other processes
  affects both sides of a pair;
* the cold compile time of the numba kernels: CPU seconds of a child process that runs every
  kernel once with an empty numba cache, minus the same run with the cache filled;
* with ``--pg-step`` (only that section), the CPU time of one PG iteration -- a new policy, its
  sampler and a batch of :data:`PG_BATCH` UGPOMDP trajectories, then the step ``theta += eta g``
  -- on ``random_mdp(1000, 4, gamma=0.95, branching=3)``: with the per-MDP tables kept
  (:func:`upg_theory.sampling.kernel_tables`, as the engine runs) and with the kernel's compiled
  table dropped before every iterate (as it was rebuilt per policy before), and their ratio.

BLAS is limited to one thread before numpy loads (the engine uses no BLAS; the exact quantities of
the setup do), unless ``OPENBLAS_NUM_THREADS`` is already set.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

if __name__ == "__main__":  # before numpy loads its BLAS
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from tabular_mdps import SoftmaxPolicy, random_mdp  # noqa: E402
from upg_theory import estimators  # noqa: E402
from upg_theory.sampling import resolve_backend  # noqa: E402

__all__ = ["raw_random_rate", "engine_rate", "loop_rate", "cold_compile_seconds", "pg_step_seconds",
           "main"]

CLOCK = time.process_time

#: (label, S, A, gamma, trajectories at --scale 1) of the two benchmark MDPs
CASES = (("50x5 g0.99", 50, 5, 0.99, 60_000), ("200x8 g0.9", 200, 8, 0.9, 300_000))
#: (registry name, parameters) of every estimator timed
ESTIMATORS = (("ugpomdp", {}), ("alpha_ugpomdp", {"alpha": 0.5}), ("qpgt", {}),
              ("alpha_qpgt", {"alpha": 0.5}), ("rpg", {}), ("gpomdp", {}), ("pgt", {}),
              ("reinforce", {}))
TARGETS = {"50x5 g0.99": 0.06, "200x8 g0.9": 0.02}
#: trajectories per PG batch and iterations timed in the ``--pg-step`` section
PG_BATCH, PG_ITERATIONS = 4, 200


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


#: a child process that calls every compiled kernel once (all modes, kinds, dense and CSR W)
_COMPILE_PROBE = """
from upg_theory import estimators
from tabular_mdps import SoftmaxPolicy, random_mdp
import numpy as np
small = random_mdp(4, 3, gamma=0.8, rng=0)
big = random_mdp(300, 4, gamma=0.8, branching=3, rng=0, sparse=True)
for mdp in (small, big, small.with_rewards(np.ones((4, 3, 4)))):
    pol = SoftmaxPolicy(np.zeros((mdp.n_states, mdp.n_actions)))
    for name in ("ugpomdp", "reinforce", "qpgt"):
        for method in ("joint", "two_stage"):
            est = estimators.make(name, backend="numba")
            est = estimators.TrajectoryEstimator(name, est.rule, method=method, backend="numba")
            est.monte_carlo(mdp, pol, 300, rng=0)
"""


def cold_compile_seconds() -> tuple[float, float]:
    """(cold, warm) child-process CPU seconds of :data:`_COMPILE_PROBE` with an empty, then a
    filled, numba cache (``NUMBA_CACHE_DIR`` in a temporary directory)."""
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, check=True)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            out.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return out[0], out[1]


def _case(label, S, A, gamma, n, repeat, backends):
    mdp = random_mdp(S, A, gamma=gamma, rng=1)
    pol = SoftmaxPolicy(np.random.default_rng(2).standard_normal((S, A)))
    out = {}
    for name, params in ESTIMATORS:
        for backend in backends:
            est = estimators.make(name, backend=backend, **params)
            est.monte_carlo(mdp, pol, 4096, rng=123)  # warm-up: tables, allocator, kernels
            best_ratio, best_rate, T = 0.0, 0.0, 0.0
            for _ in range(repeat):
                raw = raw_random_rate()
                rate, T = engine_rate(est, mdp, pol, n)
                best_ratio, best_rate = max(best_ratio, rate / raw), max(best_rate, rate)
            out[name, backend] = (best_rate, best_ratio, T)
    return mdp, pol, out


def pg_step_seconds(mdp, iterations: int = PG_ITERATIONS, rebuild: bool = False,
                    backend: str = "auto") -> float:
    """CPU seconds per PG iteration (new policy, its sampler, a batch, the step) on ``mdp``.

    ``rebuild``: drop the kernel's compiled table before every iterate, so each sampler rebuilds
    the per-MDP work (what every iterate paid before the table was kept per MDP).
    """
    from upg_theory.sampling import kernel_tables

    est = estimators.make("ugpomdp", backend=backend)
    theta = np.random.default_rng(2).standard_normal((mdp.n_states, mdp.n_actions))
    est.sample(mdp, SoftmaxPolicy(theta), PG_BATCH, rng=0)     # warm-up: tables, kernels
    tab = kernel_tables(mdp)
    t0 = CLOCK()
    for k in range(iterations):
        if rebuild:
            tab._compiled_state = None
        g = est.sample(mdp, SoftmaxPolicy(theta), PG_BATCH, rng=k).grads.mean(axis=0)
        theta = theta + 1e-3 * g.reshape(theta.shape)
    return (CLOCK() - t0) / iterations


def pg_step_section(repeat: int) -> None:
    """Print the ``--pg-step`` section (module doc): best of ``repeat`` for each mode."""
    mdp = random_mdp(1000, 4, gamma=0.95, branching=3, rng=0)
    kept = min(pg_step_seconds(mdp) for _ in range(repeat))
    rebuilt = min(pg_step_seconds(mdp, rebuild=True) for _ in range(repeat))
    print(f"PG iteration on random_mdp(1000, 4, gamma=0.95, branching=3), batch {PG_BATCH} "
          f"ugpomdp, backend {resolve_backend('auto')}, best of {repeat} x {PG_ITERATIONS}:")
    print(f"  per-MDP tables kept:              {kept * 1e3:7.2f} ms per iteration")
    print(f"  kernel's table rebuilt per policy: {rebuilt * 1e3:7.2f} ms per iteration")
    print(f"  ratio rebuilt / kept:              {rebuilt / kept:7.2f}x")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0, help="multiplies the trajectory counts")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--loop-trajectories", type=int, default=200)
    ap.add_argument("--backends", default=None,
                    help="comma-separated engine backends (default: numpy and, if installed, numba)")
    ap.add_argument("--pg-step", action="store_true",
                    help="only the PG-iteration section at S = 1000 (tables kept vs rebuilt)")
    args = ap.parse_args(argv)
    if args.pg_step:
        pg_step_section(args.repeat)
        return 0
    have_numba = resolve_backend("auto") == "numba"
    backends = (args.backends.split(",") if args.backends
                else ["numpy", "numba"] if have_numba else ["numpy"])
    for b in backends:
        resolve_backend(b)
    best = "numba" if "numba" in backends else backends[0]
    load = f", load average {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else ""
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"{os.cpu_count()} logical CPUs{load}; process CPU time, best of {args.repeat}")
    if not have_numba:
        print("numba is not installed: numpy backend only (pip install 'upg-theory[fast]')")
    raw = max(raw_random_rate() for _ in range(args.repeat))
    print(f"\nGenerator.random(out=buf): {raw:.3g} uniforms / CPU s (the ceiling)")
    ratios, rates = {}, {}
    first = None
    for label, S, A, gamma, n in CASES:
        n = max(4096, int(n * args.scale))
        mdp, pol, res = _case(label, S, A, gamma, n, args.repeat, backends)
        first = first or (mdp, pol)
        print(f"\n{label}: S = {S}, A = {A}, gamma = {gamma}, {n} trajectories per run")
        head = "".join(f" {b + ' tr/s':>13s} {'/ RNG':>7s}" for b in backends)
        both = "numba" in backends and "numpy" in backends
        print(f"  {'estimator':14s}{head}" + (f" {'numba/numpy':>12s}" if both else "")
              + f" {'transitions':>12s}")
        for name, _ in ESTIMATORS:
            cells = "".join(f" {res[name, b][0]:13.3g} {res[name, b][1]:7.4f}" for b in backends)
            speed = (f" {res[name, 'numba'][0] / res[name, 'numpy'][0]:11.2f}x" if both else "")
            print(f"  {name:14s}{cells}{speed} {res[name, best][2]:12.3g}")
        ratios[label] = res["ugpomdp", best][1]
        rates[label] = res["ugpomdp", best][0]
    loop = loop_rate(*first, args.loop_trajectories)
    ug = CASES[0][0]
    print(f"\nper-step Python loop (Algorithm 2, rng.choice), {ug}: {loop:.3g} transitions/s; "
          f"engine (ugpomdp, {best}) / loop = {rates[ug] / loop:.0f}x")
    print(f"\ntargets (ugpomdp rate / RNG rate, {best} backend, measured back to back):")
    for label, target in TARGETS.items():
        r = ratios[label]
        print(f"  {label:12s} {r:.4f}  target >= {target:.2f}: {'met' if r >= target else 'NOT met'}")
    if have_numba and "numba" in backends:
        cold, warm = cold_compile_seconds()
        print(f"\nnumba kernels, cold compile: {cold - warm:.1f} CPU s (child process {cold:.1f} s "
              f"with an empty cache, {warm:.1f} s with it filled)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
