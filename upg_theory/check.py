"""``upg-theory check MODULE:FACTORY``: a user's estimator through verify's estimator checks.

``MODULE`` is a dotted module name (importable from the current folder or the environment) or a
path to a ``.py`` file; ``FACTORY`` a name in it: an estimator, or a callable taking no argument
that returns one. On every MDP (the built-in suite of ``verify --quick``, or ``--mdp`` files with
``--theta`` logits) the estimator's exact moments are compared with the exact gradient (eq. 5) and
with its own Monte Carlo run (:func:`upg_theory.checks.estimator_check.estimator_check`, FWER
:data:`FWER` over all MDPs), and, where it declares a family of eq. (29) (``nu_family``, or the
paper's estimators by name), its exact ``E||g||^2`` is compared with :math:`\\nu`.

Exit code 0 when every check holds, 1 when one fails (a declared-unbiased estimator is biased,
the sampler disagrees with the exact moments, or ``E||g||^2 > nu``), 2 on bad input (a module
that does not import, a factory that is missing or returns no estimator, a malformed file).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

from .errors import UserInputError
from .jsonio import dumps, ensure_writable_dir, write_text_atomic
from .testing import EXACT_RTOL as BIAS_RTOL

__all__ = ["load_factory", "run_check", "FWER", "DEFAULT_N"]

#: Family-wise error rate of all Monte Carlo comparisons of one ``check`` run.
FWER = 1e-3

#: Monte Carlo trajectories per MDP (``--n``).
DEFAULT_N = 100_000


def _import(module: str):
    path = Path(module)
    if module.endswith(".py") or path.is_file():
        if not path.is_file():
            raise UserInputError(f"estimator module {module!r} is not a file")
        spec = importlib.util.spec_from_file_location(f"_upg_check_{path.stem}", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        return mod
    return importlib.import_module(module)


def load_factory(spec: str):
    """The estimator named by ``MODULE:FACTORY`` (the factory called if it is not one).

    Raises
    ------
    UserInputError
        One line: malformed spec, a module that does not import (with its exception), a
        missing name, or a factory that returns something without ``monte_carlo``/``moments``.
    """
    module, sep, name = str(spec).rpartition(":")
    if not sep or not module or not name:
        raise UserInputError(f"estimator is {spec!r}, expected MODULE:FACTORY "
                             "(a module name or .py file, a colon, a name in it)")
    try:
        mod = _import(module)
    except UserInputError:
        raise
    except BaseException as exc:  # noqa: BLE001 -- the user's module may raise anything
        if isinstance(exc, KeyboardInterrupt):
            raise
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise UserInputError(f"cannot import {module!r}: {type(exc).__name__}: {first}") from None
    if not hasattr(mod, name):
        raise UserInputError(f"module {module!r} has no name {name!r}")
    obj = getattr(mod, name)
    if callable(obj) and not hasattr(obj, "monte_carlo"):
        try:
            obj = obj()
        except Exception as exc:  # noqa: BLE001
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise UserInputError(f"{spec}() raised {type(exc).__name__}: {first}") from None
    if not (hasattr(obj, "monte_carlo") and hasattr(obj, "moments")):
        raise UserInputError(f"{spec} gave {type(obj).__name__}, expected an estimator (an "
                             "upg_theory.estimators.Estimator, e.g. a TrajectoryEstimator)")
    return obj


def _cases(args):
    """``{name: (mdp, policy)}``: the quick suite, or the ``--mdp`` files with ``--theta``."""
    from tabular_mdps import SoftmaxPolicy

    from .verify import suite

    if args.theta and not args.mdp:
        raise UserInputError("--theta needs --mdp (the logits are for that MDP)")
    mdps = suite.build_mdps(seed=args.seed, quick=True, files=args.mdp, theta=args.theta)
    return {name: (s.mdp, SoftmaxPolicy(s.theta)) for name, s in mdps.items()}


def _one(est, name, mdp, pol, n, alpha_fw, rng) -> dict:
    from .checks.estimator_check import bound_check, estimator_check

    row = {"mdp": name, **estimator_check(est, mdp, pol, n=n, alpha_fw=alpha_fw, rng=rng)}
    row["bound"] = bound_check(est, mdp, pol, row["exact"]["second_moment"])
    failures = []
    if row["unbiased"] and row["exact"]["bias_rel"] > BIAS_RTOL and row["grad_norm"] > 0:
        failures.append(f"declared unbiased, exact relative bias {row['exact']['bias_rel']:.3g}")
    if row["test"]["verdict"] == "reject":
        failures.append(f"Monte Carlo disagrees with the exact moments ({', '.join(row['test']['rejected'][:3])})")
    if row["bound"] is not None and not row["bound"]["holds"]:
        failures.append(f"E||g||^2 / nu = {row['bound']['ratio']:.4g} > 1 (eq. 29)")
    row["failures"] = failures
    return row


def _markdown(spec: str, rows: list, fwer: float) -> str:
    lines = [f"# upg-theory check: {spec}", "",
             f"Exact moments (linear solves) vs the exact gradient (eq. 5) and vs Monte Carlo at "
             f"family-wise error rate {fwer:g} over {len(rows)} MDPs; eq. (29) where declared.", "",
             "| MDP | relative bias | MC vs exact (max \\|z\\|, critical) | E\\|\\|g\\|\\|^2 | "
             "E[length] | E\\|\\|g\\|\\|^2 / nu | verdict |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        b = r["bound"]
        lines.append(f"| {r['mdp']} | {r['exact']['bias_rel']:.3e} | {r['test']['max_abs_z']:.2f} "
                     f"({r['test']['critical_z']:.2f}) | {r['exact']['second_moment']:.6g} | "
                     f"{r['exact']['expected_length']:.6g} | "
                     f"{'-' if b is None else format(b['ratio'], '.4g')} | "
                     f"{'holds' if not r['failures'] else 'fails: ' + '; '.join(r['failures'])} |")
    return "\n".join(lines) + "\n"


def _is_own(path: Path) -> bool:
    """Whether ``path`` is absent or a file an earlier ``check`` wrote (never a link)."""
    if not (path.exists() or path.is_symlink()):
        return True
    if path.is_symlink() or not path.is_file():
        return False
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096).decode("utf-8", "replace")
    except OSError:
        return False
    if path.name == "REPORT.md":
        return head.startswith("# upg-theory check: ")
    return head.lstrip().startswith("{") and '"cases"' in head and '"estimator"' in head


def _check_targets(out: Path) -> None:
    """Refuse, before any work, to overwrite a file in ``out`` that ``check`` did not write."""
    for name in ("results.json", "REPORT.md"):
        if not _is_own(out / name):
            raise UserInputError(f"{out / name} exists and was not written by upg-theory check; "
                                 "move it or choose another --out")


def run_check(args) -> int:
    """The ``upg-theory check`` command (see module doc); returns the exit code."""
    if args.n < 2:
        raise UserInputError(f"--n is {args.n}, expected at least 2 trajectories")
    _check_targets(Path(args.out))
    est = load_factory(args.estimator)
    cases = _cases(args)
    out = ensure_writable_dir(args.out)
    seeds = np.random.SeedSequence(args.seed).spawn(len(cases))
    t0 = time.perf_counter()
    rows = [_one(est, name, mdp, pol, args.n, FWER / len(cases), np.random.default_rng(ss))
            for (name, (mdp, pol)), ss in zip(cases.items(), seeds)]
    doc = {"estimator": args.estimator, "fwer": FWER, "n": args.n, "seed": args.seed, "cases": rows}
    write_text_atomic(out / "results.json", dumps(doc))
    write_text_atomic(out / "REPORT.md", _markdown(args.estimator, rows, FWER))
    failed = [r for r in rows if r["failures"]]
    for r in rows:
        print(f"{r['mdp']:28s} {'holds' if not r['failures'] else 'FAILS: ' + '; '.join(r['failures'])}")
    print(f"\n{len(rows) - len(failed)} of {len(rows)} MDPs hold "
          f"({time.perf_counter() - t0:.1f} s); report: {out / 'REPORT.md'}")
    return 1 if failed else 0
