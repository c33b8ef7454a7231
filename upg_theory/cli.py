"""The ``upg-theory`` command line.

Subcommands: ``verify`` (the whole audit, writes a report), ``figures``, ``proofs``, ``exact``,
``moments``, ``sample``. Bad input (a malformed MDP file, an unknown estimator, alpha out of range,
an unwritable output folder, ...) gives one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .errors import CaseError, UserInputError

__all__ = ["main", "build_parser", "COMMANDS"]

#: Exit codes: 0 done; 1 a check failed (the toolkit's exact and Monte Carlo answers disagree, a
#: paper-claim check no mutant kills) or an internal error; 2 bad input.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

#: Work limits checked before anything runs (the command refuses with its estimate beyond them).
MAX_MEMORY_BYTES = 1 << 30          # one array-heavy computation (fixed-horizon tables, a grid)
MAX_OPERATIONS = 1e12               # about an hour of dense linear algebra on one core
MAX_TRANSITIONS = 1e12              # Monte Carlo: about a day at 1e7 transitions per second


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show every option's default: the value, ``off`` for flags; options without a value say
    what happens by default in their own help text."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "%(default)" in text or "default" in text or action.required or \
                action.default is argparse.SUPPRESS:
            return text
        if isinstance(action, argparse._StoreTrueAction):
            return f"{text} (default: off)"
        if action.default is None:
            return text
        return f"{text} (default: %(default)s)"


def _count(text: str) -> int:
    """A positive count, also written as ``1e6``; refuses fractions and non-numbers."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not np.isfinite(x) or x != int(x):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    return int(x)


def _check_seed(seed: int) -> int:
    if seed < 0:
        raise UserInputError(f"--seed is {seed}, expected a non-negative integer")
    return seed


def _gb(nbytes: float) -> str:
    return f"{nbytes / 1e9:.3g} GB"


# ----------------------------------------------------------------------------- input helpers
def _load_mdp(path: str):
    from tabular_mdps import load_mdp

    return load_mdp(path)


def _load_policy(mdp, theta_path: str | None):
    from tabular_mdps import SoftmaxPolicy
    from tabular_mdps.io import load_theta

    if theta_path is None:
        return SoftmaxPolicy(np.zeros((mdp.n_states, mdp.n_actions)))
    return SoftmaxPolicy(load_theta(theta_path, mdp.n_states, mdp.n_actions))


def _make_estimator(args):
    from upg_theory import estimators

    params = {}
    if args.alpha is not None:
        params["alpha"] = args.alpha
    if args.horizon is not None:
        params["horizon"] = args.horizon
    return estimators.make(args.estimator, **params)


def _resolved_params(args, est, mdp) -> tuple[dict, str]:
    """The parameters the estimator runs with (defaults resolved) and a note on the defaults."""
    from upg_theory import estimators

    params = dict(est.params)
    notes = []
    if "horizon" in params and params["horizon"] is None:
        params["horizon"] = estimators.default_horizon(mdp.gamma)
        notes.append(f"horizon {params['horizon']} = round(1/(1-gamma)), the default; set --horizon")
    if "alpha" in params and args.alpha is None:
        notes.append(f"alpha {params['alpha']} is the default; set --alpha")
    return params, "; ".join(notes)


def _fixed_horizon_cost(S: int, A: int, H: int) -> tuple[float, float]:
    """``(bytes, operations)`` of the exact fixed-horizon recursions at horizon ``H``."""
    memory = 8.0 * 8 * (H + 1) * S * A     # about eight (H + 1, S, A) float64 tables
    operations = float(H) * S ** 3         # O(H S^3), see upg_theory.exact_moments
    return memory, operations


def _fits(memory: float, operations: float) -> bool:
    return memory <= MAX_MEMORY_BYTES and operations <= MAX_OPERATIONS


def _limits() -> str:
    return f"limits {_gb(MAX_MEMORY_BYTES)}, {MAX_OPERATIONS:.0e}"


def _check_fixed_horizon_cost(mdp, H: int) -> None:
    """Refuse a fixed horizon whose exact recursions would not fit in memory or time."""
    S, A = mdp.n_states, mdp.n_actions
    memory, operations = _fixed_horizon_cost(S, A, H)
    if not _fits(memory, operations):
        raise UserInputError(
            f"--horizon {H} on S={S} A={A}: the exact fixed-horizon recursions need about "
            f"{_gb(memory)} and {operations:.2g} operations ({_limits()}); use a smaller horizon")


