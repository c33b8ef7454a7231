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

Stated effect: one per-run SD
-----------------------------
The effect is a shift of one per-run standard deviation of the normalised area (a standardised
effect d = :data:`STANDARDISED_EFFECT` = 1; the constants :data:`EFFECT` = 0.05 and
:data:`ASSUMED_SD` = 0.05 are that ratio and the area scale of the equivalence margin). The
Mann-Whitney test depends on the runs only through their ranks, so its power against a shift of
d SDs is the same at every spread: the design holds on every instance, whatever its variance.
What d = 1 is in area units varies with the instance, and the design says so before any
evaluation run, from the **pilot variance** -- the areas of the tuning runs of every estimator at
its chosen step (:mod:`~.stepsize`, seeds disjoint from the evaluation seeds), pooled over the
estimators (:func:`instance_power`). At the paper's scale the pilot SDs run from 0.002
(CliffWalking) to 0.19 (RiverSwim, whose runs either find the distant reward or do not), so the
design decides shifts of 0.002-0.19 of area. Deciding an absolute 0.05 everywhere would need
7-1159 runs per estimator by instance, about 4.4 times the default's runs (the column *runs to
decide 0.05* of the report), beyond its budget. The tests of "competitive" and "not worse" have
a fixed margin in area units (0.05), so their power does depend on the spread: at the shipped
runs it is 0.8 only where the per-run SD is at most about the margin, and
:func:`instance_power` states, per instance, the power of those tests at the pilot SD (a "no
significant difference" there is then read as underpowered, not as evidence). Each comparison
of the report also states the shift it could detect at the spread of its evaluation runs
(:func:`detectable_shift`).

Per comparison, with :math:`z_q` the normal quantile,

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

from ..distributions import norm_isf, norm_sf, t_ppf
from .twosample import mannwhitney_min_p

__all__ = ["ALPHA_FW", "POWER", "EFFECT", "ASSUMED_SD", "STANDARDISED_EFFECT", "MW_EFFICIENCY",
           "SHIPPED_FAMILIES", "Family", "min_pvalue", "runs_to_decide", "runs_for_power",
           "design_runs", "detectable_shift", "margin_power", "pooled_sd", "instance_power",
           "claim_families", "check_design"]

ALPHA_FW = 0.05
POWER = 0.8
EFFECT = 0.05
ASSUMED_SD = 0.05
#: The design's effect in per-run SDs (module doc): EFFECT / ASSUMED_SD.
STANDARDISED_EFFECT = EFFECT / ASSUMED_SD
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


def margin_power(kind: str, m: int, runs: int, sd: float, margin: float = EFFECT,
                 alpha: float = ALPHA_FW) -> float:
    r"""Power of one comparison of a family of ``m`` margin tests (``"noninferiority"``: one
    Welch test; ``"equivalence"``: TOST, both) when the two estimators are equal, at per-run SD
    ``sd``: normal approximation at level :math:`\alpha/m` per side, with
    :math:`s = \sigma\sqrt{2/R}`: :math:`\Phi(\delta/s - z)` and
    :math:`\max(0, 2\Phi(\delta/s - z) - 1)`. A lower bound for the shipped rule: Holm's
    later steps test at levels above :math:`\alpha/m` (``tests/test_experiments_power.py``)."""
    if kind not in ("noninferiority", "equivalence"):
        raise ValueError(f"kind is {kind!r}, expected 'noninferiority' or 'equivalence'")
    if not sd > 0:
        return 1.0
    x = margin / (sd * math.sqrt(2.0 / runs)) - norm_isf(alpha / m)
    one = 1.0 - norm_sf(x)
    return one if kind == "noninferiority" else max(0.0, 2.0 * one - 1.0)


def pooled_sd(sds) -> float:
    """The pooled SD of samples of equal size, ``sqrt(mean of the variances)``, over the finite
    entries of ``sds`` (NaN when there is none)."""
    v = [float(x) ** 2 for x in sds if math.isfinite(float(x))]
    return math.sqrt(sum(v) / len(v)) if v else float("nan")


def instance_power(pilot_sd: float, families, runs: int, alpha: float = ALPHA_FW,
                   power: float = POWER) -> dict:
    """The design read at one instance's pilot SD (module doc), before any evaluation run.

    ``families``: the experiment's :class:`Family` list (the largest of each kind counts).
    Returns ``pilot_sd``; ``superiority_shift``, the shift in area units that the largest
    superiority family decides with probability ``power`` (about one pilot SD);
    ``runs_for_margin_shift``, the runs that family would need to decide a shift of
    :data:`EFFECT` in area units at this SD (what an absolute effect would cost); and per
    margin kind ``{"m", "power", "family_power"}``, the power of one comparison at equal
    estimators and its union bound for the whole family,
    :math:`1 - m(1 - p)`, with ``margin_powered`` whether every such bound reaches ``power``.
    """
    largest: dict = {}
    for f in families:
        if f.kind != "ranking":
            largest[f.kind] = max(largest.get(f.kind, 0), f.m)
    out = {"pilot_sd": pilot_sd, "superiority_shift": float("nan"), "margin": {},
           "margin_powered": True}
    if not math.isfinite(pilot_sd):
        return out
    if "superiority" in largest:
        out["superiority_shift"] = detectable_shift("superiority", largest["superiority"], runs,
                                                    pilot_sd, alpha, power)
        out["runs_for_margin_shift"] = runs_for_power("superiority", largest["superiority"],
                                                      EFFECT, max(pilot_sd, 1e-12), alpha, power)
    for kind in ("noninferiority", "equivalence"):
        if kind in largest:
            m = largest[kind]
            p = margin_power(kind, m, runs, pilot_sd, alpha=alpha)
            out["margin"][kind] = {"m": m, "power": p, "family_power": max(0.0, 1 - m * (1 - p))}
            out["margin_powered"] &= out["margin"][kind]["family_power"] >= power
    return out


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
