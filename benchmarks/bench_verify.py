"""Stage breakdown of ``upg-theory verify`` (wall and CPU seconds) from one run and its ``timings.json``.

Run: ``python benchmarks/bench_verify.py [--quick] [--jobs 2] [--out DIR]``

The command runs in a child process; its CPU seconds (user + system, all worker processes
included) come from ``resource.getrusage(RUSAGE_CHILDREN)``. ``timings.json`` gives the seconds of
every case; they are summed by kind (the part of the case id before the first dot: estimator,
bounds, smoothness, mse_budget, convergence, tightness, proofs); ``total_seconds`` spans the cases,
the figures and the report, and the rest of the wall time is start-up (imports, the MDP suite).

Targets (CPU seconds on 2 cores): ``verify`` <= 45, ``verify --quick`` <= 15.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

__all__ = ["run", "main"]

TARGETS = {False: 45.0, True: 15.0}


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run(out: Path, quick: bool, jobs: int) -> dict:
    """Run ``upg-theory verify`` once; returns wall, CPU and per-kind case seconds."""
    cmd = [sys.executable, "-m", "upg_theory.cli", "verify", "--out", str(out), "--quiet",
           "--jobs", str(jobs)] + (["--quick"] if quick else [])
    cpu0, t0 = _cpu_children(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
    if proc.returncode not in (0, 1):  # 1: the audit found an inconsistency (still a full run)
        raise SystemExit(f"verify failed ({proc.returncode}): {proc.stderr.strip()[-400:]}")
    timings = json.loads((out / "timings.json").read_text())
    by_kind: dict = defaultdict(float)
    for case, sec in timings["cases"].items():
        by_kind[case.split(".", 1)[0]] += float(sec)
    return {"wall": wall, "cpu": cpu, "cases_wall": float(timings["total_seconds"]),
            "by_kind": dict(sorted(by_kind.items(), key=lambda kv: -kv[1]))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="report folder (default: a temp dir)")
    args = ap.parse_args(argv)
    from host_speed import describe, reference_loop_seconds

    print("before: " + describe(reference_loop_seconds()))
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "report"
        res = run(out, args.quick, args.jobs)
    label = "verify --quick" if args.quick else "verify"
    print(f"upg-theory {label} --jobs {args.jobs}: wall {res['wall']:.1f} s, "
          f"CPU {res['cpu']:.1f} s (target <= {TARGETS[args.quick]:.0f} CPU s: "
          f"{'met' if res['cpu'] <= TARGETS[args.quick] else 'NOT met'})")
    print(f"  cases + figures + report (wall)     {res['cases_wall']:7.1f} s  (timings.json total)")
    print(f"  start-up (wall)                     {res['wall'] - res['cases_wall']:7.1f} s")
    print("  case seconds by kind (summed over cases; run in parallel with --jobs):")
    for kind, sec in res["by_kind"].items():
        print(f"    {kind:14s} {sec:7.1f} s")
    print("after:  " + describe(reference_loop_seconds()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