def _peek_sizes(path: str):
    """``(S, A, gamma)`` of an MDP file read from its headers (:func:`tabular_mdps.io.peek_mdp`),
    or None when it cannot be read that way (the loader then names the problem)."""
    from tabular_mdps.io import peek_mdp

    found = peek_mdp(path)
    if found is None or not 0.0 <= found[2] < 1.0:
        return None
    return found


def _check_trajectory_length(path: str, n: int) -> None:
    """Refuse, before anything is loaded, a file on which ``check``'s Monte Carlo cannot finish.

    ``check`` runs only the user's estimator (verify's fixed-horizon estimators are not run, so
    their default-horizon recursions are not checked); the cost of its exact moments is the
    rule's own. Its ``n`` trajectories are bounded like ``sample``'s (:data:`MAX_TRANSITIONS`)
    at the discount's horizon ``round(1/(1-gamma))``, the expected length of every estimator of
    the paper up to a small factor (a billion steps at ``gamma = 1 - 1e-9``); a rule with a
    horizon of its own is the user's responsibility.
    """
    from .estimators import default_horizon

    found = _peek_sizes(path)
    if found is None:
        return
    H = default_horizon(found[2])
    transitions = float(n) * H
    if transitions > MAX_TRANSITIONS:
        raise UserInputError(
            f"{path}: --n {n} trajectories at about round(1/(1-gamma)) = {H} transitions each "
            f"(gamma = {found[2]!r}) is about {transitions:.2g} transitions, at most "
            f"{MAX_TRANSITIONS:.0e} per run; use a smaller gamma or --n")


#: Kinds of verify's cases on an MDP file that check the paper's estimators; ``smoothness``
#: (a few exact evaluations of J) fits almost any file and is not counted.
_ESTIMATOR_KINDS = ("estimator", "bounds", "mse_budget", "convergence")


def _cheapest_sizes(S: int, A: int, gamma: float) -> tuple:
    """The sizes a file of ``S`` states and ``A`` actions can have whatever its kernel holds.

    Every row of ``P`` has a nonzero, so ``nnz >= S A``: the cost model's estimates grow with
    ``nnz`` on CSR kernels and do not read it on dense ones, so a case refused at both sizes is
    refused at the file's actual size.
    """
    from .verify import cost

    return (cost.MDPSize(S, A, S * A, gamma), cost.MDPSize(S, A, S * A * S, gamma))


def _horizon_tables_fit(case, S: int, A: int, gamma: float) -> bool:
    """Whether the per-horizon tables of ``case``'s GPOMDP recursion fit :data:`MAX_MEMORY_BYTES`.

    The fixed-horizon estimator cases and ``mse_budget`` (whose grid reaches at least the
    default horizon) keep ``(H + 1)``-row tables (:func:`_fixed_horizon_cost`) that the cost
    model does not count; at ``gamma = 1 - 1e-9`` they alone need hundreds of GB.
    """
    from .estimators import default_horizon

    fixed = case.kind == "mse_budget" or (
        case.kind == "estimator" and case.params.get("estimator") in ("reinforce", "gpomdp", "pgt"))
    return not fixed or _fixed_horizon_cost(S, A, default_horizon(gamma))[0] <= MAX_MEMORY_BYTES


