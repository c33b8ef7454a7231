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

from .errors import CaseError

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_INCONSISTENT, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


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
    """``(mdp, policy, estimator)`` of the moments / sample subcommands."""
    mdp = _load_mdp(args.mdp)
    return mdp, _load_policy(mdp, args.theta), _make_estimator(args)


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

    mdp, pol, est = _estimator_inputs(args)
    m = est.moments(mdp, pol)
    grad = policy_gradient(mdp, pol)
    bias = np.asarray(m.mean) - grad
    out = {"estimator": est.name, "params": est.params, "mean": m.mean,
           "second_moment": m.second_moment, "variance": m.variance,
           "expected_length": m.expected_length, "bias_norm": float(np.linalg.norm(bias)),
           "grad_J": grad}
    return _emit(args, out, [
        f"estimator        : {est.name} {est.params}",
        f"E||g||^2         = {m.second_moment:.12g}",
        f"E||g - Eg||^2    = {m.variance:.12g}",
        f"E[length]        = {m.expected_length:.12g}",
        f"||E g - grad J|| = {out['bias_norm']:.3e}",
        f"E g              = {_fmt_vec(m.mean)}"])


def _cmd_sample(args) -> int:
    mdp, pol, est = _estimator_inputs(args)
    if args.n < 1:
        raise ValueError(f"--n is {args.n}, expected a positive number of trajectories")
    mc = est.monte_carlo(mdp, pol, n=args.n, rng=args.seed)
    out = {"estimator": est.name, "params": est.params, "n": mc.n, "seed": args.seed,
           "mean": mc.mean, "mean_se": mc.mean_se, "second_moment": mc.second_moment,
           "second_moment_se": mc.second_moment_se, "mean_length": mc.mean_length}
    return _emit(args, out, [
        f"estimator      : {est.name} {est.params}   n={mc.n} seed={args.seed}",
        f"E||g||^2 (MC)  = {mc.second_moment:.8g} +- {mc.second_moment_se:.2g} (1 s.e.)",
        f"mean length    = {mc.mean_length:.8g}",
        f"mean           = {_fmt_vec(mc.mean)}",
        f"s.e. of mean   = {_fmt_vec(mc.mean_se)}"])


def _cmd_proofs(args) -> int:
    from .jsonio import write_text_atomic
    import proofs_check

    for opt in (args.json, args.markdown):
        if opt is not None:
            _check_output_file(opt)
    findings = proofs_check.run_all()
    print(proofs_check.format_table(findings))
    if args.json:
        write_text_atomic(args.json, proofs_check.to_json(findings))
    if args.markdown:
        write_text_atomic(args.markdown, proofs_check.to_markdown(findings))
    return EXIT_OK


def _check_output_file(path: str) -> None:
    from .jsonio import ensure_writable_dir

    ensure_writable_dir(Path(path).resolve().parent)


def _cmd_figures(args) -> int:
    from figures.runner import figure_names, run_figures

    if args.list:
        print("\n".join(figure_names()))
        return EXIT_OK

    written = run_figures(out=args.out, only=args.only, formats=args.formats, grid=args.grid,
                          mdp_path=args.mdp, seed=args.seed, alpha_range=tuple(args.alpha_range),
                          gamma_range=tuple(args.gamma_range), eh_convention=args.eh_convention)
    for p in written:
        print(p)
    return EXIT_OK


def _cmd_verify(args) -> int:
    from .verify import run_verify

    return run_verify(args)


# ----------------------------------------------------------------------------- experiments
def _cmd_experiments(args) -> int:
    from .experiments import print_summary, run_experiments

    cmd = " ".join(["upg-theory experiments", f"--seed {args.seed}"] + (["--quick"] if args.quick else [])
                   + ([f"--mdp {' '.join(args.mdp)}"] if args.mdp else []))
    try:
        summary = run_experiments(args.out, seed=args.seed, quick=args.quick, jobs=args.jobs,
                                  mdp_files=args.mdp, quiet=args.quiet, command=cmd)
    except KeyboardInterrupt:
        print(f"upg-theory: interrupted; finished runs are kept in {Path(args.out) / 'runs'} "
              "(rerun the same command to resume)", file=sys.stderr)
        return 130
    print_summary(summary)
    return EXIT_OK


