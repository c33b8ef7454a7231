r"""The number of runs by design: every claim family decidable, with power, before any training.

A claim is a *family* of m comparisons (its pairs of estimators on every instance), decided by
Holm's step-down method at family-wise error rate :data:`ALPHA_FW`
(:func:`upg_theory.experiments.claims.decide`). Two conditions fix the runs R per estimator:

1. **Decidable at all**: Holm can reject only if :math:`m\,p_{\min} \le \alpha`, where
   :math:`p_{\min}` is the smallest p-value the test can return: :math:`2/\binom{2R}{R}` for the
   exact two-sided Mann-Whitney test of R runs against R (:func:`min_pvalue`; the former paired
   signed-rank test had :math:`2/2^R`: with R = 10, 0.00195, so a family of 36 could never be
   decided), :math:`2/(n!)^k` for the pooled exact test of the orders of n estimators on k
   instances (the ranking claim, :func:`upg_theory.experiments.ranking.pooled_kendall`; R does
   not change it), 0 for the t-tests of TOST / non-inferiority.
2. **Power**: the family is *decided* -- every one of its m comparisons declared -- with
   probability at least :data:`POWER` = 0.8 when every comparison has a true effect of the
   stated size. By the union bound it suffices that each comparison, tested at level
   :math:`\alpha/m` (the strictest Holm step), is missed with probability at most
   :math:`(1 - 0.8)/m`; no independence between comparisons is assumed.

Stated effect and variance assumption
-------------------------------------
The effect is a shift of :data:`EFFECT` = 0.05 of normalised area (the equivalence margin) and
the per-run standard deviation of the area is taken to be :data:`ASSUMED_SD` = 0.05 (a
standardised effect of 1). The pilot (seed 0, 75 iterations, 10 runs, RiverSwim and the random
MDP of ``--quick``) measured SDs of 0.014-0.088 for the GPOMDP / UGPOMDP / α-UGPOMDP areas on the
random MDP and 0.19-0.33 on RiverSwim, whose runs either find the distant reward or do not: there
the design detects shifts about six times larger; each comparison of the report states the shift
it could detect (:func:`detectable_shift`). Per comparison, with :math:`z_q` the normal quantile,

.. math::
    R \ge \frac{2\sigma^2}{\delta^2}\,\frac{(z_{1-\alpha/(2m)} + z_{1-\beta/m})^2}{e}

for Mann-Whitney, where :math:`\beta = 1 - 0.8` and :math:`e` = :data:`MW_EFFICIENCY` = 0.864 is
the smallest asymptotic efficiency of Mann-Whitney relative to the t-test over continuous
location families (Hodges & Lehmann 1956); for the Welch t-tests (one-sided, level
:math:`\alpha/m`; TOST needs both sides, so each may miss with probability :math:`\beta/(2m)`)
the same with t quantiles of :math:`2R - 2` degrees of freedom and e = 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..distributions import norm_isf, t_ppf
from .twosample import mannwhitney_min_p

__all__ = ["ALPHA_FW", "POWER", "EFFECT", "ASSUMED_SD", "MW_EFFICIENCY", "SHIPPED_FAMILIES",
           "Family", "min_pvalue", "runs_to_decide", "runs_for_power", "design_runs",
           "detectable_shift", "claim_families", "check_design"]

ALPHA_FW = 0.05
POWER = 0.8
EFFECT = 0.05
ASSUMED_SD = 0.05
MW_EFFICIENCY = 0.864
#: (kind, m) of the claims on the default suite: 6 MDPs x 2 γ = 12 instances; Figs. 3 and 5 have
#: two pairs per instance (24), Fig. 4 three (36), the others one (12).
SHIPPED_FAMILIES = (("superiority", 12), ("superiority", 24), ("superiority", 36),
                    ("equivalence", 12), ("noninferiority", 12))


@dataclass(frozen=True)
class Family:
    """One claim's family of comparisons: ``kind``, size ``m``; for the ranking claim (one pooled
    test, m = 1) the number of estimators ranked and of instances."""

    claim: str
    kind: str
    m: int
    n_ranked: int = 0
    instances: int = 1


def min_pvalue(kind: str, runs: int, n_ranked: int = 0, instances: int = 1) -> float:
    """Smallest p-value of the test of ``kind`` ("ranking": the pooled exact test of the orders of
    ``n_ranked`` estimators on ``instances`` instances)."""
    if kind == "superiority":
        return mannwhitney_min_p(runs, runs)
    if kind == "ranking":  # the pooled exact test over the instances (ranking.pooled_kendall)
        return min(1.0, 2.0 / math.factorial(n_ranked) ** instances)
    return 0.0


def runs_to_decide(m: int, alpha: float = ALPHA_FW, cap: int = 10_000) -> int:
    """Smallest R with ``m * min_pvalue("superiority", R) <= alpha``."""
    R = 2
    while m * mannwhitney_min_p(R, R) > alpha:
        R += 1
        if R > cap:
            raise ValueError(f"no R <= {cap} decides a family of {m}")
    return R


def _quantile_sum(kind: str, m: int, alpha: float, power: float, df: float | None) -> float:
    """:math:`z_{1-a} + z_{1-b}` (t quantiles when ``df`` is given) of one comparison."""
    miss = (1.0 - power) / m / (2.0 if kind == "equivalence" else 1.0)
    level = alpha / m / (2.0 if kind == "superiority" else 1.0)
    if df is None:
        return norm_isf(level) + norm_isf(miss)
    return t_ppf(1.0 - level, df) + t_ppf(1.0 - miss, df)


def runs_for_power(kind: str, m: int, effect: float = EFFECT, sd: float = ASSUMED_SD,
                   alpha: float = ALPHA_FW, power: float = POWER) -> int:
    """Runs per estimator so that a family of ``m`` comparisons of ``kind``, each with a true
    effect ``effect`` (per-run SD ``sd``), is decided with probability ``>= power`` (module doc).
    """
    ratio = 2.0 * (sd / effect) ** 2
    if kind == "superiority":
        R = math.ceil(ratio * _quantile_sum(kind, m, alpha, power, None) ** 2 / MW_EFFICIENCY)
        return max(R, runs_to_decide(m, alpha))
    R = 2
    while R < ratio * _quantile_sum(kind, m, alpha, power, 2.0 * R - 2.0) ** 2:
        R += 1
    return R


def design_runs(families=SHIPPED_FAMILIES, **kw) -> int:
    """The runs that decide every ``(kind, m)`` of ``families`` with power (the shipped R)."""
    return max(runs_for_power(kind, m, **kw) for kind, m in families)


def detectable_shift(kind: str, m: int, runs: int, sd: float, alpha: float = ALPHA_FW,
                     power: float = POWER) -> float:
    """The effect a family of ``m`` would decide with probability ``power`` at ``runs`` runs when
    the per-run SD is ``sd`` (the inverse of :func:`runs_for_power`, normal quantiles)."""
    e = MW_EFFICIENCY if kind == "superiority" else 1.0
    return float(sd * math.sqrt(2.0 / (runs * e)) * _quantile_sum(kind, m, alpha, power, None))


def claim_families(claims, gammas_of_instances, labels, ranked_labels=()) -> list[Family]:
    """The family of every claim whose estimators are all in ``labels``, over the instances.

    ``gammas_of_instances`` lists the γ of each instance; ``ranked_labels`` are the estimators
    the ranking claim orders (one pooled exact test over the instances).
    """
    labels = set(labels)
    out = []
    for c in claims:
        m = sum(len(c.pairs(g)) for g in gammas_of_instances
                if all(a in labels and b in labels for a, b in c.pairs(g)))
        if m:
            out.append(Family(c.id, c.kind, m))
    n = len(ranked_labels)
    if n >= 3 and gammas_of_instances:
        out.append(Family("sec4.2.bound_ranking_predicts_training", "ranking", 1, n,
                          len(gammas_of_instances)))
    return out


def check_design(families, runs: int, alpha: float = ALPHA_FW, adjust: bool = True):
    """``(runs, notes)``: check that every family can reach ``alpha`` before any training.

    A family with ``m * p_min > alpha`` either raises the runs to the smallest R that decides it
    (``adjust``, a note says so) or is refused: :class:`~upg_theory.errors.UserInputError` with one
    line naming the family, m, p_min and α. The ranking family cannot be helped by more runs and
    is always refused.
    """
    from ..errors import UserInputError

    notes = []
    for f in families:
        p = min_pvalue(f.kind, runs, f.n_ranked, f.instances)
        if f.m * p <= alpha:
            continue
        line = (f"claim {f.claim}: a family of m = {f.m} comparisons cannot reach α = {alpha:g} "
                f"(smallest p-value {p:.3g}, m·p_min = {f.m * p:.3g}")
        if f.kind == "ranking" or not adjust:
            raise UserInputError(line + (f" with {f.n_ranked} estimators ranked)" if f.kind == "ranking"
                                         else f" with {runs} runs)"))
        new = runs_to_decide(f.m, alpha)
        notes.append(line + f" with {runs} runs); runs raised to {new}")
        runs = new
    return runs, notes
