"""The claims of Section 5 and Appendix H as tested findings (one :class:`CheckResult` each).

Every claim is a family of paired comparisons (see :mod:`upg_theory.experiments.paired`) of a
statistic of :mod:`upg_theory.experiments.curves` over the instances (MDP, γ) of the experiment.
Holm's correction runs over the whole family, at family-wise level ``alpha_fw`` (0.05 by default).
A comparison's verdict is :data:`~.verdicts.HOLDS` (significant in the claimed direction),
:data:`~.verdicts.REFUTED` (significant in the opposite direction) or
:data:`~.verdicts.NOT_SIGNIFICANT`; an instance's verdict combines its comparisons (worst first)
and so does the overall verdict over the instances.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..checks.result import CheckResult
from . import curves, paired
from .verdicts import HOLDS, NOT_CHECKABLE, NOT_SIGNIFICANT, REFUTED, combine

__all__ = ["Claim", "CLAIMS", "statistic", "evaluate_claim", "evaluate_claims"]

#: Below this |J* - J0| (relative to max(1, |J*|)) an instance cannot rank estimators: training
#: cannot improve on the start by more than rounding of the linear solves (~1e-12 relative).
MIN_RELATIVE_GAP = 1e-9


@dataclass(frozen=True)
class Claim:
    """One claim of the paper.

    Attributes
    ----------
    id, statement, source : str
    kind : {"superiority", "equivalence", "noninferiority"}
    axis : {"iterations", "interactions"}
        Which statistic of :mod:`~.curves` decides it.
    pairs : callable ``gamma -> list of (a, b)``
        Comparisons "a outperforms b" (or "a is competitive with / not worse than b").
    """

    id: str
    statement: str
    source: str
    kind: str
    axis: str
    pairs: Callable


def _alpha_ranking(gamma):
    others = ("ugpomdp", "alpha_ugpomdp_0.25", "alpha_ugpomdp_0.5")
    if gamma >= 0.99:  # "0.75-UGPOMDP behaves the worst on Acrobot" (gamma = 0.99)
        return [(o, "alpha_ugpomdp_0.75") for o in others]
    return [("alpha_ugpomdp_0.75", o) for o in others]  # "the opposite on Pendulum" (0.95)


CLAIMS = (
    Claim("fig3.unbiased_outperform_gpomdp",
          "Both UGPOMDP and 0.5-UGPOMDP outperform GPOMDP (H = 1/(1-γ))",
          "Section 5, Fig. 3 (App. H.2, Fig. 8)", "superiority", "iterations",
          lambda g: [("ugpomdp", "gpomdp_H"), ("alpha_ugpomdp_0.5", "gpomdp_H")]),
    Claim("fig3.alpha05_outperforms_ugpomdp",
          "0.5-UGPOMDP outperforms UGPOMDP, which validates the sample complexity analysis "
          "(§ 4.2, Fig. 2)", "Section 5, Fig. 3", "superiority", "iterations",
          lambda g: [("alpha_ugpomdp_0.5", "ugpomdp")]),
    Claim("fig4.alpha075_ranking",
          "0.75-UGPOMDP is the worst of α ∈ {0, 0.25, 0.5, 0.75} at γ = 0.99 and the best at "
          "γ = 0.95", "Section 5, Fig. 4 (and Fig. 2)", "superiority", "iterations",
          _alpha_ranking),
    Claim("fig5.ugpomdp_outperforms_rpg_qpgt", "UGPOMDP outperforms both RPG and Q-PGT",
          "Section 5, Fig. 5; App. H.3, Fig. 10", "superiority", "iterations",
          lambda g: [("ugpomdp", "rpg"), ("ugpomdp", "qpgt")]),
    Claim("fig9.ugpomdp_outperforms_gpomdp_per_interaction",
          "Per environment interaction, UGPOMDP outperforms GPOMDP (H = 1/(1-γ))",
          "App. H.2, Fig. 9", "superiority", "interactions",
          lambda g: [("ugpomdp", "gpomdp_H")]),
    Claim("fig11.gpomdp_2h_competitive",
          "GPOMDP with the doubled horizon 2/(1-γ) is competitive with UGPOMDP per iteration",
          "App. H.2, Fig. 11", "equivalence", "iterations",
          lambda g: [("gpomdp_2H", "ugpomdp")]),
    Claim("fig12.ugpomdp_not_worse_than_gpomdp_2h_per_interaction",
          "Per environment interaction, UGPOMDP is at least as sample efficient as GPOMDP with "
          "the doubled horizon", "App. H.2, Fig. 12", "noninferiority", "interactions",
          lambda g: [("ugpomdp", "gpomdp_2H")]),
)


def checkable(inst) -> bool:
    """Whether training can improve on the start at all (``J* - J0`` above rounding)."""
    return inst.gap > MIN_RELATIVE_GAP * max(1.0, abs(inst.J_star))


def statistic(inst, runs: dict, labels, axis: str) -> tuple[dict, float | None]:
    """``({label: (R,) statistic}, budget)`` on one instance (budget None for iterations).

    ``runs[label] = (J (R, K+1), interactions (R, K+1))``.
    """
    if axis == "iterations":
        return {lab: curves.auc_iterations(curves.normalise(runs[lab][0], inst.J0, inst.J_star))
                for lab in labels}, None
    budget = float(min(runs[lab][1][:, -1].min() for lab in labels))
    return {lab: curves.auc_interactions(curves.normalise(runs[lab][0], inst.J0, inst.J_star),
                                         runs[lab][1], budget) for lab in labels}, budget


def _pvalues(kind, a, b, margin):
    """``(p for the claim, p against it)`` of one comparison (before Holm)."""
    if kind == "superiority":
        p = paired.wilcoxon_p(a, b)
        return p, p
    if kind == "equivalence":
        return paired.tost_p(a, b, margin)
    return paired.noninferiority_p(a, b, margin)


def _comparisons(claim, instances, results, margin):
    """Raw rows (without Holm) of every comparison of ``claim`` that the data can test."""
    rows = []
    for inst in instances:
        data = results.get(inst.key, {})
        pairs = claim.pairs(inst.gamma)
        if not all(a in data and b in data for a, b in pairs):
            continue
        if not checkable(inst):
            rows += [{"instance": inst.key, "a": a, "b": b, "checkable": False} for a, b in pairs]
            continue
        stats, budget = statistic(inst, data, sorted({x for p in pairs for x in p}), claim.axis)
        for a, b in pairs:
            s = paired.summarise_pairs(stats[a], stats[b])
            p_for, p_against = _pvalues(claim.kind, stats[a], stats[b], margin)
            rows.append({"instance": inst.key, "mdp": inst.name, "gamma": inst.gamma, "a": a, "b": b,
                         "checkable": True, "mean_a": float(np.mean(stats[a])),
                         "mean_b": float(np.mean(stats[b])), "budget": budget, **s.to_dict(),
                         "p_for": p_for, "p_against": p_against})
    return rows


def _verdicts(kind, rows, alpha_fw):
    """Holm over the family, then a verdict per row."""
    live = [r for r in rows if r["checkable"]]
    if kind == "superiority":
        adj = paired.holm([r["p_for"] for r in live])
        for r, p in zip(live, adj):
            r["p_holm"] = float(p)
            sig = p <= alpha_fw
            # direction of a significant two-sided signed-rank test: the sign of W+ - W-
            r["verdict"] = (NOT_SIGNIFICANT if not sig
                            else HOLDS if r["rank_biserial"] > 0 else REFUTED)
    else:
        adj_for = paired.holm([r["p_for"] for r in live])
        adj_against = paired.holm([r["p_against"] for r in live])
        for r, pf, pa in zip(live, adj_for, adj_against):
            r["p_holm"], r["p_holm_against"] = float(pf), float(pa)
            r["verdict"] = HOLDS if pf <= alpha_fw else REFUTED if pa <= alpha_fw else NOT_SIGNIFICANT
    for r in rows:
        if not r["checkable"]:
            r["verdict"] = NOT_CHECKABLE
    return rows


_TESTS = {
    "superiority": "two-sided Wilcoxon signed-rank test of the paired differences (direction from "
                   "the rank-biserial correlation)",
    "equivalence": "TOST: two one-sided paired t-tests of |mean difference| < margin (refuted "
                   "when the complement |mean difference| > margin is significant)",
    "noninferiority": "one-sided paired t-test of mean difference > -margin (refuted when "
                      "mean difference < -margin is significant)",
}

_AXES = {
    "iterations": "area under the normalised exact-J curve (J - J0)/(J* - J0) over the "
                  "iterations (trapezoid, divided by K)",
    "interactions": "area under the normalised exact-J curve over sampled transitions up to the "
                    "smallest total budget B of the runs compared, divided by B",
}


def evaluate_claim(claim: Claim, instances, results, *, alpha_fw=0.05, margin=0.05,
                   runs: int | None = None) -> CheckResult:
    """The finding of one claim on the experiment's ``results`` (see the module docstring)."""
    rows = _verdicts(claim.kind, _comparisons(claim, instances, results, margin), alpha_fw)
    per_instance = {}
    for r in rows:
        per_instance.setdefault(r["instance"], []).append(r["verdict"])
    inst_verdicts = {k: combine(v) for k, v in per_instance.items()}
    for r in rows:
        r["instance_verdict"] = inst_verdicts[r["instance"]]
    overall = combine(inst_verdicts.values())
    counts = {v: sum(1 for x in inst_verdicts.values() if x == v)
              for v in (HOLDS, NOT_SIGNIFICANT, REFUTED, NOT_CHECKABLE)}
    detail = (f"{claim.statement}: {counts[HOLDS]} instance(s) hold, {counts[NOT_SIGNIFICANT]} "
              f"show no significant difference, {counts[REFUTED]} refute it"
              + (f", {counts[NOT_CHECKABLE]} cannot test it" if counts[NOT_CHECKABLE] else "")
              + f" (Holm, family-wise level {alpha_fw}).")
    inputs = {"statement": claim.statement, "source": claim.source, "kind": claim.kind,
              "statistic": _AXES[claim.axis], "test": _TESTS[claim.kind], "alpha_fw": alpha_fw,
              "runs": runs, "pairing": "run i of both estimators uses SeedSequence(seed).spawn(R)[i]"}
    if claim.kind != "superiority":
        inputs["margin"] = margin
    return CheckResult(name=claim.id, inputs=inputs,
                       numbers={"instances": inst_verdicts, "counts": counts,
                                "comparisons": len(rows)},
                       verdict=overall, detail=detail, rows=tuple(rows))


def evaluate_claims(instances, results, *, alpha_fw=0.05, margin=0.05, runs=None,
                    claims=CLAIMS) -> list[CheckResult]:
    """:func:`evaluate_claim` for every claim whose estimators were run."""
    return [evaluate_claim(c, instances, results, alpha_fw=alpha_fw, margin=margin, runs=runs)
            for c in claims]