def _check_verify_cost(paths, args) -> None:
    """Refuse, before anything is loaded, a ``--mdp`` file on which no estimator case could run.

    The file's S, A and gamma are read from its headers; verify's cases of the file are planned
    by its cost model (:mod:`upg_theory.verify.cost`, the run's budget) at the cheapest sizes of
    :func:`_cheapest_sizes`. When every case that checks an estimator (:data:`_ESTIMATOR_KINDS`)
    is refused at both, or needs per-horizon tables beyond :data:`MAX_MEMORY_BYTES`
    (:func:`_horizon_tables_fit`), the run could audit none of them: one line naming the file,
    its cheapest case and the budget. Otherwise the cost model decides case by case once the
    file is loaded (shrunk or refused cases are listed in the report). A file that cannot be
    read this way is left to the loader. The files' suite names follow
    :func:`upg_theory.verify.suite.build_mdps` (``file<i>_<stem>``), which fix the cases' ids.
    """
    from .estimators import default_horizon
    from .verify import cost, suite
    from .verify.runner import _budget

    budget = _budget(args)
    names = [f"file{i}_{Path(p).stem}" for i, p in enumerate(paths)]
    cases = suite.build_cases(dict.fromkeys(names), quick=bool(args.quick))
    for path, name in zip(paths, names):
        found = _peek_sizes(path)
        if found is None:
            continue
        mine = [c for c in cases if c.mdp == name and c.kind in _ESTIMATOR_KINDS]
        plans = [min((cost.plan_case(c, z, budget) for z in _cheapest_sizes(*found)),
                     key=lambda p: (p.refused, p.estimate.seconds)) for c in mine]
        if not plans or not all(p.refused or not _horizon_tables_fit(p.case, *found)
                                for p in plans):
            continue
        low = min(plans, key=lambda p: p.estimate.seconds)
        S, A, gamma = found
        H = default_horizon(gamma)
        why = (f"is estimated at {low.estimate.text()} at its smallest" if low.refused else
               f"needs {_gb(_fixed_horizon_cost(S, A, H)[0])} of per-horizon tables (limit "
               f"{_gb(MAX_MEMORY_BYTES)})")
        raise UserInputError(
            f"{path}: no estimator case of verify fits on S={S} A={A} gamma={gamma!r} (default "
            f"horizon round(1/(1-gamma)) = {H}; budget {budget.seconds:g} CPU s, "
            f"{_gb(budget.bytes)} per case): the cheapest, "
            f"{low.case.id.replace(name, Path(path).stem)}, {why}; use a smaller MDP or gamma, "
            "a larger --budget, or `upg-theory moments` for one estimator")


def _check_sample_cost(args, est, mdp, params) -> None:
    from upg_theory import bounds

    if args.n < 1:
        raise UserInputError(f"--n is {args.n}, expected a positive number of trajectories")
    try:
        length = float(bounds.expected_horizon(est.name, mdp.gamma, alpha=params.get("alpha"),
                                               convention="sampled", horizon=params.get("horizon")))
    except (ValueError, KeyError, TypeError):
        length = 1.0                       # an estimator of one's own: at least one transition
    transitions = float(args.n) * length
    if transitions > MAX_TRANSITIONS:
        raise UserInputError(
            f"--n {args.n}: about {transitions:.2g} transitions ({length:.3g} per trajectory), "
            f"about {transitions / 1e7 / 3600:.2g} hours at 1e7 transitions/s; at most "
            f"{MAX_TRANSITIONS:.0e} transitions per run")


def _print_json(obj) -> None:
    from .jsonio import dumps

    print(dumps(obj))


def _emit(args, out: dict, lines) -> int:
    """Print ``out`` as JSON with ``--json``, else the human-readable ``lines``."""
    if args.json:
        _print_json(out)
    else:
        print("\n".join(lines))
    return EXIT_OK


def _estimator_inputs(args):
    """``(mdp, policy, estimator, resolved params, note)`` of the moments / sample subcommands."""
    mdp = _load_mdp(args.mdp)
    est = _make_estimator(args)
    params, note = _resolved_params(args, est, mdp)
    return mdp, _load_policy(mdp, args.theta), est, params, note


def _fmt_vec(v, width: int = 8) -> str:
    v = np.asarray(v)
    if v.size <= width:
        return np.array2string(v, precision=6, separator=", ", max_line_width=10**6)
    head = np.array2string(v[:width], precision=6, separator=", ", max_line_width=10**6)
    return f"{head[:-1]}, ... ({v.size} entries)]"


# ----------------------------------------------------------------------------- subcommands
def _cmd_exact(args) -> int:
    from tabular_mdps import els_constants, evaluate, optimal_value, policy_gradient

    mdp = _load_mdp(args.mdp)
    pol = _load_policy(mdp, args.theta)
    ev = evaluate(mdp, pol)
    grad = policy_gradient(mdp, pol)
    opt = optimal_value(mdp, method=args.optimal_method)
    G2, F = els_constants(pol)
    out = {"n_states": mdp.n_states, "n_actions": mdp.n_actions, "gamma": mdp.gamma,
           "r_max": mdp.r_max, "J": ev.J, "J_star": opt.J_star, "grad_J": grad,
           "grad_norm_sq": float(grad @ grad), "G2": G2, "F": F, "V": ev.V, "Q": ev.Q,
           "d_rho": ev.state_visitation}
    return _emit(args, out, [
        f"MDP: S={mdp.n_states} A={mdp.n_actions} gamma={mdp.gamma} r_max={mdp.r_max:.6g}",
        f"J(theta)        = {ev.J:.12g}",
        f"J*              = {opt.J_star:.12g}   (method: {args.optimal_method})",
        f"||grad J||^2    = {out['grad_norm_sq']:.12g}",
        f"G^2, F (Ass. 5) = {G2:.6g}, {F:.6g}",
        f"grad J          = {_fmt_vec(grad)}",
        f"V               = {_fmt_vec(ev.V)}",
        f"d_rho           = {_fmt_vec(ev.state_visitation)}"])


