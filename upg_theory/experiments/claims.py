"""The claims of Section 5 and Appendix H as tested findings (one :class:`CheckResult` each).

Every claim is a family of two-sample comparisons (see :mod:`upg_theory.experiments.twosample`)
of a statistic of :mod:`upg_theory.experiments.curves` over the instances (MDP, γ) of the
experiment, decided by :func:`decide`: Holm's correction over the whole family, at family-wise
level ``alpha_fw`` (0.05 by default). The number of runs makes every family decidable, with
power, by design (:mod:`upg_theory.experiments.power`).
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
from . import curves, paired, power, twosample
from .verdicts import HOLDS, NOT_CHECKABLE, NOT_SIGNIFICANT, REFUTED, combine

__all__ = ["Claim", "CLAIMS", "statistic", "decide", "evaluate_claim", "evaluate_claims"]

#: Below this |J* - J0| (relative to max(1, |J*|)) an instance cannot rank estimators: training
#: cannot improve on the start by more than rounding of the linear solves (~1e-12 relative).
MIN_RELATIVE_GAP = 1e-9

#: An equivalence or non-inferiority comparison needs a reference (the estimator B of "A is
#: competitive with / not worse than B") that learned something: a mean normalised area of at
#: least twice the margin. Below it, "within the margin" would allow A to lose half or more of
#: what B learned, and two estimators that both learned nothing would be called competitive.
LEARNING_FLOOR = 0.1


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
        p = twosample.mannwhitney_p(a, b)
        return p, p
    if kind == "equivalence":
        return twosample.welch_tost_p(a, b, margin)
    return twosample.welch_noninferiority_p(a, b, margin)


def _holm_verdicts(kind, rows, alpha_fw):
    """Holm over ``rows`` (each with ``p_for``, ``p_against``, ``rank_biserial``), then verdicts."""
    if kind == "superiority":
        adj = paired.holm([r["p_for"] for r in rows])
        for r, p in zip(rows, adj):
            r["p_holm"] = float(p)
            # direction of a significant two-sided rank test: the sign of P(A > B) - P(A < B)
            r["verdict"] = (NOT_SIGNIFICANT if p > alpha_fw
                            else HOLDS if r["rank_biserial"] > 0 else REFUTED)
        return rows
    adj_for = paired.holm([r["p_for"] for r in rows])
    adj_against = paired.holm([r["p_against"] for r in rows])
    for r, pf, pa in zip(rows, adj_for, adj_against):
        r["p_holm"], r["p_holm_against"] = float(pf), float(pa)
        r["verdict"] = HOLDS if pf <= alpha_fw else REFUTED if pa <= alpha_fw else NOT_SIGNIFICANT
    return rows


def decide(kind: str, comparisons, alpha_fw: float = 0.05, margin: float = 0.05) -> list[dict]:
    """The shipped decision rule of one claim family.

    Parameters
    ----------
    kind : {"superiority", "equivalence", "noninferiority"}
    comparisons : list of (a, b)
        The per-run statistics of the two estimators of each comparison of the family.
    alpha_fw : float
        Family-wise error rate (Holm over the whole family).
    margin : float
        Equivalence / non-inferiority margin.

    Returns
    -------
    list of dict
        Per comparison: effect sizes (:func:`~.twosample.summarise_two_samples`), ``p_for``,
        ``p_against``, ``p_holm`` and ``verdict`` (holds / refuted / not significant).
    """
    rows = []
    for a, b in comparisons:
        p_for, p_against = _pvalues(kind, a, b, margin)
        rows.append({**twosample.summarise_two_samples(a, b).to_dict(),
                     "p_for": p_for, "p_against": p_against})
    return _holm_verdicts(kind, rows, alpha_fw)


def _comparisons(claim, instances, results):
    """Rows (without tests) of every comparison of ``claim`` that the data can test, and the
    per-run statistics of the checkable ones."""
    rows, samples = [], []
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
            if claim.kind != "superiority" and float(np.mean(stats[b])) < LEARNING_FLOOR:
                rows.append({"instance": inst.key, "a": a, "b": b, "checkable": False,
                             "mean_b": float(np.mean(stats[b])),
                             "reason": f"the reference {b} learned too little: mean normalised "
                                       f"area {np.mean(stats[b]):.3f} < {LEARNING_FLOOR}"})
                continue
            rows.append({"instance": inst.key, "mdp": inst.name, "gamma": inst.gamma, "a": a,
                         "b": b, "checkable": True, "mean_a": float(np.mean(stats[a])),
                         "mean_b": float(np.mean(stats[b])), "budget": budget,
                         "sd_pooled": float(np.sqrt(0.5 * (np.var(stats[a], ddof=1)
                                                           + np.var(stats[b], ddof=1))))})
            samples.append((stats[a], stats[b]))
    return rows, samples


def _verdicts(kind, rows, samples, alpha_fw, margin):
    """:func:`decide` on the checkable rows; the others are not checkable."""
    live = [r for r in rows if r["checkable"]]
    for r, d in zip(live, decide(kind, samples, alpha_fw, margin)):
        r.update(d)
    for r in live:  # the shift this family could decide with power 0.8 at this spread
        r["detectable_shift"] = power.detectable_shift(kind, len(live), len(samples[0][0]),
                                                       r["sd_pooled"], alpha_fw)
    for r in rows:
        if not r["checkable"]:
            r["verdict"] = NOT_CHECKABLE
    return rows


_TESTS = {
    "superiority": "two-sided exact Mann-Whitney test of the two estimators' independent runs "
                   "(direction from the rank-biserial correlation P(A>B) - P(A<B))",
    "equivalence": "TOST: two one-sided Welch t-tests of |mean difference| < margin (refuted "
                   "when the complement |mean difference| > margin is significant)",
    "noninferiority": "one-sided Welch t-test of mean difference > -margin (refuted when "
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
    rows = _verdicts(claim.kind, *_comparisons(claim, instances, results), alpha_fw, margin)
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
              "runs": runs, "samples": "independent: every estimator has streams of its own "
                                         "(execution.run_seeds)"}
    if claim.kind != "superiority":
        inputs["margin"] = margin
        inputs["learning_floor"] = LEARNING_FLOOR
    return CheckResult(name=claim.id, inputs=inputs,
                       numbers={"instances": inst_verdicts, "counts": counts,
                                "comparisons": len(rows)},
                       verdict=overall, detail=detail, rows=tuple(rows))


def evaluate_claims(instances, results, *, alpha_fw=0.05, margin=0.05, runs=None,
                    claims=CLAIMS) -> list[CheckResult]:
    """:func:`evaluate_claim` for every claim whose estimators were run."""
    return [evaluate_claim(c, instances, results, alpha_fw=alpha_fw, margin=margin, runs=runs)
            for c in claims]
