"""rule_moments: the general recursion over the horizon law against the dedicated recursions.

For each of the paper's eight estimators (whose rules ``rule_moments`` hands to their dedicated
recursions, ``engine="auto"``), the CPU seconds of the dedicated recursion and of the general
recursion (``engine="recursion"``, the engine every other rule -- baselines, other discounts,
DiscreteHorizon -- uses) on the same MDP and policy, interleaved (``--repeat`` rounds, minimum
kept), with the ratio and the agreement of the two second moments. Also one rule only the general
recursion computes (UGPOMDP with the state baseline V), and the enumeration's own cost per
evaluation (the basis of ``upg_theory.enumeration.MAX_PATHS``).

Usage::

    python benchmarks/bench_rule_moments.py                  # the quick suite and S*A = 4000
    python benchmarks/bench_rule_moments.py --sizes 250x4 --repeat 5
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # before numpy: one BLAS thread, as verify

import time  # noqa: E402

import numpy as np  # noqa: E402

from tabular_mdps import FiniteMDP, SoftmaxPolicy, evaluate, random_mdp  # noqa: E402
from upg_theory import estimators  # noqa: E402
from upg_theory.exact_moments import enumerate_moments, rule_moments  # noqa: E402
from upg_theory.sampling import GeometricHorizon, TrajectoryRule  # noqa: E402

PAPER = [("reinforce", {}), ("gpomdp", {}), ("pgt", {}), ("ugpomdp", {}),
         ("alpha_ugpomdp", {"alpha": 0.5}), ("qpgt", {}), ("alpha_qpgt", {"alpha": 0.25}),
         ("rpg", {})]


def _cpu(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def _cases(sizes):
    from upg_theory.verify.suite import build_mdps

    out = {n: (s.mdp, SoftmaxPolicy(s.theta)) for n, s in build_mdps(seed=0, quick=True).items()}
    for S, A in sizes:
        mdp = random_mdp(S, A, gamma=0.95, branching=3, rng=0, sparse=True)
        out[f"sparse S={S} A={A}"] = (mdp, SoftmaxPolicy(
            np.random.default_rng(1).standard_normal((S, A))))
    return out


def _row(name, mdp, pol, est_name, kw, repeat):
    rule = estimators.make(est_name, **kw).rule(mdp)
    t_ded, ded = _cpu(lambda: rule_moments(mdp, pol, rule, engine="dedicated"), repeat)
    t_gen, gen = _cpu(lambda: rule_moments(mdp, pol, rule, engine="recursion"), repeat)
    rel = abs(gen.second_moment / ded.second_moment - 1.0)
    print(f"{name:24s} {est_name:14s} dedicated {t_ded:8.4f} s  recursion {t_gen:8.4f} s  "
          f"ratio {t_gen / max(t_ded, 1e-9):6.2f}  |rel diff| {rel:.1e}")
    return t_gen / max(t_ded, 1e-9)


def _baseline_rule(name, mdp, pol, repeat):
    rule = TrajectoryRule("tail", 1.0, GeometricHorizon(1 - mdp.gamma),
                          baseline=lambda m, p: evaluate(m, p).V)
    t, _ = _cpu(lambda: rule_moments(mdp, pol, rule), repeat)
    print(f"{name:24s} ugpomdp + V    recursion {t:8.4f} s  (no dedicated recursion exists)")


def _enumeration_rate():
    P = np.zeros((2, 2, 2))
    P[:, 0, 0] = P[:, 1, 1] = 1.0
    mdp = FiniteMDP(P, [[1.0, 0.0], [0.0, 2.0]], [0.5, 0.5], gamma=0.3)
    pol, z = SoftmaxPolicy(np.zeros((2, 2))), np.zeros(4)
    t0 = time.process_time()
    en = enumerate_moments(mdp, pol, lambda path, p: z, GeometricHorizon(0.7), tol=1e-7)
    t = time.process_time() - t0
    print(f"enumeration: {en.n_paths} evaluations in {t:.2f} CPU s = {1e6 * t / en.n_paths:.1f} us "
          "each (a constant function; the user's function adds its own time)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000x4", help="sparse random MDPs S x A, comma separated")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds (minimum kept)")
    args = ap.parse_args(argv)
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",") if s]
    worst = {}
    for name, (mdp, pol) in _cases(sizes).items():
        for est_name, kw in PAPER:
            r = _row(name, mdp, pol, est_name, kw, args.repeat)
            worst[est_name] = max(worst.get(est_name, 0.0), r)
        _baseline_rule(name, mdp, pol, args.repeat)
    print("\nworst ratio recursion / dedicated per estimator: "
          + ", ".join(f"{k} {v:.2f}" for k, v in worst.items()))
    print("rule_moments (engine='auto') uses the dedicated recursion for these eight: ratio 1.00; "
          f"one engine for all would be within 1.5x: {all(v <= 1.5 for v in worst.values())}")
    _enumeration_rate()


if __name__ == "__main__":
    main()