def _cmd_moments(args) -> int:
    from tabular_mdps import policy_gradient

    mdp, pol, est, params, note = _estimator_inputs(args)
    if params.get("horizon") is not None:
        _check_fixed_horizon_cost(mdp, int(params["horizon"]))
    m = est.moments(mdp, pol)
    grad = policy_gradient(mdp, pol)
    bias = np.asarray(m.mean) - grad
    out = {"estimator": est.name, "params": params, "mean": m.mean,
           "second_moment": m.second_moment, "variance": m.variance,
           "expected_length": m.expected_length, "bias_norm": float(np.linalg.norm(bias)),
           "grad_J": grad}
    lines = [f"estimator        : {est.name} {params}" + (f"   ({note})" if note else ""),
             f"E||g||^2         = {m.second_moment:.12g}",
             f"E||g - Eg||^2    = {m.variance:.12g}",
             f"E[length]        = {m.expected_length:.12g}",
             f"||E g - grad J|| = {out['bias_norm']:.3e}",
             f"E g              = {_fmt_vec(m.mean)}"]
    if getattr(args, "bound", False):
        lines += _bound_lines(est, mdp, pol, m.second_moment, out)
    return _emit(args, out, lines)


def _bound_lines(est, mdp, pol, second_moment: float, out: dict) -> list:
    """``nu`` of eq. (29) and ``E||g||^2 / nu`` (added to ``out``), or a line saying there is none."""
    from .checks.estimator_check import bound_check

    b = bound_check(est, mdp, pol, second_moment)
    out["bound"] = b
    if b is None:
        return [f"nu (eq. 29)      : none (eq. (29) bounds ugpomdp, alpha_ugpomdp, qpgt, "
                f"alpha_qpgt and rpg; not {est.name})"]
    return [f"nu (eq. 29)      = {b['nu']:.12g}   ({b['family']}, G^2 and r_max at this policy)",
            f"E||g||^2 / nu    = {b['ratio']:.6g}"]


def _cmd_sample(args) -> int:
    _check_seed(args.seed)
    mdp, pol, est, params, note = _estimator_inputs(args)
    _check_sample_cost(args, est, mdp, params)
    mc = est.monte_carlo(mdp, pol, n=args.n, rng=args.seed)
    out = {"estimator": est.name, "params": params, "n": mc.n, "seed": args.seed,
           "mean": mc.mean, "mean_se": mc.mean_se, "second_moment": mc.second_moment,
           "second_moment_se": mc.second_moment_se, "mean_length": mc.mean_length}
    return _emit(args, out, [
        f"estimator      : {est.name} {params}   n={mc.n} seed={args.seed}"
        + (f"   ({note})" if note else ""),
        f"E||g||^2 (MC)  = {mc.second_moment:.8g} +- {mc.second_moment_se:.2g} (1 s.e.)",
        f"mean length    = {mc.mean_length:.8g}",
        f"mean           = {_fmt_vec(mc.mean)}",
        f"s.e. of mean   = {_fmt_vec(mc.mean_se)}"])


