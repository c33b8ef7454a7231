"""CPU seconds of verify's smoothness and mse_budget cases as S*A grows, against the former paths.

Cases: ``random_mdp(S, 4, gamma=0.95, branching=3, rng=0)`` for S = 100, 1000, 4000 (d = S*A =
400, 4000, 16000; dense kernels up to S = 2000, CSR above, as ``random_mdp`` makes them) and a 30x30
slippery gridworld (d = 3600, gamma 0.95), each with Gaussian logits (seed 0), as ``verify --mdp``
draws them. For each case:

* ``smoothness``: ``smoothness_check`` at the case's policy on the current path (``"auto"``:
  Lanczos on Hessian-vector products above ``DENSE_HESSIAN_MAX_PARAMS``) and on the former one
  (the dense complex-step Hessian, ``d`` factorisations, and ``eigvalsh``), where ``d`` is at most
  ``--old-hessian-max-d``; the whole verify case (``smoothness_suite`` with the quick suite's
  2 extra policies) on the current path; and one exact gradient (a factorisation and two solves:
  the exact quantities' own cost).
* ``mse_budget``: ``mse_budget`` at the budgets of verify (GPOMDP over its 30-horizon grid from one
  pass, and the 13 unbiased configurations) and the former per-horizon path (one
  ``gpomdp_moments`` per horizon) up to ``--old-mse-max-d``; and the exact moments it needs,
  timed alone (GPOMDP to the largest horizon once, the unbiased configurations).

The former path's time on a case too large for it is extrapolated from its own fitted exponent
and marked ``~``. Printed: each case's CPU seconds, the ratios former / current, and the growth
exponents in d fitted (least squares on log-log) over the random-MDP series. Not part of the tests.

``--verify``: instead, the whole ``upg-theory verify --quick --mdp FILE`` (a child process, its CPU
seconds from ``getrusage``) on the random MDPs of ``--sizes``, with the current code and, with
``--previous PATH`` (a checkout of the code before, e.g. ``git worktree add /tmp/prev HEAD~1``),
the previous code in the same run; printed: CPU seconds, the ratio previous / current, the cases
the cost model shrank or refused (``meta.cost_model`` of ``results.json``) and whether the
issue's targets are met (S*A = 4000: <= 2 CPU min; 16000: <= 10 CPU min).

Usage::

    python benchmarks/bench_verify_scale.py                       # the full run (~25 CPU min)
    python benchmarks/bench_verify_scale.py --verify --sizes 100,1000,4000 --previous /tmp/prev
    python benchmarks/bench_verify_scale.py --sizes 100,1000 --grid 0 --old-mse-max-d 400
    python benchmarks/bench_verify_scale.py --only smoothness       # a few CPU minutes
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time

_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _parser():
    ap = argparse.ArgumentParser(description="smoothness and mse_budget of verify against S*A")
    ap.add_argument("--sizes", default="100,1000,4000", help="comma-separated numbers of states (A = 4)")
    ap.add_argument("--grid", type=int, default=30, help="side of the gridworld case (0: skip)")
    ap.add_argument("--old-hessian-max-d", type=int, default=400,
                    help="time the dense Hessian on the cases up to this d")
    ap.add_argument("--old-hessian-fit", default="25,50,200,400",
                    help="states of extra random MDPs (A = 4) whose dense-Hessian time fixes its exponent")
    ap.add_argument("--only", choices=("all", "smoothness", "mse_budget"), default="all")
    ap.add_argument("--old-mse-max-d", type=int, default=4000,
                    help="time the per-horizon mse_budget up to this d")
    ap.add_argument("--n-policies", type=int, default=2, help="extra policies of the smoothness case")
    ap.add_argument("--blas-threads", type=int, default=1,
                    help="BLAS threads (0: leave the environment unchanged)")
    ap.add_argument("--verify", action="store_true",
                    help="time the whole 'upg-theory verify --quick --mdp' per size instead")
    ap.add_argument("--previous", default=None,
                    help="with --verify: a checkout of the previous code, timed in the same run")
    ap.add_argument("--previous-max-sa", type=int, default=4000,
                    help="with --previous: time the previous code up to this S*A only (at 16000 it "
                         "runs dense LUs of S = 4000 for hours)")
    return ap


if __name__ == "__main__":
    _ARGS = _parser().parse_args()
    if _ARGS.blas_threads > 0 and "numpy" not in sys.modules:
        for _v in _THREAD_VARS:
            os.environ[_v] = str(_ARGS.blas_threads)

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from host_speed import describe, reference_loop_seconds  # noqa: E402
from tabular_mdps import SoftmaxPolicy, gridworld, policy_gradient, random_mdp  # noqa: E402
from upg_theory import checks, exact_moments as em  # noqa: E402
from upg_theory.checks._exact import exact_moments  # noqa: E402
from upg_theory.checks.instances import Instance  # noqa: E402

_MSE = sys.modules["upg_theory.checks.mse_budget"]
BUDGETS = [1e3, 1e4, 1e5, 1e6]            # verify's mse_budget case


def cpu(fn, *args, **kwargs):
    """``(result, CPU seconds)`` of one call."""
    t0 = time.process_time()
    out = fn(*args, **kwargs)
    return out, time.process_time() - t0


def make_cases(sizes, grid: int):
    """``[(name, mdp, theta)]``: the random MDPs of ``sizes`` states, then the gridworld."""
    cases = []
    for S in sizes:
        cases.append((f"random S={S}", random_mdp(S, 4, gamma=0.95, branching=3, rng=0)))
    if grid:
        cases.append((f"gridworld {grid}x{grid}", gridworld(grid, slip=0.1, gamma=0.95)))
    return [(n, m, np.random.default_rng(0).standard_normal((m.n_states, m.n_actions))) for n, m in cases]


@contextlib.contextmanager
def per_horizon_gpomdp():
    """mse_budget with its former GPOMDP statistics: one ``gpomdp_moments`` per horizon."""
    def former(mdp, policy, horizons, gradient=None):
        return {int(h): _MSE.estimator_statistics(mdp, policy, "gpomdp", gradient=gradient, horizon=int(h))
                for h in horizons}
    saved = _MSE.gpomdp_statistics_by_horizon
    _MSE.gpomdp_statistics_by_horizon = former
    try:
        yield
    finally:
        _MSE.gpomdp_statistics_by_horizon = saved


def exact_moments_only(mdp, pol) -> tuple[float, float]:
    """CPU seconds of the exact moments mse_budget needs, alone: GPOMDP once to the top horizon of
    the grid, and the 13 unbiased configurations."""
    top = int(max(_MSE.default_horizons(mdp.gamma).max(), round(1.0 / (1.0 - mdp.gamma))))
    _, gp_s = cpu(em.gpomdp_moments_by_horizon, mdp, pol, min(top, em.rounding_horizon(mdp.gamma)))
    t0 = time.process_time()
    for name in _MSE.UNBIASED:
        for a in (_MSE.DEFAULT_ALPHAS if name.startswith("alpha_") else [None]):
            exact_moments(name, mdp, pol, alpha=a)
    return gp_s, time.process_time() - t0


def smoothness_row(name, mdp, theta, args) -> dict:
    pol = SoftmaxPolicy(theta)
    d = theta.size
    _, grad_s = cpu(policy_gradient, mdp, pol)
    new, new_s = cpu(checks.smoothness_check, mdp, pol)
    suite, suite_s = cpu(checks.smoothness_suite, [Instance(name, mdp, theta)],
                         n_policies=args.n_policies, rng=0)
    residuals = [r["hessian_residual"] for r in suite.rows if r["hessian_residual"] is not None]
    row = {"d": d, "grad_s": grad_s, "new_s": new_s, "suite_s": suite_s, "old_s": None, "rel_diff": None,
           "method": new.numbers["hessian_method"], "residual": max(residuals, default=None)}
    if d <= args.old_hessian_max_d:
        old, row["old_s"] = cpu(checks.smoothness_check, mdp, pol, hessian_method="dense")
        ref = old.numbers["hessian_norm"]
        row["rel_diff"] = abs(ref - new.numbers["hessian_norm"]) / ref
        assert old.verdict == new.verdict, (name, old.verdict, new.verdict)
    return row


def mse_row(mdp, theta, args) -> dict:
    pol = SoftmaxPolicy(theta)
    d = theta.size
    new, new_s = cpu(checks.mse_budget, mdp, pol, BUDGETS)
    gp_s, unbiased_s = exact_moments_only(mdp, pol)
    row = {"d": d, "new_s": new_s, "gp_s": gp_s, "unbiased_s": unbiased_s, "old_s": None}
    if d <= args.old_mse_max_d:
        with per_horizon_gpomdp():
            old, row["old_s"] = cpu(checks.mse_budget, mdp, pol, BUDGETS)
        assert (old.verdict, old.detail) == (new.verdict, new.detail)
    return row


def exponent(ds, ts) -> float:
    """Least-squares slope of log t against log d (nan with fewer than two points)."""
    pts = [(np.log(d), np.log(t)) for d, t in zip(ds, ts) if t is not None and t > 0]
    if len(pts) < 2:
        return float("nan")
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def extrapolate(rows, key, fit_rows) -> None:
    """Fill ``rows[i][key]`` that were not measured from the power law fitted to ``fit_rows``."""
    pts = sorted((r["d"], r[key]) for r in fit_rows if r.get(key))
    if len(pts) < 2:
        return
    k = exponent(*zip(*pts))
    d0, t0 = pts[-1]
    for r in rows:
        if r.get(key) is None:
            r[key], r[key + "_est"] = t0 * (r["d"] / d0) ** k, True


def old_hessian_fit_rows(states, skip_d) -> list:
    """The dense Hessian's time on one policy on random MDPs of these sizes (for its exponent)."""
    out = []
    for S in states:
        if 4 * S in skip_d:
            continue
        mdp = random_mdp(S, 4, gamma=0.95, branching=3, rng=0)
        pol = SoftmaxPolicy(np.random.default_rng(0).standard_normal((S, 4)))
        out.append({"d": 4 * S, "old_s": cpu(checks.smoothness_check, mdp, pol, hessian_method="dense")[1]})
    return out


