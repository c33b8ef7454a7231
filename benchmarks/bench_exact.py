"""Throughput of exact policy evaluation and the exact policy gradient (eq. (5)).

Cases (defaults; target: each under 5 s on a 2-core machine):

* dense  — ``random_mdp(1000, 10)`` (Dirichlet rows), ``evaluate`` + ``policy_gradient``;
* sparse — ``random_mdp(20000, 4, branching=5)`` (Garnet, CSR), ``evaluate`` + ``policy_gradient``.

Each case is compared in the same run with a straightforward dense implementation — dense
(S, A, S) kernel, ``np.linalg.inv(I - gamma P_pi)``, dense einsums — on the largest size where
that reference finishes within ``--naive-budget`` seconds (default 60; sizes are doubled while the
cubic extrapolation of the last reference time stays within budget and the dense kernel fits in
``--naive-memory`` GB). The two results are also compared (max abs difference of J and grad J).

BLAS threads: on small shared machines a multi-threaded OpenBLAS can be far slower than one thread
for mid-sized LU (thread hand-off dominates). The script therefore sets ``OPENBLAS_NUM_THREADS``
(and the OpenMP/MKL equivalents) to ``--blas-threads`` (default 1) *before* numpy is imported,
unless the variable is already set in the environment; the setting in force is printed.

Usage::

    python benchmarks/bench_exact.py                    # full run
    python benchmarks/bench_exact.py --quick            # small sizes (smoke test)
    python benchmarks/bench_exact.py --blas-threads 2   # compare with multi-threaded BLAS
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def _blas_threads_from_argv(argv) -> str:
    for i, a in enumerate(argv):
        if a == "--blas-threads" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--blas-threads="):
            return a.split("=", 1)[1]
    return "1"


if __name__ == "__main__":  # must happen before numpy loads its BLAS
    _n = _blas_threads_from_argv(sys.argv[1:])
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, _n)

import numpy as np  # noqa: E402

from tabular_mdps import (PolicyEvaluation, SoftmaxPolicy, evaluate, policy_gradient,  # noqa: E402
                          random_mdp, resolvent, state_kernel)

__all__ = ["naive_evaluate_and_gradient", "fast_evaluate_and_gradient", "separate_factorisations",
           "shared_factorisation", "main"]


def naive_evaluate_and_gradient(mdp, pol):
    """Reference: dense kernel, explicit inverse of ``I - gamma P_pi``, dense einsums."""
    P = mdp.to_dense().P
    pi, r, g = pol.probs, mdp.r, mdp.gamma
    S = mdp.n_states
    P_pi = np.einsum("sa,sat->st", pi, P)
    M_inv = np.linalg.inv(np.eye(S) - g * P_pi)
    V = M_inv @ np.einsum("sa,sa->s", pi, r)
    Q = r + g * np.einsum("sat,t->sa", P, V)
    d = (1 - g) * mdp.rho @ M_inv
    J = mdp.rho @ V
    grad = np.einsum("s,sa,sa->sa", d, pi, Q - V[:, None]).ravel() / (1 - g)
    return J, grad


def fast_evaluate_and_gradient(mdp, pol):
    """The library path: one :class:`~tabular_mdps.PolicyEvaluation` (one factorisation)."""
    ev = PolicyEvaluation(mdp, pol)
    return ev.J, ev.gradient


def separate_factorisations(mdp, pol):
    """``evaluate`` then ``policy_gradient``: each factors ``I - gamma P_pi`` on its own."""
    return evaluate(mdp, pol).J, policy_gradient(mdp, pol)


shared_factorisation = fast_evaluate_and_gradient


def shared_vs_separate(sizes, A=10, gamma=0.9, repeat=3):
    """Print the time of V, Q, d_rho, J and grad J from one factorisation vs. two (CPU s)."""
    print("\nshared vs separate factorisation of I - gamma P_pi (J and grad J of one policy, "
          "process CPU s, best of %d)" % repeat)
    for S in sizes:
        mdp, pol, _ = _make(S, A, None, gamma, 0)
        t_sep, (J1, G1) = _timed(separate_factorisations, mdp, pol, repeat=repeat, clock=time.process_time)
        t_sh, (J2, G2) = _timed(shared_factorisation, mdp, pol, repeat=repeat, clock=time.process_time)
        same = J1 == J2 and np.array_equal(G1, G2)
        print(f"    S={S:5d} A={A}: separate {t_sep:7.3f} s, shared {t_sh:7.3f} s, "
              f"speed-up x{t_sep / t_sh:.2f} (results {'identical' if same else 'DIFFER'})")


def _timed(fn, *args, repeat: int = 1, clock=time.perf_counter):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = clock()
        out = fn(*args)
        best = min(best, clock() - t0)
    return best, out


def _make(S, A, branching, gamma, seed):
    t0 = time.perf_counter()
    mdp = random_mdp(S, A, gamma=gamma, branching=branching, rng=seed)
    gen = time.perf_counter() - t0
    pol = SoftmaxPolicy(np.random.default_rng(seed + 1).standard_normal((S, A)))
    return mdp, pol, gen


def _naive_sizes(S_target, A, budget, mem_gb, start):
    """Yield sizes S = start, 2 start, ... (capped at S_target) while predicted time/memory fit."""
    S, last = start, None
    while S <= S_target:
        if S * A * S * 8 * 2.5 / 1e9 > mem_gb:        # dense kernel + einsum temporaries
            return
        if last is not None:
            S_prev, t_prev = last
            if t_prev * (S / S_prev) ** 3 > budget:
                return
        t = yield S
        last = (S, t)
        if S == S_target:
            return
        S = min(2 * S, S_target)


def run_case(name, S, A, branching, gamma, naive_budget, naive_mem, seed=0, naive_start=None):
    mdp, pol, gen = _make(S, A, branching, gamma, seed)
    resolvent_method = resolvent(state_kernel(mdp, pol.probs), gamma).method if mdp.is_sparse else "lu"
    t_fast, (J, G) = _timed(fast_evaluate_and_gradient, mdp, pol, repeat=3)
    status = "OK" if t_fast < 5.0 else "SLOW (target 5 s)"
    print(f"[{name}] S={S} A={A} branching={branching} gamma={gamma} "
          f"({'CSR' if mdp.is_sparse else 'dense'}, solver: {resolvent_method})")
    print(f"    random_mdp generation        {gen:8.3f} s")
    print(f"    evaluate + policy_gradient   {t_fast:8.3f} s   {status}")
    # reference at the largest affordable size
    sizes = _naive_sizes(S, A, naive_budget, naive_mem, naive_start or S)
    best = None
    try:
        size = next(sizes)
        while True:
            m2, p2, _ = (mdp, pol, 0.0) if size == S else _make(size, A, branching, gamma, seed)
            t_naive, (Jn, Gn) = _timed(naive_evaluate_and_gradient, m2, p2)
            t_lib, (Jl, Gl) = (t_fast, (J, G)) if size == S else _timed(fast_evaluate_and_gradient,
                                                                         m2, p2, repeat=3)
            best = (size, t_naive, t_lib, abs(Jn - Jl), np.max(np.abs(Gn - Gl)))
            size = sizes.send(t_naive)
    except StopIteration:
        pass
    if best is None:
        print("    naive dense reference        skipped (does not fit the time/memory budget)")
    else:
        size, t_naive, t_lib, dJ, dG = best
        print(f"    naive dense reference        {t_naive:8.3f} s   at S={size} "
              f"(library there: {t_lib:.3f} s, speed-up x{t_naive / t_lib:.1f}; "
              f"|dJ| = {dJ:.1e}, max|dG| = {dG:.1e})")
    return t_fast


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    ap.add_argument("--gamma", type=float, default=0.9)
    ap.add_argument("--naive-budget", type=float, default=60.0, help="seconds (default 60)")
    ap.add_argument("--naive-memory", type=float, default=8.0, help="GB (default 8)")
    ap.add_argument("--blas-threads", default="1",
                    help="BLAS threads, applied before numpy loads (default 1)")
    args = ap.parse_args(argv)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"cores available: {cores}")
    if args.quick:
        cases = [("dense", 200, 5, None, 200), ("sparse", 3000, 4, 5, 750)]
    else:
        cases = [("dense", 1000, 10, None, 1000), ("sparse", 20_000, 4, 5, 2500)]
    for name, S, A, k, start in cases:
        run_case(name, S, A, k, args.gamma, args.naive_budget, args.naive_memory, naive_start=start)
    shared_vs_separate((300, 600) if args.quick else (1000, 2000, 3000), gamma=args.gamma)


if __name__ == "__main__":
    main()
