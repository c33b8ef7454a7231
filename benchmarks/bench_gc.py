"""Time in the garbage collector with CPython's default thresholds against :mod:`upg_theory.gc_tuning`.

Each run is one command in a fresh interpreter: ``upg-theory proofs`` and
``upg-theory verify --quick``, first with the default thresholds (the CLI's
``relax_full_collections`` replaced by a no-op), then as shipped, ``--repeat`` times alternating.
A ``gc.callbacks`` hook sums the CPU seconds spent inside collections per generation. That sum is
the stable number on a host whose speed varies from run to run (it scales with the objects
visited, not with the clock); the command's whole CPU time is printed beside it.

Usage::

    python benchmarks/bench_gc.py                # 2 repeats of each
    python benchmarks/bench_gc.py --repeat 1 --only proofs
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile

__all__ = ["run_once", "main", "COMMANDS"]

#: Benchmarked commands: name -> CLI arguments ({out} is replaced by a temporary folder).
COMMANDS = {"proofs": ["proofs"], "verify --quick": ["verify", "--quick", "--quiet", "--out", "{out}"]}

_DRIVER = r"""
import contextlib, gc, io, json, sys, time
spent, start = [0.0, 0.0, 0.0], [0.0]
count = [0, 0, 0]
def hook(phase, info):
    if phase == "start":
        start[0] = time.process_time()
    else:
        spent[info["generation"]] += time.process_time() - start[0]
        count[info["generation"]] += 1
gc.callbacks.append(hook)
from upg_theory import cli, gc_tuning
if sys.argv[1] == "default":
    gc_tuning.relax_full_collections = lambda: gc.get_threshold()
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    code = cli.main(json.loads(sys.argv[2]))
print(json.dumps({"code": code, "cpu": time.process_time(), "gc": spent, "collections": count}))
"""


def run_once(variant: str, args: list[str]) -> dict:
    """One command in a child interpreter; ``variant`` is ``"default"`` or ``"relaxed"``."""
    with tempfile.TemporaryDirectory() as tmp:
        argv = [a.replace("{out}", f"{tmp}/report") for a in args]
        proc = subprocess.run([sys.executable, "-c", _DRIVER, variant, json.dumps(argv)],
                              capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{variant} {' '.join(args)} failed: {proc.stderr.strip()[-400:]}")
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    if res["code"] not in (0, 1):  # 1: the audit found an inconsistency (still a full run)
        raise SystemExit(f"{variant} {' '.join(args)} exited {res['code']}")
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--only", choices=sorted(COMMANDS), help="one command (default: both)")
    opts = ap.parse_args(argv)
    from host_speed import describe, reference_loop_seconds

    print("before: " + describe(reference_loop_seconds()))
    for name, args in COMMANDS.items():
        if opts.only and name != opts.only:
            continue
        runs = {"default": [], "relaxed": []}
        for _ in range(opts.repeat):
            for variant in runs:
                runs[variant].append(run_once(variant, args))
        med = {v: (statistics.median(sum(r["gc"]) for r in rs), statistics.median(r["cpu"] for r in rs),
                   rs[0]["collections"][2]) for v, rs in runs.items()}
        (gd, cd, nd), (gr, cr, nr) = med["default"], med["relaxed"]
        print(f"upg-theory {name}: time in the collector {gd:.2f} -> {gr:.2f} CPU s "
              f"(ratio {gr / gd:.2f}; full collections {nd} -> {nr}); "
              f"whole command {cd:.1f} -> {cr:.1f} CPU s (host noise included)")
    print("after:  " + describe(reference_loop_seconds()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