def _fmt(r, key, digits=".3g"):
    t = r.get(key)
    return "-" if t is None else ("~" if r.get(key + "_est") else "") + format(t, digits)


def _ratio(r):
    if not r["old_s"]:
        return "-"
    return ("~" if r.get("old_s_est") else "") + f"{r['old_s'] / r['new_s']:.3g}"


def report_smoothness(names, smooth, fit_old) -> None:
    print("\nsmoothness (one policy: current path vs the dense complex-step Hessian; 'case s': the verify "
          "case, 1 + n_policies policies; residual: Lanczos's largest; |diff|: relative, vs dense)")
    print(f"{'case':<18}{'d':>7}{'method':>9}{'grad s':>9}{'now s':>9}{'dense s':>11}{'ratio':>11}"
          f"{'case s':>9}{'residual':>10}{'|diff|':>9}")
    for n, r in zip(names, smooth):
        print(f"{n:<18}{r['d']:>7}{r['method']:>9}{r['grad_s']:>9.3g}{r['new_s']:>9.3g}{_fmt(r, 'old_s'):>11}"
              f"{_ratio(r):>11}{r['suite_s']:>9.3g}{_fmt(r, 'residual', '.2g'):>10}"
              f"{_fmt(r, 'rel_diff', '.1g'):>9}")
    rand = [r for n, r in zip(names, smooth) if n.startswith("random")]
    ds = [r["d"] for r in rand]
    print("growth exponents in d over the random-MDP series (d = " + ", ".join(map(str, ds)) + ")")
    for label, key in (("smoothness check, current", "new_s"), ("smoothness verify case, current", "suite_s"),
                       ("one exact gradient (factorisation)", "grad_s")):
        print(f"  {label:<38} d^{exponent(ds, [r[key] for r in rand]):.2f}")
    fit = fit_old + [r for r in rand if r["old_s"] and not r.get("old_s_est")]
    k = exponent([r["d"] for r in fit], [r["old_s"] for r in fit])
    print(f"  {'dense Hessian (former), measured':<38} d^{k:.2f} "
          f"(d = {', '.join(str(r['d']) for r in sorted(fit, key=lambda r: r['d']))})")