def _cmd_proofs(args) -> int:
    from .jsonio import write_text_atomic
    import proofs_check

    if args.mutants and args.markdown:
        raise UserInputError("--markdown writes the findings table; it cannot be combined with --mutants")
    targets = [(flag, p) for flag, p in (("--json", args.json), ("--markdown", args.markdown))
               if p is not None]
    for flag, path in targets:          # every target checked before any work or any write
        _check_output_file(path, flag)
    if len(targets) == 2 and Path(args.json).resolve() == Path(args.markdown).resolve():
        raise UserInputError(f"--json and --markdown are the same file {args.json!r}")
    _check_prefix(args.prefix, args.mutants)
    if args.mutants:
        from proofs_check.mutants import format_mutants, mutants_summary, mutants_to_json, run_mutants

        scores = run_mutants(prefix=args.prefix)
        print(format_mutants(scores), end="")
        if args.json:
            write_text_atomic(args.json, mutants_to_json(scores))
        # a paper-claim check that no mutant kills cannot be shown to fail: the audit is not sound there
        return EXIT_OK if not mutants_summary(scores)["unkilled"] else EXIT_FAILED
    findings = proofs_check.run_all(prefix=args.prefix)
    print(proofs_check.format_table(findings))
    if args.json:
        write_text_atomic(args.json, proofs_check.to_json(findings))
    if args.markdown:
        write_text_atomic(args.markdown, proofs_check.to_markdown(findings))
    return EXIT_OK


def _check_prefix(prefix: str | None, mutants: bool) -> None:
    """Refuse a ``--prefix`` that selects nothing (the audit would report "0 claims" and exit 0).

    With ``--mutants`` only checks of the paper's claims are scored, so the prefix must match one
    of those.
    """
    if prefix is None:
        return
    if not prefix.strip():
        raise UserInputError("--prefix is empty, expected the start of a finding id (e.g. theorem8.)")
    from proofs_check.audit import all_checks

    checks, failures = all_checks()
    ids = [c.id for c in checks if c.scope == "paper" or not mutants]
    ids += [] if mutants else [f.id for f in failures]
    if not any(i.startswith(prefix) for i in ids):
        what = "paper-claim check (--mutants scores only those)" if mutants else "finding id"
        starts = sorted({i.split(".")[0] + "." for i in ids})
        raise UserInputError(f"--prefix {prefix!r} matches no {what}; ids start with "
                             f"{', '.join(starts)}")


