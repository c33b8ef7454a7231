"""Full-size runs of the five checks of :mod:`upg_theory.checks`, written as CSV and JSON tables.

Usage::

    python benchmarks/full_checks.py OUT_DIR [--seed 0] [--quick] [--tightness-seconds 300]
                                     [--only second_moment,tightness,smoothness,convergence,mse_budget]

For each check ``<name>`` the folder receives ``<name>.json`` (the full result, ``to_dict()``) and
``<name>.csv`` (its table rows, scalar columns only); ``summary.json`` lists every verdict, the key
numbers and the wall time of each check.  Counterexamples found by the tightness search (if any)
are saved as ``counterexample_*.npz``.  Every file is written to a temporary file and renamed, so
an interrupted run leaves no half-written file.  All randomness derives from ``--seed``.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import time
from pathlib import Path

import numpy as np

from tabular_mdps import SoftmaxPolicy, random_mdp
from upg_theory import checks
from upg_theory.jsonio import dumps, ensure_writable_dir, write_text_atomic

CHECK_NAMES = ("second_moment", "tightness", "smoothness", "convergence", "mse_budget")


def _csv_text(rows) -> str:
    """Rows (dicts) as CSV; columns = scalar keys in first-seen order, nested values skipped."""
    cols = []
    for r in rows:
        for k, v in r.items():
            if k not in cols and (v is None or isinstance(v, (bool, int, float, str, np.floating, np.integer))):
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    return buf.getvalue()


def _write(out: Path, name: str, result) -> None:
    write_text_atomic(out / f"{name}.json", dumps(result.to_dict()))
    write_text_atomic(out / f"{name}.csv", _csv_text(result.to_dict()["rows"]))


def _convergence_mdps(rng, quick):
    specs = [(2, 2, 0.5), (3, 2, 0.8)] if quick else [(2, 2, 0.5), (3, 2, 0.8), (5, 3, 0.9)]
    return [(f"random_S{S}A{A}_g{g:g}", random_mdp(S, A, gamma=g, rng=rng), np.zeros((S, A))) for S, A, g in specs]


def run(out: Path, seed: int = 0, quick: bool = False, tightness_seconds: float = 300.0, only=None) -> dict:
    """Run the selected checks, write their tables to ``out`` and return the summary."""
    out = ensure_writable_dir(out)
    only = tuple(CHECK_NAMES if only is None else only)
    streams = dict(zip(CHECK_NAMES, np.random.default_rng(seed).spawn(len(CHECK_NAMES))))
    summary = {"seed": seed, "quick": quick, "checks": {}}

    def record(name, result, seconds, extra=None):
        _write(out, name, result)
        summary["checks"][name] = {"verdict": result.verdict, "detail": result.detail,
                                   "seconds": round(seconds, 3), **(extra or {})}
        print(f"[{name}] {result.verdict} ({seconds:.1f} s): {result.detail[:300]}", flush=True)

    if "second_moment" in only:
        t = time.perf_counter()
        rng = streams["second_moment"]
        res = checks.second_moment_suite(rng=rng, quick=quick, n_mc=20_000 if quick else 200_000,
                                         mc_max_length=50.0 if quick else 200.0, fwer=1e-3)
        record("second_moment", res, time.perf_counter() - t,
               {"worst_ratio": res.numbers["worst_ratio"],
                "worst_ratio_per_estimator": res.numbers["worst_ratio_per_estimator"],
                "n_mc_not_covering": res.numbers["n_mc_not_covering"]})
    if "tightness" in only:
        t = time.perf_counter()
        res = checks.tightness_suite(budget_seconds=tightness_seconds, rng=streams["tightness"], out_dir=out)
        record("tightness", res, time.perf_counter() - t,
               {"max_ratio_per_config": res.numbers["max_ratio_per_config"]})
    if "smoothness" in only:
        t = time.perf_counter()
        rng = streams["smoothness"]
        res = checks.smoothness_suite(checks.default_instances(rng=rng, quick=quick),
                                      n_policies=3 if quick else 10, rng=rng)
        record("smoothness", res, time.perf_counter() - t, {"worst_ratio": res.numbers["worst_ratio"]})
    if "convergence" in only:
        t = time.perf_counter()
        rng = streams["convergence"]
        results = []
        for name, mdp, theta0 in _convergence_mdps(rng, quick):
            res = checks.convergence_suite(mdp, theta0, rng=rng, m=10, K=100 if quick else 500,
                                           R=5 if quick else 20)
            results.append((name, res))
        rows = tuple({"mdp": name, **row} for name, res in results for row in res.rows)
        combined = checks.CheckResult(
            name="convergence_full", inputs={"mdps": [n for n, _ in results]},
            numbers={"worst_ratio_to_rhs": max(r["ratio_to_rhs"] for r in rows)},
            verdict=checks.combine_verdicts(res.verdict for _, res in results),
            detail="; ".join(f"{n}: {res.detail}" for n, res in results), rows=rows)
        record("convergence", combined, time.perf_counter() - t,
               {"worst_ratio_to_rhs": combined.numbers["worst_ratio_to_rhs"]})
    if "mse_budget" in only:
        t = time.perf_counter()
        rng = streams["mse_budget"]
        budgets = np.logspace(2, 7, 11)
        results = []
        for S, A, g in ([(3, 2, 0.8)] if quick else [(3, 2, 0.8), (5, 3, 0.9), (8, 4, 0.95)]):
            mdp = random_mdp(S, A, gamma=g, rng=rng)
            pol = SoftmaxPolicy(rng.standard_normal((S, A)))
            results.append((f"random_S{S}A{A}_g{g:g}", checks.mse_budget(mdp, pol, budgets)))
        rows = tuple({"mdp": name, **row} for name, res in results for row in res.rows)
        combined = checks.CheckResult(
            name="mse_budget_full", inputs={"mdps": [n for n, _ in results], "budgets": budgets.tolist()},
            numbers={name: {k: v for k, v in res.numbers.items()} for name, res in results},
            verdict=checks.combine_verdicts(res.verdict for _, res in results),
            detail="; ".join(f"{n}: {res.detail}" for n, res in results), rows=rows)
        record("mse_budget", combined, time.perf_counter() - t,
               {name: {k: res.numbers.get(k) for k in ("best_unbiased_config", "crossover_budget_reference_horizon",
                                                      "crossover_budget_all_horizons")}
                for name, res in results})
    write_text_atomic(out / "summary.json", dumps(summary))
    return summary


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", help="output folder (created if needed)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--quick", action="store_true", help="smaller suites (a minute or two)")
    p.add_argument("--tightness-seconds", type=float, default=300.0,
                   help="total budget of the numerical tightness search (default 300)")
    p.add_argument("--only", help=f"comma-separated subset of {','.join(CHECK_NAMES)}")
    args = p.parse_args(argv)
    only = None
    if args.only:
        only = [s.strip() for s in args.only.split(",") if s.strip()]
        bad = [s for s in only if s not in CHECK_NAMES]
        if bad:
            print(f"full_checks: error: unknown check {bad[0]!r} (choose from {', '.join(CHECK_NAMES)})",
                  file=sys.stderr)
            return 2
    try:
        run(Path(args.out), seed=args.seed, quick=args.quick, tightness_seconds=args.tightness_seconds, only=only)
    except ValueError as exc:
        print(f"full_checks: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
