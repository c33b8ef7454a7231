"""CPU time of the symbolic audit (``upg-theory proofs``) against its previous decision routes.

Each variant runs the same checks in a fresh interpreter (so each pays the sympy import and starts
with cold caches, as ``upg-theory proofs`` does), ``--repeat`` times, alternating:

* ``reference``    -- the same checks with the decision routes the audit used before
  (:func:`reference_routes`): identities by ``cancel(together(lhs - rhs))``, the positivity
  argument on the cancelled form with every numerator expanded by :func:`sympy.expand`, series
  summed whole by :func:`sympy.summation`, no memoisation of verdicts, sums, printed statements or
  limits, and sympy's and mpmath's pure-Python integers;
* ``audit-python`` -- :func:`proofs_check.run_all` as shipped, with pure-Python integers
  (``SYMPY_GROUND_TYPES=python``, ``MPMATH_NOGMPY=1``: an install without the ``fast`` extra);
* ``audit``        -- :func:`proofs_check.run_all` as installed (gmpy2 integers with the extra);
* ``command``      -- the whole ``upg-theory proofs`` command (start-up, audit, table).

CPU seconds are user + system time of the child (``resource.getrusage``), medians over the
repeats.  The script prints them, the ratios to the reference, and the targets: the command <= 6
CPU-s on a 2-core machine, the audit at most half the reference.  It also checks that every audit
variant gives every finding the same verdict (status, factor, readings) as the reference, so the
ratios compare equal work.

Usage::

    python benchmarks/bench_proofs.py               # 3 repeats of each
    python benchmarks/bench_proofs.py --repeat 1
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys

__all__ = ["reference_routes", "run_variant", "main", "VARIANTS", "TARGET_CPU_SECONDS", "TARGET_RATIO"]

#: Target of issue 13 for ``upg-theory proofs`` on a 2-core machine, CPU seconds.
TARGET_CPU_SECONDS = 6.0
#: The same target as a fraction of the reference run (12 CPU-s when it was set).
TARGET_RATIO = 0.5


def reference_routes() -> None:
    """Install the audit's previous decision routes (call before running any check).

    Only *how* a claim is decided changes; every check, expression and grid stays the same.
    """
    import sympy as sp

    from proofs_check import bounds_agreement, figures_claims, lemma7, lemmas12, memo, notation, theorem8
    from proofs_check import primitives as pr

    pr._STRATEGIES = (
        ("cancel(together(.))", lambda e: sp.cancel(sp.together(e))),
        ("cancel(expand_power_exp(expand(.)))",
         lambda e: sp.cancel(sp.expand_power_exp(sp.expand(sp.expand_power_base(e, force=True))))),
    )

    def positivity(diff, domain):
        if not domain.to_positive:
            return None, ""
        e = diff.subs(domain.to_positive)
        new_syms = set().union(*(sp.sympify(v).free_symbols for v in domain.to_positive.values()))
        allowed = new_syms | set(domain.positive_parameters)
        num, den = sp.fraction(sp.cancel(sp.together(e)))
        free = num.free_symbols | den.free_symbols
        if not free <= allowed or not all(s.is_positive for s in free):
            return None, ""
        gens = sorted(free, key=str)
        if not gens:
            value = sp.nsimplify(num / den)
            return (1 if value > 0 else (-1 if value < 0 else 0)), ""
        try:
            sn, sd = pr._expanded_sign(num, gens), pr._expanded_sign(den, gens)
        except (sp.PolynomialError, sp.GeneratorsNeeded):
            return None, ""
        if sn is None or sd is None or sd == 0:
            return None, ""
        return sn * sd, ", ".join(f"{k} = {v}" for k, v in domain.to_positive.items())

    def whole_sum(summand, var, lower, upper, domain):
        return pr.strip_convergence_conditions(sp.summation(sp.expand(summand), (var, lower, upper)), domain)

    pr._positivity = positivity
    pr._ring_polynomial = lambda poly_expr, gens: None  # every coefficient sign by Poly(expand(.))
    for mod in (pr, lemma7, lemmas12, theorem8):
        mod.sympy_sum = whole_sum
    memo.MEMO_SIZE = 0  # every verdict is decided afresh
    pr._power_series_sum = pr._power_series_sum.__wrapped__
    notation._sstr = notation._sstr.__wrapped__
    figures_claims._psi_limit = figures_claims._psi_limit.__wrapped__
    figures_claims._log = figures_claims._log.__wrapped__
    bounds_agreement.sample_points = bounds_agreement.sample_points.__wrapped__


def _child(variant: str) -> None:
    """Run the whole audit in this process and print its verdicts and CPU seconds as JSON."""
    if variant == "reference":
        reference_routes()
    from proofs_check import run_all

    findings = run_all()
    use = resource.getrusage(resource.RUSAGE_SELF)
    verdicts = [[f.id, f.status, f.factor, [[r.label, r.status, r.factor] for r in f.readings]] for f in findings]
    print(json.dumps({"cpu": use.ru_utime + use.ru_stime, "verdicts": verdicts}))


_PYTHON_INTEGERS = {"SYMPY_GROUND_TYPES": "python", "MPMATH_NOGMPY": "1"}


def _environment(python_integers: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in _PYTHON_INTEGERS}
    return {**env, **_PYTHON_INTEGERS} if python_integers else env


def run_variant(variant: str) -> dict:
    """``{"cpu": seconds, "verdicts": [...]}`` of one fresh-interpreter run of ``variant``."""
    here = os.path.dirname(os.path.abspath(__file__))
    if variant == "command":
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-m", "upg_theory.cli", "proofs"], capture_output=True, check=True,
                       env=_environment(False))
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        return {"cpu": after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, "verdicts": None}
    inner = "reference" if variant == "reference" else "audit"
    code = f"import sys; sys.path.insert(0, {here!r}); import bench_proofs; bench_proofs._child({inner!r})"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=_environment(variant != "audit"))
    return json.loads(out.stdout.strip().splitlines()[-1])


VARIANTS = ("reference", "audit-python", "audit", "command")


def main(argv=None) -> int:
    """Print the CPU seconds of every variant, the ratios and the targets; 1 if verdicts differ."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs of each variant (medians are reported)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        print("bench_proofs: --repeat must be >= 1", file=sys.stderr)
        return 2
    from host_speed import describe, reference_loop_seconds

    print("before: " + describe(reference_loop_seconds()))
    cpu = {v: [] for v in VARIANTS}
    verdicts = {}
    for _ in range(args.repeat):
        for variant in VARIANTS:
            res = run_variant(variant)
            cpu[variant].append(res["cpu"])
            verdicts[variant] = res["verdicts"]
    med = {v: statistics.median(c) for v, c in cpu.items()}
    for v in VARIANTS:
        ratio = "" if v == "reference" else f"  ratio to reference {med[v] / med['reference']:.3f}"
        print(f"{v:13s}: {med[v]:6.2f} CPU-s (median of {args.repeat}: {', '.join(f'{c:.2f}' for c in cpu[v])}){ratio}")
    ratio = med["audit"] / med["reference"]
    print(f"audit / reference  : {ratio:6.3f}  (target <= {TARGET_RATIO}: {'met' if ratio <= TARGET_RATIO else 'NOT met'})")
    print(f"upg-theory proofs  : {med['command']:6.2f} CPU-s  (target <= {TARGET_CPU_SECONDS:g}: "
          f"{'met' if med['command'] <= TARGET_CPU_SECONDS else 'NOT met'})")
    same = verdicts["audit"] == verdicts["reference"] == verdicts["audit-python"]
    print("after:  " + describe(reference_loop_seconds()))
    print(f"verdicts of the {len(verdicts['audit'])} findings: {'identical' if same else 'DIFFERENT'} in every variant")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