def _add_experiments_parser(sub) -> None:
    p = sub.add_parser("experiments", help="PG training curves of every estimator with exact J "
                                           "(Section 5 / App. H claims as tested findings)")
    p.add_argument("--out", default="upg-experiments", help="output folder (default: ./upg-experiments)")
    p.add_argument("--seed", type=int, default=0, help="root seed of all randomness (default 0)")
    p.add_argument("--quick", action="store_true", help="two MDPs, 25 iterations (under a CPU-minute)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (results do not depend on it)")
    p.add_argument("--mdp", nargs="+", metavar="FILE", help="MDP files to train on instead of the built-in list")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_cmd_experiments)


# ----------------------------------------------------------------------------- parser
def _add_estimator_args(p) -> None:
    p.add_argument("--mdp", required=True, help="MDP file (.npz or .json with keys P, r, rho, gamma)")
    p.add_argument("--theta", help="policy logits (S, A) as .npy or .npz (default: uniform logits)")
    p.add_argument("--estimator", required=True,
                   help="reinforce, gpomdp, pgt, ugpomdp, alpha_ugpomdp, qpgt, alpha_qpgt, rpg")
    p.add_argument("--alpha", type=float, help="alpha in [0, 1) for the alpha_* estimators")
    p.add_argument("--horizon", type=int, help="fixed horizon H for reinforce/gpomdp/pgt")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``upg-theory`` (exposed for documentation and tests)."""
    parser = _Parser(prog="upg-theory", description=(
        "Check the claims of 'Unbiased Policy Gradient with Random Horizon' on finite MDPs: "
        "exact linear-algebra truth vs Monte Carlo vs the paper's bounds, plus a symbolic audit."))
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("verify", help="run the whole audit and write a report (the main job)")
    p.add_argument("--out", default="upg-report", help="report folder (default: ./upg-report)")
    p.add_argument("--seed", type=int, default=0, help="root seed of all randomness (default 0)")
    p.add_argument("--quick", action="store_true", help="small suite, finishes in well under 30 s")
    p.add_argument("--jobs", type=int, default=1, help="worker processes for independent cases")
    p.add_argument("--mdp", nargs="+", metavar="FILE", help="MDP files to audit instead of the built-in suite")
    p.add_argument("--resume", action="store_true", help="reuse cases already finished in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask distributed scheduler address (optional extra)")
    p.set_defaults(func=_cmd_verify)

    p = sub.add_parser("figures", help="regenerate the paper's figures and the exact-data figures")
    p.add_argument("--out", help="output folder (required unless --list)")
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
    p.set_defaults(func=_cmd_figures)

    p = sub.add_parser("proofs", help="symbolic audit of the paper's derivations")
    p.add_argument("--json", metavar="FILE", help="write the findings as JSON")
    p.add_argument("--markdown", metavar="FILE", help="write the findings as a Markdown table")
    p.set_defaults(func=_cmd_proofs)

    p = sub.add_parser("exact", help="exact V, Q, d_rho, J, grad J, J*, G^2, F of one MDP and policy")
    p.add_argument("--mdp", required=True, help="MDP file (.npz or .json)")
    p.add_argument("--theta", help="policy logits (S, A) as .npy or .npz (default: uniform logits)")
    p.add_argument("--optimal-method", default="lp", choices=["lp", "pi"], help="how J* is computed")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.set_defaults(func=_cmd_exact)

    p = sub.add_parser("moments", help="exact mean, second moment and length of one estimator")
    _add_estimator_args(p)
    p.set_defaults(func=_cmd_moments)

    p = sub.add_parser("sample", help="Monte Carlo mean and second moment of one estimator")
    _add_estimator_args(p)
    p.add_argument("--n", type=int, default=100_000, help="number of trajectories (default 1e5)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.set_defaults(func=_cmd_sample)

    _add_experiments_parser(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``upg-theory`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("upg-theory: interrupted", file=sys.stderr)
        return 130
    except CaseError as exc:
        # checked before ValueError: a failing case is the toolkit's fault, whatever it raised
        print(f"upg-theory: internal error: {str(exc).splitlines()[0]} (finished cases are kept; "
              "please report this)", file=sys.stderr)
        return EXIT_INCONSISTENT
    except (ValueError, OSError) as exc:
        # input problems surface as ValueError subclasses (MDPValidationError, MDPFileError,
        # UserInputError, unknown estimator, alpha out of range) or OSError (unreadable file)
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"upg-theory: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
