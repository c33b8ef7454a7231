"""Exact-moment throughput at S*A = 1000 for every estimator, against a naive pair-level baseline,
and tabular exact moments on a sparse gridworld at S*A >= 1e5.

The fast path (``upg_theory.exact_moments``) works at the state level (S x S factorisations, the
selected entries of the resolvent for tabular policies). The naive baseline transcribes the
pair-level recursions of ``docs/derivations.md`` directly: ``np.linalg.inv`` of the (S*A x S*A)
matrices ``I - c K`` and (S*A, d) unknowns ``m_g``, ``E[gR]`` (geometric horizons), or H steps of
(S*A x S*A) @ (S*A x d) products (fixed horizons). Both results are compared, and the timing ratio
is printed.

Usage::

    python benchmarks/bench_moments.py                 # S*A = 1000 as (250, 4) and (500, 2)
    python benchmarks/bench_moments.py --shapes 100x10 --gamma 0.99 --sparse-states 4000
    python benchmarks/bench_moments.py --blas-threads 0   # leave the BLAS thread count alone
    python benchmarks/bench_moments.py --shapes "" --sparse-states 0 --long-horizon 0 \
        --tabular-grid 160                             # only the S*A = 102,400 tabular line

``--tabular-grid N`` (default 160) times the tabular exact moments on an N x N slippery gridworld
(S*A = 4 N^2; block-tridiagonal selected inversion, ``tabular_mdps.selected_inverse``) with the
traced peak memory, against the former path (S unit-column SuperLU solves per resolvent), timed
in the same run on one chunk of columns at full size (scaled by S / chunk) and on smaller grids
(extrapolated by its measured exponent).

``--blas-threads`` (default 1) is applied through the environment before NumPy is imported: on a
shared or oversubscribed machine multi-threaded BLAS can be many times slower than one thread.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc

_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _parser():
    ap = argparse.ArgumentParser(description="Exact-moment throughput at S*A = 1000 vs a naive "
                                             "pair-level baseline.")
    ap.add_argument("--shapes", default="250x4,500x2", help="comma-separated SxA list")
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--no-baseline", action="store_true", help="time the exact path only")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs (exact path)")
    ap.add_argument("--sparse-states", type=int, default=2000,
                    help="also time a sparse Garnet MDP with this many states (0: skip)")
    ap.add_argument("--long-horizon", type=int, default=10000,
                    help="also time fixed-horizon GPOMDP at this H on 50x5, gamma 0.99 (0: skip)")
    ap.add_argument("--tabular-grid", type=int, default=160,
                    help="also time tabular exact moments on this N x N sparse gridworld "
                         "(S*A = 4 N^2; 0: skip)")
    ap.add_argument("--blas-threads", type=int, default=1,
                    help="BLAS threads (0: leave the environment unchanged)")
    return ap


if __name__ == "__main__":
    _ARGS = _parser().parse_args()
    if _ARGS.blas_threads > 0 and "numpy" not in sys.modules:
        for _v in _THREAD_VARS:
            os.environ[_v] = str(_ARGS.blas_threads)

import numpy as np  # noqa: E402

from tabular_mdps import SoftmaxPolicy, gridworld, random_mdp, state_action_kernel  # noqa: E402
from upg_theory import exact_moments as em  # noqa: E402


# -------------------------------------------------------------------------------- baselines
def naive_geometric(mdp, pol, alpha: float, qpgt: bool):
    """Pair-level inverses with (S*A, d) unknowns; returns (mean, E||g||^2)."""
    g = mdp.gamma
    beta, p = g ** alpha, g ** (1 - alpha)
    c = p * beta ** 2
    S, A = mdp.n_states, mdp.n_actions
    K = state_action_kernel(mdp, pol.probs)
    I = np.eye(S * A)
    Mg = np.linalg.inv(I - g * K)
    Mc = np.linalg.inv(I - c * K)
    psi = pol.scores.reshape(S * A, -1)
    r = mdp.r.ravel()
    mu0 = (mdp.rho[:, None] * pol.probs).ravel()
    Q = Mg @ r
    ER2 = Mc @ (r ** 2 + 2 * g * r * (K @ Q))
    if qpgt:
        occ = (1 - g) * (mu0 @ Mg)
        sq = np.sum(psi ** 2, axis=1)
        return (occ * Q) @ psi / (1 - g), float(occ @ (sq * ER2)) / (1 - g) ** 2
    mg = Mg @ (psi * Q[:, None])
    Kmg = K @ mg
    EgR = Mc @ (psi * ER2[:, None] + g * r[:, None] * Kmg)
    rhs = (np.sum(psi ** 2, axis=1) * ER2 + 2 * g * r * np.sum(psi * Kmg, axis=1)
           + 2 * c * np.sum(psi * (K @ EgR), axis=1))
    return mu0 @ mg, float(mu0 @ (Mc @ rhs))


def naive_fixed(mdp, pol, H: int, reinforce: bool):
    """Pair-level backward recursion with (S*A, d) unknowns; returns (mean, E||g||^2)."""
    g = mdp.gamma
    S, A = mdp.n_states, mdp.n_actions
    K = state_action_kernel(mdp, pol.probs)
    psi = pol.scores.reshape(S * A, -1)
    r = mdp.r.ravel()
    sq = np.sum(psi ** 2, axis=1)
    mu0 = (mdp.rho[:, None] * pol.probs).ravel()
    m1, m2 = np.zeros(S * A), np.zeros(S * A)
    if not reinforce:
        mg, Y, Z = np.zeros_like(psi), np.zeros_like(psi), np.zeros(S * A)
        for _ in range(H):
            Km1, Kmg, KY = K @ m1, K @ mg, K @ Y
            m2n = r * r + 2 * g * r * Km1 + g * g * (K @ m2)
            Z = (sq * m2n + 2 * g * r * np.sum(psi * Kmg, 1) + 2 * g * g * np.sum(psi * KY, 1)
                 + g * g * (K @ Z))
            Y = psi * m2n[:, None] + g * r[:, None] * Kmg + g * g * KY
            m1 = r + g * Km1
            mg = psi * m1[:, None] + g * Kmg
            m2 = m2n
        return mu0 @ mg, float(mu0 @ Z)
    B0, B1, B2 = (np.zeros_like(psi) for _ in range(3))
    C0, C1, C2 = (np.zeros(S * A) for _ in range(3))
    for _ in range(H):
        Km1, Km2 = K @ m1, K @ m2
        KB0, KB1, KB2 = K @ B0, K @ B1, K @ B2
        k0, k1, k2 = (np.sum(psi * X, 1) for X in (KB0, KB1, KB2))
        KC0, KC1, KC2 = K @ C0, K @ C1, K @ C2
        m1n = r + g * Km1
        m2n = r * r + 2 * g * r * Km1 + g * g * Km2
        B0, B1, B2 = (psi + KB0,
                      psi * m1n[:, None] + r[:, None] * KB0 + g * KB1,
                      psi * m2n[:, None] + (r * r)[:, None] * KB0 + 2 * g * r[:, None] * KB1
                      + g * g * KB2)
        C0, C1, C2 = (sq + 2 * k0 + KC0,
                      sq * m1n + 2 * (r * k0 + g * k1) + r * KC0 + g * KC1,
                      sq * m2n + 2 * (r * r * k0 + 2 * g * r * k1 + g * g * k2)
                      + r * r * KC0 + 2 * g * r * KC1 + g * g * KC2)
        m1, m2 = m1n, m2n
    return mu0 @ B1, float(mu0 @ C2)


# ------------------------------------------------------------------------------------ timing
def timed(fn, repeat: int = 1):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def cases(H: int):
    return [
        ("ugpomdp", lambda m, p: em.alpha_ugpomdp_moments(m, p, 0.0),
         lambda m, p: naive_geometric(m, p, 0.0, False)),
        ("alpha_ugpomdp(0.5)", lambda m, p: em.alpha_ugpomdp_moments(m, p, 0.5),
         lambda m, p: naive_geometric(m, p, 0.5, False)),
        ("qpgt", lambda m, p: em.alpha_qpgt_moments(m, p, 0.0),
         lambda m, p: naive_geometric(m, p, 0.0, True)),
        ("rpg", lambda m, p: em.alpha_qpgt_moments(m, p, 0.5),
         lambda m, p: naive_geometric(m, p, 0.5, True)),
        (f"gpomdp(H={H})", lambda m, p: em.gpomdp_moments(m, p, H),
         lambda m, p: naive_fixed(m, p, H, False)),
        (f"reinforce(H={H})", lambda m, p: em.reinforce_moments(m, p, H),
         lambda m, p: naive_fixed(m, p, H, True)),
    ]


def run_dense(S: int, A: int, gamma: float, baseline: bool, repeat: int):
    mdp = random_mdp(S, A, gamma=gamma, rng=0)
    pol = SoftmaxPolicy(np.random.default_rng(1).standard_normal((S, A)))
    H = int(round(1.0 / (1.0 - gamma)))
    print(f"\nS={S} A={A} (S*A={S * A}, d={S * A}) dense, gamma={gamma}")
    print(f"  {'estimator':<20} {'exact [s]':>10} {'naive [s]':>10} {'ratio':>8} {'max rel diff':>13}")
    for name, fast, slow in cases(H):
        t_fast, m = timed(lambda: fast(mdp, pol), repeat)
        if baseline:
            t_slow, (mean, second) = timed(lambda: slow(mdp, pol))
            diff = max(np.linalg.norm(m.mean - mean) / max(np.linalg.norm(mean), 1e-300),
                       abs(m.second_moment - second) / abs(second))
            print(f"  {name:<20} {t_fast:10.3f} {t_slow:10.3f} {t_slow / t_fast:8.1f} {diff:13.2e}")
        else:
            print(f"  {name:<20} {t_fast:10.3f} {'-':>10} {'-':>8} {'-':>13}")


def run_sparse(S: int, A: int, gamma: float, branching: int, repeat: int):
    mdp = random_mdp(S, A, gamma=gamma, branching=branching, rng=0, sparse=True)
    pol = SoftmaxPolicy(np.random.default_rng(1).standard_normal((S, A)))
    print(f"\nS={S} A={A} sparse (branching {branching}), gamma={gamma}: exact only")
    for name, fast, _ in cases(int(round(1.0 / (1.0 - gamma))))[:4]:
        t_fast, m = timed(lambda: fast(mdp, pol), repeat)
        print(f"  {name:<20} {t_fast:10.3f}   E||g||^2 = {m.second_moment:.6g}")


def run_long_horizon(H: int, repeat: int):
    """Fixed-horizon GPOMDP at a long horizon: lag sums by FFT (now) vs lag by lag (the former
    O(H^2) summation, forced through ``DIRECT_LAG_SUM_MAX``), all horizons 0..H; and
    ``gpomdp_moments(H)``, which stops at ``rounding_horizon(gamma)``."""
    mdp = random_mdp(50, 5, gamma=0.99, rng=0)
    pol = SoftmaxPolicy(np.random.default_rng(1).standard_normal((50, 5)))
    print(f"\nfixed horizon H={H}, S=50 A=5 dense, gamma=0.99")
    t_single, m = timed(lambda: em.gpomdp_moments(mdp, pol, H), repeat)
    print(f"  gpomdp_moments(H)            {t_single:8.3f} s  (computed at min(H, "
          f"{em.rounding_horizon(0.99)}))")
    t_fft, (_, sec_fft) = timed(lambda: em.gpomdp_moments_by_horizon(mdp, pol, H), 1)
    saved = em.DIRECT_LAG_SUM_MAX
    em.DIRECT_LAG_SUM_MAX = H          # every lag sum formed lag by lag
    try:
        t_dir, (_, sec_dir) = timed(lambda: em.gpomdp_moments_by_horizon(mdp, pol, H), 1)
    finally:
        em.DIRECT_LAG_SUM_MAX = saved
    print(f"  all horizons, FFT lag sums   {t_fft:8.3f} s | lag by lag (former) {t_dir:8.3f} s | "
          f"ratio {t_dir / t_fft:.1f} | max rel diff {np.max(np.abs(sec_fft - sec_dir)) / np.max(sec_dir):.1e}")


def _grid_case(n: int, gamma: float):
    mdp = gridworld(n, slip=0.1, gamma=gamma, sparse=True)
    S, A = mdp.n_states, mdp.n_actions
    mdp = mdp.with_rewards(np.random.default_rng(2).uniform(-1.0, 1.0, (S, A)))
    return mdp, SoftmaxPolicy(np.random.default_rng(1).standard_normal((S, A)))


def _traced(fn):
    """``(seconds, result, peak traced MiB)`` of one call."""
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    finally:
        tracemalloc.stop()
    return dt, out, peak


def _column_path(fn):
    """Run ``fn`` on the former column path: S unit-column SuperLU solves per resolvent."""
    saved = em.SELECTED_INVERSE_MAX_FLOPS, em.DENSE_FACTOR_MAX_STATES
    em.SELECTED_INVERSE_MAX_FLOPS, em.DENSE_FACTOR_MAX_STATES = 0.0, 0
    try:
        return fn()
    finally:
        em.SELECTED_INVERSE_MAX_FLOPS, em.DENSE_FACTOR_MAX_STATES = saved


def run_tabular_sparse(n: int, gamma: float, repeat: int, small=(40, 56)):
    """Tabular exact moments on an n x n sparse gridworld; the column path on smaller grids,
    extrapolated to n by its measured exponent in S, as the baseline of the same run."""
    mdp, pol = _grid_case(n, gamma)
    S, A = mdp.n_states, mdp.n_actions
    print(f"\ntabular softmax policy, {n}x{n} slippery gridworld (S={S}, A={A}, S*A={S * A}, "
          f"d={S * A}) sparse, gamma={gamma}")
    H = int(round(1.0 / (1.0 - gamma)))
    rows = [("ugpomdp", lambda m, p: em.alpha_ugpomdp_moments(m, p, 0.0)),
            ("alpha_ugpomdp(0.5)", lambda m, p: em.alpha_ugpomdp_moments(m, p, 0.5)),
            ("qpgt", lambda m, p: em.alpha_qpgt_moments(m, p, 0.0)),
            ("rpg", lambda m, p: em.alpha_qpgt_moments(m, p, 0.5)),
            (f"gpomdp(H={H})", lambda m, p: em.gpomdp_moments(m, p, H)),
            (f"reinforce(H={H})", lambda m, p: em.reinforce_moments(m, p, H))]
    times = {}
    for name, fn in rows:
        dt, m = timed(lambda: fn(mdp, pol), repeat)
        peak = _traced(lambda: fn(mdp, pol))[2]          # a separate run: tracing costs time
        times[name] = dt
        bias = np.max(np.abs(m.mean - m.gradient)) / np.max(np.abs(m.gradient))
        print(f"  {name:<20} {dt:8.2f} s  peak {peak:5.0f} MiB  E||g||^2 = {m.second_moment:<10.6g}"
              f" max|E g - G|/max|G| = {bias:.1e}")
    print(f"  (peak: traced NumPy/Python memory; one S x S float64 array would take "
          f"{S * S * 8 / 2 ** 30:.1f} GiB; GPOMDP/REINFORCE carry their truncation bias)")
    # baseline: the column path on smaller grids, exponent fitted in S
    fn = rows[1][1]
    pts = []
    for k in small:
        m_k, p_k = _grid_case(k, gamma)
        t_col, ref = timed(lambda: _column_path(lambda: fn(m_k, p_k)))
        t_sel, new = timed(lambda: fn(m_k, p_k), repeat)
        diff = abs(new.second_moment - ref.second_moment) / abs(ref.second_moment)
        pts.append((m_k.n_states, t_col))
        print(f"  column path {k}x{k} (S={m_k.n_states}): {t_col:7.2f} s | selected inversion "
              f"{t_sel:6.3f} s | ratio {t_col / t_sel:6.1f} | rel diff E||g||^2 {diff:.1e}")
    (s0, t0), (s1, t1) = pts
    expo = np.log(t1 / t0) / np.log(s1 / s0)
    t_extra = t1 * (S / s1) ** expo
    t_chunk, m = _column_chunk_time(mdp, pol, 0.5)
    t_cols = t_chunk * S / m
    name = rows[1][0]
    print(f"  column path at S={S}: one chunk of {m} unit columns (3 SuperLU resolvent solves) "
          f"{t_chunk:.2f} s -> {t_cols:.0f} s for all S columns")
    print(f"  {name} at S*A={S * A}: selected inversion {times[name]:.2f} s vs column path "
          f"~{t_cols:.0f} s (per-chunk, same S; ~{t_extra:.0f} s extrapolated as S^{expo:.2f} "
          f"from S={s0}, {s1}): ratio {t_cols / times[name]:.0f} (per-chunk), "
          f"{t_extra / times[name]:.0f} (extrapolated)")


def _column_chunk_time(mdp, pol, alpha: float):
    """Seconds of the column path's first chunk of states at full size, and its column count."""
    model = em._Model(mdp, pol)
    hz = em.geometric_horizon(mdp.gamma, alpha)
    res_g = em._factor(model, mdp.gamma, densify=False)
    res_c = em._factor(model, hz.c, densify=False)
    sc = em._TabularScores(model, pol)
    sc.chunks = sc.chunks[:1]
    t, _ = timed(lambda: em._selected_columns(model, sc, res_g, res_c, False))
    return t, sc.chunks[0][1] - sc.chunks[0][0]


def main(args):
    threads = {v: os.environ.get(v, "unset") for v in _THREAD_VARS}
    print("BLAS threads:", ", ".join(f"{k}={v}" for k, v in threads.items()),
          f"| cpus={os.cpu_count()}")
    for shape in filter(None, args.shapes.split(",")):
        S, A = (int(v) for v in shape.lower().split("x"))
        run_dense(S, A, args.gamma, not args.no_baseline, args.repeat)
    if args.sparse_states:
        run_sparse(args.sparse_states, 2, args.gamma, 5, 1)
    if args.long_horizon:
        run_long_horizon(args.long_horizon, args.repeat)
    if args.tabular_grid:
        run_tabular_sparse(args.tabular_grid, 0.9, args.repeat)


if __name__ == "__main__":
    main(_ARGS)
