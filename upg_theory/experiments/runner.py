"""``upg-theory experiments``: plan, run (resuming), aggregate, test, draw, write.

Output folder::

    runs/          one .npz per (instance, estimator, run), reused by a rerun (resume);
                   runs/tuning/ the tuning runs of the step sizes (:mod:`.stepsize`)
    data/          curves_<instance>.npz, curves_<instance>_{iterations,interactions}.csv,
                   statistics.csv
    figures/       learning_<fig>_g<gamma>.png (cf. Figs. 3, 4, 5, 9, 11, 12)
    findings.json  one CheckResult per claim + the ranking finding
    ranking.json   the three-way comparison per instance (bound, exact moments at θ0 and along
                   the path, training)
    path_moments.json exact Var·E[ℓ], MSE·E[ℓ] at θ0 and the path policies; the exact-moment
                   findings of Remark 10 and "0.5-UGPOMDP outperforms UGPOMDP"
    instances.json J0, J*, the step of every estimator (and its tuning scores) per instance
    EXPERIMENTS.md the report

Everything but the figures is byte-identical for the same ``--seed`` (whatever ``--jobs``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from . import claims as claims_mod
from . import (execution, outputs, path_moments, power, protocol as protocol_mod, ranking, report,
               stepsize, suite)
from ..errors import UserInputError
from .. import ownership
from .training import prepare_instance
from .verdicts import display

#: The report files ``experiments`` writes at the top of ``--out`` (never over a user's own).
REPORT_FILES = ("instances.json", "findings.json", "ranking.json", "path_moments.json",
                "EXPERIMENTS.md")

__all__ = ["run_experiments", "print_summary", "build_instances", "collect", "analyse",
           "check_design", "claim_families", "design_by_instance"]


def build_instances(mdps, protocol) -> list:
    """Every (MDP, γ) of the experiment as a prepared :class:`~.training.Instance`."""
    with execution.one_blas_thread():  # the step size comes from an SVD: fix its rounding
        return [prepare_instance(m.name, m.mdp, g, m.description, protocol.step_factor)
                for m in mdps for g in protocol.gammas]


def collect(tasks, results, protocol) -> dict:
    """``{instance: {label: (J (R, K+1), interactions (R, K+1))}}`` from the per-run results."""
    out: dict = {}
    for t in tasks:
        out.setdefault(t.instance, {}).setdefault(t.label, [None] * protocol.runs)
        out[t.instance][t.label][t.run] = results[(t.instance, t.label, t.run)]
    return {k: {lab: (np.stack([r[0] for r in rs]), np.stack([r[1] for r in rs]))
                for lab, rs in v.items()} for k, v in out.items()}


def analyse(instances, data, protocol, with_ranking: bool = True, paths=None):
    """``(findings, ranking tables)`` of collected data.

    ``paths`` (tables of :func:`~.path_moments.path_table` by instance key) add the order by the
    exact moments along the training paths and its τ against training to each ranking table.
    """
    found = claims_mod.evaluate_claims(instances, data, alpha_fw=protocol.alpha_fw,
                                       margin=protocol.margin, runs=protocol.runs)
    tables = []
    if with_ranking:
        tables = [ranking.three_way(i, data[i.key], protocol, (paths or {}).get(i.key))
                  for i in instances if i.key in data]
        found.append(ranking.ranking_finding(tables, alpha_fw=protocol.alpha_fw))
    return found, tables


def check_design(mdps, protocol, adjust: bool = True):
    """``(protocol, notes)`` with runs that let every claim family of this experiment reach the
    family-wise level (:func:`~.power.check_design`); raises ``UserInputError`` for a family that
    no number of runs can decide. Runs before anything is trained or written."""
    from dataclasses import replace

    fams = claim_families(protocol, [g for _ in mdps for g in protocol.gammas])
    runs, notes = power.check_design(fams, protocol.runs, protocol.alpha_fw, adjust=adjust)
    return (replace(protocol, runs=runs) if runs != protocol.runs else protocol), notes


def claim_families(protocol, gammas) -> list:
    """The claim families (:class:`~.power.Family`) of an experiment whose instances have the
    discount factors ``gammas``."""
    labels = protocol.labels()
    ranked = [lab for lab in labels if ranking.bound_criterion(protocol.config(lab), 0.9) is not None]
    return power.claim_families(claims_mod.CLAIMS, gammas, labels, ranked)


def design_by_instance(instances, steps, protocol) -> dict:
    """The power design read at every instance's pilot SD (:func:`~.power.instance_power`): the
    tuning runs' SDs at the chosen steps, pooled over the estimators; empty when nothing was
    tuned (the ``shared`` and ``nu`` step rules)."""
    fams = claim_families(protocol, [i.gamma for i in instances])
    out = {}
    for i in instances:
        sds = [ch.pilot_sd for ch in (steps or {}).get(i.key, {}).values()]
        sd = power.pooled_sd(sds)
        if sds and sd == sd:
            out[i.key] = power.instance_power(sd, fams, protocol.runs, protocol.alpha_fw)
    return out


def _analyse_runs(tasks, results, instances, protocol):
    """``(data, findings, ranking tables, path tables, exact-moment findings)`` of the runs."""
    data = collect(tasks, results, protocol)
    with execution.one_blas_thread():   # exact moments: the same rounding on every machine
        thetas = path_moments.collect_thetas(tasks, results)
        paths = {i.key: path_moments.path_table(i, thetas[i.key], protocol) for i in instances}
    found, tables = analyse(instances, data, protocol, paths=paths)
    return data, found, tables, paths, path_moments.pair_findings(list(paths.values()))


def _meta(seed, quick, protocol, design_notes, command, instances, steps=None) -> dict:
    """The contents of ``instances.json``: seed, protocol, power design, command, instances and
    the step of every estimator (``steps``: the choices of :func:`~.stepsize.tune_instances`)."""
    return {"seed": seed, "quick": bool(quick), "protocol": protocol.to_dict(),
            "design": {"effect": power.EFFECT, "assumed_sd": power.ASSUMED_SD,
                       "standardised_effect": power.STANDARDISED_EFFECT,
                       "power": power.POWER, "notes": design_notes,
                       "by_instance": design_by_instance(instances, steps, protocol)},
            "command": command or f"upg-theory experiments --seed {seed}" + (" --quick" if quick else ""),
            "instances": {i.key: {"mdp": i.name, "gamma": i.gamma, "description": i.description,
                                  "J0": i.J0, "J_star": i.J_star, "eta": i.eta,
                                  "smoothness0": i.smoothness0, "step_rule": i.step_rule,
                                  "steps": {lab: {"factor": ch.factor, "eta": ch.eta,
                                                  "tuning_scores": [list(x) for x in ch.scores],
                                                  "at_edge": ch.edge, "pilot_sd": ch.pilot_sd}
                                            for lab, ch in (steps or {}).get(i.key, {}).items()}}
                          for i in instances}}


def _check_args(seed, jobs):
    from ..errors import UserInputError

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise UserInputError(f"--jobs is {jobs}, expected at least 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise UserInputError(f"--seed is {seed}, expected a non-negative integer")


def run_experiments(out, seed: int = 0, quick: bool = False, jobs: int = 1, mdp_files=None, *,
                    protocol=None, mdps=None, quiet: bool = False, figures: bool = True,
                    command: str | None = None, stop_after: int | None = None,
                    optimizer: str | None = None, scheduler: str | None = None) -> dict:
    """Run the experiment into folder ``out``; returns a summary dict.

    Parameters
    ----------
    out : path
    seed : int
    quick : bool
        :data:`~.protocol.QUICK` on :func:`~.suite.quick_mdps`.
    jobs : int
        Worker processes (results do not depend on it).
    mdp_files : list of path, optional
        Replace the MDP list (``--mdp FILE ...``).
    protocol : Protocol, optional
        Overrides the preset.
    mdps : list of ExperimentMDP, optional
        Overrides the MDP list (ignored when ``mdp_files`` is given).
    optimizer : {"sgd", "adam"}, optional
        Overrides the protocol's update rule (``--optimizer``; :mod:`~.optimizers`).
    scheduler : str, optional
        A Dask distributed scheduler's address (``--scheduler``, the ``dask`` extra): its workers
        run the training runs instead of ``jobs`` local processes. Checked before anything is
        written.
    """
    from ..jsonio import dumps, ensure_writable_dir

    _check_args(seed, jobs)
    protocol = protocol or (protocol_mod.QUICK if quick else protocol_mod.DEFAULT)
    if optimizer is not None:
        from dataclasses import replace

        from .optimizers import check_optimizer

        try:
            protocol = replace(protocol, optimizer=check_optimizer(optimizer))
        except ValueError as exc:
            from ..errors import UserInputError

            raise UserInputError(f"--optimizer: {exc}") from None
    # inputs first: every bad-input error happens before anything is written
    if mdp_files:
        mdps = suite.mdps_from_files(mdp_files, protocol.gammas)
    elif mdps is None:
        mdps = suite.quick_mdps() if quick else suite.default_mdps()
    suite.check_sizes(mdps)
    protocol, design_notes = check_design(mdps, protocol)
    if design_notes and not quiet:
        print("\n".join(design_notes), file=sys.stderr)
    instances = build_instances(mdps, protocol)
    _check_folders(Path(out))
    _check_scheduler(scheduler)
    out = ensure_writable_dir(out)
    with ownership.lock_output(out, "experiments"):
        previous = ownership.read_manifest(out)
        ownership.refuse_strangers(out, previous, [out / n for n in REPORT_FILES], "experiments")
        return _run_locked(out, previous, instances, mdps, protocol, design_notes, seed, quick,
                           {"jobs": jobs, "scheduler": scheduler}, quiet, stop_after, figures,
                           command)


def _check_scheduler(scheduler: str | None) -> None:
    """Refuse, before any folder is made, a scheduler address where no Dask scheduler answers."""
    if scheduler:
        from ..verify.executors import make_executor

        make_executor(1, scheduler).shutdown(wait=False)


def _check_folders(out: Path) -> None:
    """Refuse, before any work, an output sub-folder that is a link or not a folder."""
    for sub in ("runs", "data", "figures"):
        p = out / sub
        if p.is_symlink() or (p.exists() and not p.is_dir()):
            raise UserInputError(f"{p} is a symbolic link or not a folder; experiments writes "
                                 "only inside --out, so move it or choose another --out")


def _run_locked(out, previous, instances, mdps, protocol, design_notes, seed, quick, workers,
                quiet, stop_after, figures, command) -> dict:
    """The body of :func:`run_experiments` once ``out`` is locked and its report files are ours
    (``workers``: the ``jobs`` and ``scheduler`` of :func:`~.execution.execute`)."""
    from ..jsonio import dumps

    instances, steps, tuning = stepsize.tune_instances(instances, protocol, seed,
                                                       out / "runs" / "tuning", quiet=quiet,
                                                       **workers)
    tasks = execution.plan(instances, protocol, seed, out / "runs")
    results, counts = execution.execute(tasks, quiet=quiet, stop_after=stop_after, **workers)
    data, found, tables, paths, pair_found = _analyse_runs(tasks, results, instances, protocol)
    all_curves = {i.key: outputs.instance_curves(i, data[i.key], protocol.labels(), protocol.grid)
                  for i in instances}
    (out / "data").mkdir(exist_ok=True)
    written = []
    for i in instances:
        written += outputs.write_curve_data(out / "data", i, all_curves[i.key])
    written += outputs.write_statistics(out / "data", instances, data)
    figs = outputs.write_figures(out / "figures", instances, all_curves, protocol) if figures else []
    meta = _meta(seed, quick, protocol, design_notes, command, instances, steps)
    outputs.write_text(out / "instances.json", dumps(meta))
    outputs.write_text(out / "findings.json", dumps([f.to_dict() for f in found]))
    outputs.write_text(out / "ranking.json", dumps(tables))
    outputs.write_text(out / "path_moments.json",
                       dumps({"findings": pair_found, "instances": list(paths.values())}))
    outputs.write_text(out / "EXPERIMENTS.md",
                       report.render_markdown(meta, instances, found, tables, [p.name for p in figs],
                                              pair_found))
    ownership.write_manifest(out, written + list(figs) + [out / n for n in REPORT_FILES])
    return {"out": out, "findings": found, "tables": tables, "counts": counts,
            "path_findings": pair_found, "paths": paths,
            "tuning_counts": tuning, "steps": steps, "figures": figs, "instances": instances}


def print_summary(summary: dict, stream=None) -> None:
    """The findings, one line each, on ``stream`` (stdout)."""
    stream = stream or sys.stdout
    for f in summary["findings"]:
        print(f"{display(f.verdict):>26}  {f.name}", file=stream)
    c = summary["counts"]
    print(f"\n{c['computed']} runs computed, {c['reused']} reused; report: "
          f"{Path(summary['out']) / 'EXPERIMENTS.md'}", file=stream)