def report_mse(names, mse) -> None:
    print("\nmse_budget (one GPOMDP pass vs one GPOMDP recursion per horizon; the exact moments it needs "
          "timed alone: GPOMDP to the top horizon once, the 13 unbiased configurations; 'other': the rest)")
    print(f"{'case':<18}{'d':>7}{'now s':>9}{'GPOMDP s':>10}{'unbiased s':>11}{'other':>8}{'former s':>11}"
          f"{'ratio':>9}")
    for n, r in zip(names, mse):
        other = (r["new_s"] - r["gp_s"] - r["unbiased_s"]) / r["new_s"]   # noise-level: timed apart
        print(f"{n:<18}{r['d']:>7}{r['new_s']:>9.3g}{r['gp_s']:>10.3g}{r['unbiased_s']:>11.3g}{other:>8.1%}"
              f"{_fmt(r, 'old_s'):>11}{_ratio(r):>9}")
    rand = [r for n, r in zip(names, mse) if n.startswith("random")]
    ds = [r["d"] for r in rand]
    print("growth exponents in d over the random-MDP series (d = " + ", ".join(map(str, ds)) + ")")
    for label, key in (("mse_budget, current", "new_s"), ("GPOMDP moments to the top horizon", "gp_s"),
                       ("unbiased configurations' moments", "unbiased_s")):
        print(f"  {label:<38} d^{exponent(ds, [r[key] for r in rand]):.2f}")
    measured = [r for r in rand if r["old_s"] and not r.get("old_s_est")]
    k = exponent([r["d"] for r in measured], [r["old_s"] for r in measured])
    print(f"  {'mse_budget (former), measured':<38} d^{k:.2f}")