def _check_output_file(path: str, flag: str = "output") -> None:
    """Refuse an output file that is empty, a folder, or in a folder that cannot be written."""
    import os

    from .jsonio import ensure_writable_dir

    if not str(path).strip():
        raise UserInputError(f"{flag} is empty, expected a file name")
    p = Path(path)
    if p.is_dir():
        raise UserInputError(f"{flag} {path!r} is a folder, expected a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise UserInputError(f"{flag} {path!r} is not writable")
    parent = p.resolve().parent
    if not parent.is_dir():
        raise UserInputError(f"{flag} {path!r} is not writable: folder {str(parent)!r} does not exist")
    ensure_writable_dir(parent)


def _cmd_figures(args) -> int:
    from figures.runner import figure_names, run_figures

    if args.list:
        print("\n".join(figure_names()))
        return EXIT_OK
    if args.out is None or not str(args.out).strip():
        raise UserInputError("--out is missing or empty, expected a folder for the figures")
    _check_seed(args.seed)
    grid_memory = 8.0 * 16 * args.grid ** 2     # about 16 (grid, grid) float64 maps alive at once
    if grid_memory > MAX_MEMORY_BYTES:
        raise UserInputError(f"--grid {args.grid}: the heatmaps need about {_gb(grid_memory)} "
                             f"(limit {_gb(MAX_MEMORY_BYTES)}); use --grid "
                             f"{int((MAX_MEMORY_BYTES / 128) ** 0.5)} or less")

    written = run_figures(out=args.out, only=args.only, formats=args.formats, grid=args.grid,
                          mdp_path=args.mdp, seed=args.seed, alpha_range=tuple(args.alpha_range),
                          gamma_range=tuple(args.gamma_range), eh_convention=args.eh_convention)
    for p in written:
        print(p)
    return EXIT_OK


def _check_budget(seconds) -> None:
    """Refuse a ``--budget`` that is not a positive finite number of seconds."""
    if seconds is not None and not (np.isfinite(seconds) and seconds > 0):
        raise UserInputError(f"--budget is {seconds!r}, expected a positive number of CPU seconds")


def _cmd_verify(args) -> int:
    from .verify import run_verify

    _check_budget(getattr(args, "budget_seconds", None))
    if args.mdp:
        _check_verify_cost(args.mdp, args)
    return run_verify(args)


def _cmd_check(args) -> int:
    from .check import run_check

    _check_seed(args.seed)
    for path in args.mdp or ():
        _check_trajectory_length(path, args.n)
    return run_check(args)


# ----------------------------------------------------------------------------- experiments
def _cmd_experiments(args) -> int:
    from .experiments import print_summary, run_experiments

    cmd = " ".join(["upg-theory experiments", f"--seed {args.seed}"] + (["--quick"] if args.quick else [])
                   + ([f"--optimizer {args.optimizer}"] if args.optimizer != "sgd" else [])
                   + ([f"--mdp {' '.join(args.mdp)}"] if args.mdp else []))
    try:
        summary = run_experiments(args.out, seed=args.seed, quick=args.quick, jobs=args.jobs,
                                  mdp_files=args.mdp, quiet=args.quiet, command=cmd,
                                  optimizer=args.optimizer, scheduler=args.scheduler)
    except KeyboardInterrupt:
        print(f"upg-theory: interrupted; finished runs are kept in {Path(args.out) / 'runs'} "
              "(rerun the same command to resume)", file=sys.stderr)
        return 130
    print_summary(summary)
    return EXIT_OK


def _add_command(sub, name: str, summary: str, func, **defaults) -> argparse.ArgumentParser:
    """Register subcommand ``name``: ``summary`` is its line in ``upg-theory --help`` and the
    description atop its own ``--help``, which shows every option's default (:class:`_HelpFormatter`).
    """
    p = sub.add_parser(name, help=summary, description=summary, formatter_class=_HelpFormatter)
    p.set_defaults(func=func, **defaults)
    return p


def _add_experiments_parser(sub) -> None:
    """The ``experiments`` command."""
    p = _add_command(sub, "experiments", "PG training of every estimator with exact-J curves; the "
                                         "Section 5 claims", _cmd_experiments)
    p.add_argument("--out", default="upg-experiments", help="output folder (default: ./upg-experiments)")
    p.add_argument("--seed", type=int, default=0, help="root seed of all randomness (default 0)")
    p.add_argument("--quick", action="store_true", help="two MDPs, 20 iterations, the runs their smaller families need (about 1-2 minutes with --jobs 2)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (results do not depend on it)")
    p.add_argument("--mdp", nargs="+", metavar="FILE",
                   help="MDP files to train on (default: the built-in list)")
    p.add_argument("--optimizer", choices=("sgd", "adam"), default="sgd",
                   help="update rule: plain PG, eq. (10), or Adam (the paper's optimiser), its "
                        "learning rate tuned per estimator like the SGD step")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask distributed scheduler address, "
                   "optional extra (default: local processes, see --jobs)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


# ----------------------------------------------------------------------------- parser
def _add_estimator_args(p) -> None:
    p.add_argument("--mdp", required=True, help="MDP file (.npz or .json with keys P, r, rho, gamma)")
    p.add_argument("--theta", help="policy logits (S, A) as .npy or .npz (default: uniform logits)")
    p.add_argument("--estimator", required=True,
                   help="reinforce, gpomdp, pgt, ugpomdp, alpha_ugpomdp, qpgt, alpha_qpgt, rpg")
    p.add_argument("--alpha", type=float, help="alpha in [0, 1) for alpha_ugpomdp and alpha_qpgt "
                   "(default: 0.5, and the output says so)")
    p.add_argument("--horizon", type=_count, help="fixed horizon H for reinforce/gpomdp/pgt, a whole "
                   "number such as 200 or 1e3 (default: round(1/(1-gamma)), printed in the output)")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")


def _add_verify_parser(sub) -> None:
    """The ``verify`` command (the main job)."""
    p = _add_command(sub, "verify", "run the whole audit and write a report (the main job)",
                     _cmd_verify)
    p.add_argument("--out", default="upg-report", help="report folder (default: ./upg-report)")
    p.add_argument("--seed", type=int, default=0, help="root seed of all randomness (default 0)")
    p.add_argument("--quick", action="store_true", help="small suite, finishes in well under 30 s")
    p.add_argument("--jobs", type=int, default=1, help="worker processes for independent cases")
    p.add_argument("--mdp", nargs="+", metavar="FILE", help="MDP files to audit (default: the built-in suite)")
    p.add_argument("--theta", metavar="FILE", help="policy logits (S, A) as .npy or .npz for the "
                   "--mdp files (default: seeded Gaussian logits)")
    p.add_argument("--resume", action="store_true", help="reuse cases already finished in --out")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask distributed scheduler address, optional extra (default: local processes, see --jobs)")
    p.add_argument("--budget", dest="budget_seconds", type=float, metavar="SECONDS",
                   help="estimated CPU seconds each case may take: the cost model shrinks a case "
                   "estimated above it (fewer samples, iterations, a shorter grid) or refuses it "
                   "when even its smallest form does not fit, before anything runs (default: 30 "
                   "with --quick, 180 without; memory stays 2 GiB / 4 GiB per case)")


def _add_figures_parser(sub) -> None:
    """The ``figures`` command."""
    p = _add_command(sub, "figures", "regenerate the paper's figures and the exact-data figures",
                     _cmd_figures)
    p.add_argument("--out", help="output folder (no default: required unless --list)")
    p.add_argument("--only", help="comma-separated figure names (default: all); see --list")
    p.add_argument("--formats", default="png,pdf", help="comma-separated formats (default png,pdf)")
    p.add_argument("--grid", type=int, default=200, help="heatmap resolution per axis (default 200)")
    p.add_argument("--mdp", help="MDP file for the exact-data figures (default: a built-in random MDP)")
    p.add_argument("--seed", type=int, default=0, help="seed for Monte Carlo figures (default 0)")
    p.add_argument("--alpha-range", type=float, nargs=2, default=(0.0, 1.0), metavar=("LOW", "HIGH"),
                   help="alpha axis of the heatmaps, [LOW, HIGH) (default 0 1)")
    p.add_argument("--gamma-range", type=float, nargs=2, default=(0.9, 0.999), metavar=("LOW", "HIGH"),
                   help="gamma axis of the heatmaps, [LOW, HIGH] with HIGH < 1 (default 0.9 0.999)")
    p.add_argument("--eh-convention", default="lemma", choices=["lemma", "corollary3", "sampled"],
                   help="E[H] of figs 2 and 7: Lemma 2 (paper), Corollary 3's text, or the true "
                        "expected number of state-action pairs visited")
    p.add_argument("--list", action="store_true", help="list the figure names and exit")


def _add_proofs_parser(sub) -> None:
    """The ``proofs`` command (symbolic; never loads scipy)."""
    p = _add_command(sub, "proofs", "symbolic audit of the paper's derivations", _cmd_proofs,
                     loads_scipy=False)
    p.add_argument("--json", metavar="FILE",
                   help="write the findings as JSON (with --mutants: the mutation score, mutants_killed, "
                        "mutants_total, mutants_equivalent, mutants_invalid, the survivors with their reason, "
                        "the equivalent mutants with their proof route; default: not written)")
    p.add_argument("--markdown", metavar="FILE", help="write the findings as a Markdown table (default: not written)")
    p.add_argument("--mutants", action="store_true",
                   help="mutation testing of the audit: perturb each printed statement; each mutant is killed "
                        "(the verdict changes), equivalent (the audit proves the mutated statement as it does the "
                        "printed one), invalid (it does not evaluate) or survives, with its reason; the score is "
                        "killed / (total - equivalent - invalid) (a few minutes; exit 1 if a paper-claim check is "
                        "killed by no mutant)")
    p.add_argument("--prefix", metavar="ID", help="only the checks whose finding id starts with ID, "
                   "which must match one (default: all)")


def _add_exact_parser(sub) -> None:
    """The ``exact`` command."""
    p = _add_command(sub, "exact", "exact V, Q, d_rho, J, grad J, J*, G^2, F of one MDP and policy",
                     _cmd_exact)
    p.add_argument("--mdp", required=True, help="MDP file (.npz or .json)")
    p.add_argument("--theta", help="policy logits (S, A) as .npy or .npz (default: uniform logits)")
    p.add_argument("--optimal-method", default="lp", choices=["lp", "pi"], help="how J* is computed: linear program or policy iteration")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")


def _add_moments_parser(sub) -> None:
    """The ``moments`` command."""
    p = _add_command(sub, "moments", "exact mean, second moment and length of one estimator",
                     _cmd_moments)
    _add_estimator_args(p)
    p.add_argument("--bound", action="store_true", help="also print nu of eq. (29) at this MDP and "
                   "policy and E||g||^2 / nu (estimators eq. (29) bounds)")


def _add_check_parser(sub) -> None:
    """The ``check`` command (a user's estimator through verify's estimator checks)."""
    p = _add_command(sub, "check", "run verify's estimator checks on your own estimator "
                     "(MODULE:FACTORY)", _cmd_check)
    p.add_argument("estimator", metavar="MODULE:FACTORY", help="a module name or .py file, a "
                   "colon, and an estimator or a no-argument function returning one")
    p.add_argument("--mdp", nargs="+", metavar="FILE", help="MDP files (default: the built-in "
                   "suite of verify --quick)")
    p.add_argument("--theta", metavar="FILE", help="policy logits (S, A) for the --mdp files "
                   "(default: seeded Gaussian logits)")
    p.add_argument("--out", default="upg-check", help="report folder (default: ./upg-check)")
    p.add_argument("--n", type=_count, default=100_000, help="Monte Carlo trajectories per MDP "
                   "(default 100000)")
    p.add_argument("--seed", type=int, default=0, help="root seed of the Monte Carlo runs (default 0)")


def _add_sample_parser(sub) -> None:
    """The ``sample`` command."""
    p = _add_command(sub, "sample", "Monte Carlo mean and second moment of one estimator",
                     _cmd_sample)
    _add_estimator_args(p)
    p.add_argument("--n", type=_count, default=100_000, help="number of trajectories, e.g. 1e6")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampler, >= 0")


#: The subcommands in the order of ``upg-theory --help``; a new command adds its
#: ``_add_<name>_parser(sub)`` here (built with :func:`_add_command`).
COMMANDS = (_add_verify_parser, _add_check_parser, _add_figures_parser, _add_proofs_parser,
            _add_exact_parser, _add_moments_parser, _add_sample_parser, _add_experiments_parser)


def _version() -> str:
    from . import __version__

    return f"upg-theory {__version__}"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``upg-theory`` (exposed for documentation and tests)."""
    parser = _Parser(prog="upg-theory", description=(
        "Check the claims of 'Unbiased Policy Gradient with Random Horizon' on finite MDPs: "
        "exact linear-algebra truth vs Monte Carlo vs the paper's bounds, plus a symbolic audit."))
    parser.add_argument("--version", action="version", version=_version(),
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``upg-theory`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:            # plain `upg-theory`: what it can do
        parser.print_help()
        return EXIT_OK
    try:
        # one BLAS thread for every command: the same numbers whatever the core count, and no
        # threads spinning on the small solves that make up most of the work (scipy's BLAS is
        # loaded first: a limit reaches only the libraries already loaded; `proofs` is symbolic
        # and never loads scipy, so it skips that import)
        if getattr(args, "loads_scipy", True):
            import scipy.linalg  # noqa: F401
        from threadpoolctl import threadpool_limits

        from .gc_tuning import relax_full_collections

        relax_full_collections()  # full collections of ~3e5 long-lived objects find almost nothing

        with threadpool_limits(limits=1):
            return int(args.func(args))
    except KeyboardInterrupt:
        print("upg-theory: interrupted", file=sys.stderr)
        return 130
    except CaseError as exc:
        # checked before ValueError: a failing case is the toolkit's fault, whatever it raised
        print(f"upg-theory: internal error: {str(exc).splitlines()[0]} (finished cases are kept; "
              "please report this)", file=sys.stderr)
        return EXIT_FAILED
    except (ValueError, OSError) as exc:
        # input problems surface as ValueError subclasses (MDPValidationError, MDPFileError,
        # UserInputError, unknown estimator, alpha out of range) or OSError (unreadable file)
        if isinstance(exc, OSError) and exc.strerror:
            text = exc.strerror + (f": {exc.filename}" if exc.filename else "")
        else:
            text = str(exc)
        msg = text.splitlines()[0] if text else type(exc).__name__
        print(f"upg-theory: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print("upg-theory: error: not enough memory for this input (try a smaller MDP, fewer "
              "samples or a shorter horizon)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 -- every other failure is one line, never a traceback
        return _unexpected(exc)


def _unexpected(exc: BaseException) -> int:
    """One line for a failure that is not bad input (a solver's, or the toolkit's own); exit 1."""
    from tabular_mdps.optimal import LPSolverError

    text = str(exc).splitlines()[0] if str(exc) else ""
    if isinstance(exc, LPSolverError):
        print(f"upg-theory: error: {text}", file=sys.stderr)
    else:
        print(f"upg-theory: internal error: {type(exc).__name__}: {text} (please report this)",
              file=sys.stderr)
    return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
