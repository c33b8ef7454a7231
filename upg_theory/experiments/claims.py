"""The claims of Section 5 and Appendix H as tested findings (one :class:`CheckResult` each).

Every claim quotes the paper's sentences (:attr:`Claim.quote`, verbatim) and is one *reading*
of them: per iteration (the paper's Figs. 3, 4, 5, 8, 10, 11) or per sampled transition (Figs. 9,
12). A sentence about sample complexity or sample efficiency has both readings, each a claim of
its own with its own verdict (ids ending in ``_per_transition`` / ``_per_iteration``); what a
sentence says that cannot be tested here is stated in :attr:`Claim.note`.

Every claim is a family of two-sample comparisons (see :mod:`upg_theory.experiments.twosample`)
of a statistic of :mod:`upg_theory.experiments.curves` over the instances (MDP, γ) of the
experiment, decided by :func:`decide`: Holm's correction over the whole family for each
direction, at family-wise level ``alpha_fw`` (0.05 by default). The number of runs makes every
family decidable, with power, by design (:mod:`upg_theory.experiments.power`).
A comparison's verdict is :data:`~.verdicts.HOLDS` (significant in the claimed direction),
:data:`~.verdicts.REFUTED` (significant in the opposite direction) or
:data:`~.verdicts.NOT_SIGNIFICANT`; an instance's verdict combines its comparisons (worst first)
and so does the overall verdict over the instances. "Competitive" and "not worse" are
non-inferiority at the margin, and need a reference that learned: below
:data:`LEARNING_FLOOR` a comparison is not checkable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..checks.result import CheckResult
from . import curves, paired, power, twosample
from .verdicts import HOLDS, NOT_CHECKABLE, NOT_SIGNIFICANT, REFUTED, combine

__all__ = ["Claim", "CLAIMS", "READINGS", "LEARNING_FLOOR", "MIN_RELATIVE_GAP", "checkable",
           "budget", "statistic", "decide", "evaluate_claim", "evaluate_claims"]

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
    """One claim of the paper, in one reading.

    Attributes
    ----------
    id, statement, source : str
        ``statement`` is the formalisation that is tested (short), ``source`` where the paper
        says it.
    kind : {"superiority", "equivalence", "noninferiority"}
    axis : {"iterations", "interactions"}
        Which statistic of :mod:`~.curves` decides it: per iteration, or per sampled transition
        at the budget of :func:`budget`.
    pairs : callable ``gamma -> list of (a, b)``
        Comparisons "a outperforms b" (or "a is competitive with / not worse than b").
    quote : tuple of str
        The paper's sentences the claim formalises, verbatim (a test finds each in the paper's
        text after whitespace normalisation).
    note : str
        What of the quoted sentence the formalisation does not test here, and why.
    """

    id: str
    statement: str
    source: str
    kind: str
    axis: str
    pairs: Callable
    quote: tuple = ()
    note: str = ""

    @property
    def reading(self) -> str:
        """``"per iteration"`` or ``"per transition"`` (the reading of :attr:`axis`)."""
        return READINGS[self.axis]


#: The reader-facing name of each axis.
READINGS = {"iterations": "per iteration", "interactions": "per transition"}


def _alpha_ranking(gamma):
    others = ("ugpomdp", "alpha_ugpomdp_0.25", "alpha_ugpomdp_0.5")
    if gamma >= 0.99:  # "0.75-UGPOMDP behaves the worst on Acrobot" (gamma = 0.99)
        return [(o, "alpha_ugpomdp_0.75") for o in others]
    return [("alpha_ugpomdp_0.75", o) for o in others]  # "the opposite on Pendulum" (0.95)


# ------------------------------------------------------------------ the paper's sentences
_Q_FIG3 = ("In all four environments, both UGPOMDP and 0.5-UGPOMDP outperform GPOMDP, "
           "demonstrating the effectiveness of the unbiased gradient methods with random horizon.",)
_Q_ALPHA05 = ("Notably, 0.5-UGPOMDP outperforms UGPOMDP on Acrobot and Pendulum, and remains "
              "competitive on CartPole and LunarLander, which validates the sample complexity "
              "analysis in § 4.2 and Fig. 2.",)
_Q_FIG4 = ("For CartPole and LunarLander, they are all competitive; while 0.75-UGPOMDP behaves "
           "the worst on Acrobot, the result is the opposite on Pendulum.",
           "From the sample complexity analysis in Fig. 2, it is coherent that $\\alpha = 0, "
           "0.25$, or 0.5 leads to better sample complexity than $\\alpha = 0.75$ with "
           "$\\gamma = 0.99$ (red line in Fig. 2).",
           "For Pendulum, we use $\\gamma = 0.95$ as shown in Appendix H.1. From Fig. 2, it also "
           "makes sense that $\\alpha = 0.75$ leads to better sample complexity than $\\alpha = 0, "
           "0.25$, or 0.5 with $\\gamma = 0.95$ (white line in Fig. 2).")
_Q_FIG5 = ("In both CartPole and Pendulum environments, UGPOMDP outperforms both RPG and Q-PGT",)
_Q_EFFICIENCY = ("Examining Figs. 8 to 12, it is clear that UGPOMDP shows better sample efficiency "
                 "compared to GPOMDP for Acrobot, Pendulum, and MountainCarContinuous, and performs "
                 "practically the same for CartPole and Lunar Lander (even when using a twice "
                 "larger horizon on average).",)
_Q_FIG11 = ("With a horizon twice as large, GPOMDP shows a similar convergence speed in terms of "
            "the number of iterations and a similar discounted episodic reward but achieves a "
            "considerably better discounted episodic reward for Acrobot, and a slightly better "
            "discounted episodic reward for CartPole and LunarLander.",
            "The Pendulum environment cannot be strictly compared between figures due to different "
            "gamma values, but in Fig. 8, GPOMDP is generally worse than UGPOMDP, whereas in "
            "Fig. 11, it is competitive or even better.")

#: Why the environment split of a sentence is not checked: said once, used by several claims.
_NO_STAND_INS = ("The tabular suite has no stand-ins for the paper's Gym environments (no "
                 "instance plays CartPole, LunarLander, Acrobot or Pendulum), so the sentence's "
                 "split by environment is not checkable here")
_NOTE_ALPHA05 = (_NO_STAND_INS + "; both of its halves are tested on every instance instead: "
                 "'outperforms' (stronger than the paper claims where it says only 'competitive') "
                 "and 'remains competitive' (non-inferiority at the margin, which the sentence "
                 "implies on all four environments). 'Validates the sample complexity analysis' "
                 "asks for the per-transition reading too.")
_NOTE_FIG4 = ("γ stands for the environment, as in the paper (Acrobot at γ = 0.99, Pendulum at "
              "γ = 0.95, App. H.1); 'for CartPole and LunarLander, they are all competitive' has "
              "no stand-in here and is not tested.")
_NOTE_EFFICIENCY = (_NO_STAND_INS + "; 'better sample efficiency' is tested on every instance.")
_NOTE_FIG12 = ("'Performs practically the same ... even when using a twice larger horizon': "
               "UGPOMDP not worse than GPOMDP(2H) by more than the margin, on every instance. "
               + _NO_STAND_INS + ".")
_NOTE_FIG11 = ("'Competitive or even better' is one-sided: non-inferiority of GPOMDP(2H) at the "
               "margin (an equivalence test would count 'even better' against it). "
               + _NO_STAND_INS + ".")


def _readings(statement, source, kind, pairs, quote, note, axes):
    """One :class:`Claim` per reading in ``axes``: ``{axis: id}``."""
    return tuple(Claim(cid, statement, source, kind, axis, pairs, quote, note)
                 for axis, cid in axes.items())


CLAIMS = (
    Claim("fig3.unbiased_outperform_gpomdp",
          "Both UGPOMDP and 0.5-UGPOMDP outperform GPOMDP (H = 1/(1-γ))",
          "Section 5, Fig. 3 (App. H.2, Fig. 8)", "superiority", "iterations",
          lambda g: [("ugpomdp", "gpomdp_H"), ("alpha_ugpomdp_0.5", "gpomdp_H")], _Q_FIG3),
    *_readings("0.5-UGPOMDP outperforms UGPOMDP", "Section 5, Fig. 3", "superiority",
               lambda g: [("alpha_ugpomdp_0.5", "ugpomdp")], _Q_ALPHA05, _NOTE_ALPHA05,
               {"iterations": "fig3.alpha05_outperforms_ugpomdp",
                "interactions": "fig3.alpha05_outperforms_ugpomdp_per_transition"}),
    *_readings("0.5-UGPOMDP remains competitive with UGPOMDP (not worse by more than the "
               "margin)", "Section 5, Fig. 3", "noninferiority",
               lambda g: [("alpha_ugpomdp_0.5", "ugpomdp")], _Q_ALPHA05, _NOTE_ALPHA05,
               {"iterations": "fig3.alpha05_competitive_with_ugpomdp",
                "interactions": "fig3.alpha05_competitive_with_ugpomdp_per_transition"}),
    *_readings("0.75-UGPOMDP is the worst of α ∈ {0, 0.25, 0.5, 0.75} at γ = 0.99 and the "
               "best at γ = 0.95", "Section 5, Fig. 4 (and Fig. 2)", "superiority",
               _alpha_ranking, _Q_FIG4, _NOTE_FIG4,
               {"iterations": "fig4.alpha075_ranking",
                "interactions": "fig4.alpha075_ranking_per_transition"}),
    Claim("fig5.ugpomdp_outperforms_rpg_qpgt", "UGPOMDP outperforms both RPG and Q-PGT",
          "Section 5, Fig. 5; App. H.3, Fig. 10", "superiority", "iterations",
          lambda g: [("ugpomdp", "rpg"), ("ugpomdp", "qpgt")], _Q_FIG5,
          "CartPole and Pendulum have no stand-ins here; tested on every instance."),
    *_readings("UGPOMDP shows better sample efficiency than GPOMDP (H = 1/(1-γ))",
               "App. H.2, Figs. 8 and 9", "superiority", lambda g: [("ugpomdp", "gpomdp_H")],
               _Q_EFFICIENCY, _NOTE_EFFICIENCY,
               {"interactions": "fig9.ugpomdp_outperforms_gpomdp_per_interaction",
                "iterations": "fig9.ugpomdp_outperforms_gpomdp_per_iteration"}),
    Claim("fig11.gpomdp_2h_competitive",
          "GPOMDP with the doubled horizon 2/(1-γ) is competitive with UGPOMDP or even better "
          "(not worse by more than the margin)", "App. H.2, Fig. 11",
          "noninferiority", "iterations", lambda g: [("gpomdp_2H", "ugpomdp")], _Q_FIG11,
          _NOTE_FIG11),
    *_readings("UGPOMDP is at least as sample efficient as GPOMDP with the doubled horizon "
               "2/(1-γ) (not worse by more than the margin)", "App. H.2, Figs. 11 and 12",
               "noninferiority", lambda g: [("ugpomdp", "gpomdp_2H")], _Q_EFFICIENCY, _NOTE_FIG12,
               {"interactions": "fig12.ugpomdp_not_worse_than_gpomdp_2h_per_interaction",
                "iterations": "fig12.ugpomdp_not_worse_than_gpomdp_2h_per_iteration"}),
)


def checkable(inst) -> bool:
    """Whether training can improve on the start at all (``J* - J0`` above rounding)."""
    return inst.gap > MIN_RELATIVE_GAP * max(1.0, abs(inst.J_star))


def budget(runs: dict, labels) -> float:
    """The per-transition budget B of a comparison: the smallest total of sampled transitions
    that any run of the estimators ``labels`` reaches (so that every run covers ``[0, B]``).

    ``runs[label] = (J (R, K+1), interactions (R, K+1))``.
    """
    return float(min(runs[lab][1][:, -1].min() for lab in labels))


def statistic(inst, runs: dict, labels, axis: str) -> tuple[dict, float | None]:
    """``({label: (R,) statistic}, budget)`` on one instance (budget None for iterations).

    ``runs[label] = (J (R, K+1), interactions (R, K+1))``. Per iteration: the area under the
    normalised curve over the K iterations; per transition: the area over ``[0, B]`` of the
    normalised J of the iterate in force after t sampled transitions, B = :func:`budget`
    (:func:`~.curves.auc_interactions`), so that every estimator is read at the same numbers
    of transitions.
    """
    if axis == "iterations":
        return {lab: curves.auc_iterations(curves.normalise(runs[lab][0], inst.J0, inst.J_star))
                for lab in labels}, None
    B = budget(runs, labels)
    return {lab: curves.auc_interactions(curves.normalise(runs[lab][0], inst.J0, inst.J_star),
                                         runs[lab][1], B) for lab in labels}, B


def _superiority_pvalues(a, b) -> tuple[float, float]:
    r"""``(p for "A > B", p for "A < B")``: each one-sided Mann-Whitney p-value doubled.

    The smaller of the two is the two-sided p-value :func:`~.twosample.mannwhitney_p` and the
    other is 1: the exact null law of U is symmetric about :math:`R_aR_b/2`, so
    :math:`P(U \ge u) \ge 1/2` when u lies at or below the centre, and the normal approximation
    with continuity correction (ties) gives :math:`\Phi(\cdot) \ge 1/2` there too. The side is
    that of the rank-biserial correlation (U above or below the centre).
    """
    p = twosample.mannwhitney_p(a, b)
    r = twosample.summarise_two_samples(a, b).rank_biserial
    return (p if r > 0 else 1.0), (p if r < 0 else 1.0)


def _pvalues(kind, a, b, margin):
    """``(p for the claim, p against it)`` of one comparison (before Holm)."""
    if kind == "superiority":
        return _superiority_pvalues(a, b)
    if kind == "equivalence":
        return twosample.welch_tost_p(a, b, margin)
    return twosample.welch_noninferiority_p(a, b, margin)


def _holm_verdicts(rows, alpha_fw):
    """Holm over ``rows`` for each direction (``p_for``, ``p_against``), then verdicts.

    A comparison holds when its adjusted p for the claim is at most ``alpha_fw``, is refuted
    when its adjusted p against the claim is; ``p_decisive`` is the adjusted p that decided
    (for a non-significant comparison the smaller of the two), ``p_opposite`` the other one.
    """
    adj_for = paired.holm([r["p_for"] for r in rows])
    adj_against = paired.holm([r["p_against"] for r in rows])
    for r, pf, pa in zip(rows, adj_for, adj_against):
        r["p_holm"], r["p_holm_against"] = float(pf), float(pa)
        r["verdict"] = HOLDS if pf <= alpha_fw else REFUTED if pa <= alpha_fw else NOT_SIGNIFICANT
        against = r["verdict"] == REFUTED or (r["verdict"] == NOT_SIGNIFICANT and pa < pf)
        r["decided_by"] = "against" if against else "for"
        r["p_decisive"], r["p_opposite"] = (float(pa), float(pf)) if against else (float(pf), float(pa))
    return rows


def decide(kind: str, comparisons, alpha_fw: float = 0.05, margin: float = 0.05) -> list[dict]:
    """The shipped decision rule of one claim family.

    Parameters
    ----------
    kind : {"superiority", "equivalence", "noninferiority"}
    comparisons : list of (a, b)
        The per-run statistics of the two estimators of each comparison of the family.
    alpha_fw : float
        Family-wise level of each direction's Holm family. For superiority the p-values of a
        direction are one-sided p-values doubled (:func:`_superiority_pvalues`), so the two
        directions together err with probability at most ``alpha_fw``, as a two-sided test.
    margin : float
        Equivalence / non-inferiority margin.

    Returns
    -------
    list of dict
        Per comparison: effect sizes (:func:`~.twosample.summarise_two_samples`), ``p_for``,
        ``p_against`` (raw), ``p_holm`` and ``p_holm_against`` (Holm-adjusted), ``p_decisive``
        and ``p_opposite`` (see :func:`_holm_verdicts`) and ``verdict`` (holds / refuted / not
        significant).
    """
    rows = []
    for a, b in comparisons:
        p_for, p_against = _pvalues(kind, a, b, margin)
        rows.append({**twosample.summarise_two_samples(a, b).to_dict(),
                     "p_for": float(p_for), "p_against": float(p_against)})
    return _holm_verdicts(rows, alpha_fw)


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
        stats, B = statistic(inst, data, sorted({x for p in pairs for x in p}), claim.axis)
        for a, b in pairs:
            if claim.kind != "superiority" and float(np.mean(stats[b])) < LEARNING_FLOOR:
                rows.append({"instance": inst.key, "a": a, "b": b, "checkable": False,
                             "mean_b": float(np.mean(stats[b])),
                             "reason": f"the reference {b} learned too little: mean normalised "
                                       f"area {np.mean(stats[b]):.3f} < {LEARNING_FLOOR}"})
                continue
            rows.append({"instance": inst.key, "mdp": inst.name, "gamma": inst.gamma, "a": a,
                         "b": b, "checkable": True, "mean_a": float(np.mean(stats[a])),
                         "mean_b": float(np.mean(stats[b])), "budget": B,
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
    "superiority": "two-sided exact Mann-Whitney test of the two estimators' independent runs, "
                   "as one one-sided test per direction with its p doubled (p for: A > B; p "
                   "against: A < B; Holm over the family for each direction)",
    "equivalence": "TOST: two one-sided Welch t-tests of |mean difference| < margin (refuted "
                   "when the complement |mean difference| > margin is significant)",
    "noninferiority": "one-sided Welch t-test of mean difference > -margin (refuted when "
                      "mean difference < -margin is significant)",
}

_AXES = {
    "iterations": "area under the normalised exact-J curve (J - J0)/(J* - J0) over the "
                  "iterations (trapezoid, divided by K)",
    "interactions": "area under the normalised exact-J curve (J - J0)/(J* - J0) over sampled "
                    "transitions up to the budget B, divided by B, where B (column *budget*) is "
                    "the smallest total of sampled transitions any run of the compared "
                    "estimators reaches and J after t transitions is that of the iterate in "
                    "force (the step curve): every estimator read at equal numbers of transitions",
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
    detail = (f"{claim.statement} ({claim.reading}): {counts[HOLDS]} instance(s) hold, {counts[NOT_SIGNIFICANT]} "
              f"show no significant difference, {counts[REFUTED]} refute it"
              + (f", {counts[NOT_CHECKABLE]} cannot test it" if counts[NOT_CHECKABLE] else "")
              + f" (Holm, family-wise level {alpha_fw}).")
    inputs = {"statement": claim.statement, "source": claim.source, "kind": claim.kind,
              "reading": claim.reading, "quote": list(claim.quote), "note": claim.note,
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