#: the issue's targets: CPU seconds of verify --quick --mdp at these S*A
VERIFY_TARGETS = {4000: 120.0, 16000: 600.0}


def verify_cpu(mdp_file: str, out: str, code: str | None) -> tuple[float, list]:
    """CPU seconds (user + system, from ``getrusage``) of one ``verify --quick --mdp`` child with
    the code of the checkout ``code`` (None: the installed one), and its cost-model notes."""
    import json
    import resource
    import shutil
    import subprocess

    shutil.rmtree(out, ignore_errors=True)
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = code
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-m", "upg_theory.cli", "verify", "--quick", "--quiet",
                    "--mdp", mdp_file, "--out", out], env=env, check=True, stdout=subprocess.DEVNULL,
                   cwd=code or os.getcwd())
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    seconds = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    with open(os.path.join(out, "results.json")) as fh:
        notes = json.load(fh)["meta"].get("cost_model", [])
    return seconds, notes


def main_verify(args) -> None:
    """The ``--verify`` mode (module doc)."""
    import tempfile

    from tabular_mdps import save_mdp

    print(describe(reference_loop_seconds()))
    tmp = tempfile.mkdtemp(prefix="bench-verify-scale-")
    print(f"{'S*A':>7}{'now CPU s':>11}{'previous':>10}{'ratio':>8}{'target':>8}  met  cost model")
    for S in [int(s) for s in args.sizes.split(",") if s]:
        path = os.path.join(tmp, f"m{4 * S}.npz")
        save_mdp(random_mdp(S, 4, gamma=0.95, branching=3, rng=0), path)
        now, notes = verify_cpu(path, os.path.join(tmp, f"now{S}"), None)
        old = (verify_cpu(path, os.path.join(tmp, f"old{S}"), args.previous)[0]
               if args.previous and 4 * S <= args.previous_max_sa else None)
        target = VERIFY_TARGETS.get(4 * S)
        met = "-" if target is None else ("yes" if now <= target else "NO")
        print(f"{4 * S:>7}{now:>11.1f}{'-' if old is None else f'{old:.1f}':>10}"
              f"{'-' if old is None else f'{old / now:.2f}':>8}{'-' if target is None else f'{target:g}':>8}"
              f"  {met:<4} {len(notes)} note(s)", flush=True)
        for n in notes:
            print(f"{'':>9}{n}")
    print(describe(reference_loop_seconds()))


def main(args) -> None:
    if args.verify:
        main_verify(args)
        return
    print(describe(reference_loop_seconds()))
    cases = make_cases([int(s) for s in args.sizes.split(",") if s], args.grid)
    names = [n for n, _, _ in cases]
    smooth, mse = [], []
    for name, mdp, theta in cases:
        if args.only in ("all", "smoothness"):
            smooth.append(smoothness_row(name, mdp, theta, args))
        if args.only in ("all", "mse_budget"):
            mse.append(mse_row(mdp, theta, args))
        print(f"{name}: done", flush=True)
    if smooth:
        measured = {r["d"] for n, r in zip(names, smooth) if n.startswith("random") and r["old_s"]}
        fit_old = old_hessian_fit_rows([int(s) for s in args.old_hessian_fit.split(",") if s], measured)
        extrapolate(smooth, "old_s", fit_old + [r for n, r in zip(names, smooth)
                                                if n.startswith("random") and r["old_s"]])
        report_smoothness(names, smooth, fit_old)
    if mse:
        extrapolate(mse, "old_s", [r for n, r in zip(names, mse) if n.startswith("random") and r["old_s"]])
        report_mse(names, mse)
    print(describe(reference_loop_seconds()))


if __name__ == "__main__":
    main(_ARGS)
