r"""Unpaired comparisons of two estimators: exact Mann-Whitney, Welch TOST / non-inferiority.

The runs of two estimators are independent samples (each estimator has its own streams, see
:func:`upg_theory.experiments.execution.run_seeds`): a paired test would gain nothing (per-run
areas of two estimators sharing a seed were measured to be essentially uncorrelated) and its
smallest p-value, :math:`2/2^R` for the signed-rank test, is far too coarse for a Holm family
of 36 comparisons. So, for samples ``a`` (R_a runs) and ``b`` (R_b runs) of a statistic:

* **superiority** ("A outperforms B"): the two-sided Mann-Whitney U test with its *exact* null
  distribution when there are no ties (smallest p-value :math:`2/\binom{R_a+R_b}{R_a}`, e.g.
  1.1e-5 at R = 10 against 10), the tie-corrected normal approximation otherwise; the sign of
  the rank-biserial correlation :math:`r = 2U_a/(R_aR_b) - 1 = P(A>B) - P(A<B)` gives the
  direction;
* **equivalence** ("A and B are competitive", |mean a - mean b| < margin): two one-sided Welch
  t-tests (TOST);
* **non-inferiority** ("A is not worse than B by more than the margin"): one one-sided Welch
  t-test.

Effect sizes (:func:`summarise_two_samples`): the difference of the means with its 95 % Welch
interval and ``r``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..distributions import t_cdf, t_ppf, t_sf

__all__ = ["TwoSampleSummary", "summarise_two_samples", "mannwhitney_p", "mannwhitney_min_p",
           "u_statistic", "welch_tost_p", "welch_noninferiority_p"]


@dataclass(frozen=True)
class TwoSampleSummary:
    """Effect sizes of ``a`` against ``b`` (independent samples)."""

    n_a: int
    n_b: int
    mean: float
    ci_low: float
    ci_high: float
    rank_biserial: float

    def to_dict(self) -> dict:
        return {"n": self.n_a, "n_b": self.n_b, "mean_diff": self.mean, "ci95_low": self.ci_low,
                "ci95_high": self.ci_high, "rank_biserial": self.rank_biserial}


def _samples(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or b.ndim != 1 or a.size < 2 or b.size < 2:
        raise ValueError(f"samples must be 1-D with at least 2 values; got {a.shape}, {b.shape}")
    return a, b


def _welch(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Difference of the means, its standard error and the Welch-Satterthwaite degrees of freedom."""
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    if se == 0.0:
        return float(a.mean() - b.mean()), 0.0, float(a.size + b.size - 2)
    df = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
    return float(a.mean() - b.mean()), se, float(df)


def u_statistic(a, b) -> float:
    r""":math:`U_a` = number of pairs with :math:`a_i > b_j` plus half the ties (equal to the rank
    sum of ``a`` in the pooled sample minus :math:`R_a(R_a+1)/2`)."""
    a, b = _samples(a, b)
    sb = np.sort(b)
    below = np.searchsorted(sb, a, side="left")
    upto = np.searchsorted(sb, a, side="right")
    return float(below.sum() + 0.5 * (upto - below).sum())


def summarise_two_samples(a, b) -> TwoSampleSummary:
    """:class:`TwoSampleSummary` of ``a`` against ``b``."""
    a, b = _samples(a, b)
    mean, se, df = _welch(a, b)
    half = t_ppf(0.975, df) * se
    rb = 2.0 * u_statistic(a, b) / (a.size * b.size) - 1.0
    return TwoSampleSummary(n_a=int(a.size), n_b=int(b.size), mean=mean, ci_low=mean - half,
                            ci_high=mean + half, rank_biserial=float(rb))


@lru_cache(maxsize=64)
def _u_survival(n1: int, n2: int) -> np.ndarray:
    r"""``sf[u] = P(U >= u)`` of the exact null distribution of U for sizes (n1, n2), no ties.

    The counts are the coefficients of the Gaussian binomial
    :math:`\binom{n_1+n_2}{n_1}_q = \prod_{i=1}^{n_1}(1-q^{n_2+i})/(1-q^i)`, in exact integers
    (power series truncated past degree :math:`n_1n_2`, the degree of the result).
    """
    L = n1 * n2 + 1
    f = np.zeros(L, dtype=object)
    f[0] = 1
    for i in range(1, n1 + 1):
        k = n2 + i
        if k < L:
            f[k:] = f[k:] - f[:-k]                       # times (1 - q^k)
        pad = (-L) % i                                   # divided by (1 - q^i): g[j] = f[j] + g[j-i]
        g = np.concatenate([f, np.zeros(pad, dtype=object)]).reshape(-1, i)
        f = np.cumsum(g, axis=0, dtype=object).ravel()[:L]
    total = math.comb(n1 + n2, n1)
    tail = np.cumsum(f[::-1], dtype=object)[::-1]        # counts of U >= u
    return np.array([int(c) / total for c in tail], dtype=np.float64)


def mannwhitney_min_p(n_a: int, n_b: int) -> float:
    r"""Smallest two-sided exact p-value: :math:`2/\binom{n_a+n_b}{n_a}` (complete separation)."""
    return min(1.0, 2.0 / math.comb(int(n_a) + int(n_b), int(n_a)))


def mannwhitney_p(a, b) -> float:
    """Two-sided Mann-Whitney p-value of ``a`` against ``b`` (1.0 when every value is equal).

    Exact without ties (:func:`_u_survival`, equal to ``scipy.stats.mannwhitneyu(method="exact")``);
    with ties, the tie-corrected normal approximation with continuity correction (scipy's
    ``method="asymptotic"``).
    """
    a, b = _samples(a, b)
    x = np.concatenate([a, b])
    if np.all(x == x[0]):
        return 1.0
    u = u_statistic(a, b)
    n1, n2 = a.size, b.size
    if np.unique(x).size == x.size:
        u_big = int(round(max(u, n1 * n2 - u)))
        return float(min(1.0, 2.0 * _u_survival(n1, n2)[u_big]))
    from scipy import stats

    return float(stats.mannwhitneyu(a, b, method="asymptotic", alternative="two-sided").pvalue)


def _one_sided_welch(a, b, shift: float, greater: bool) -> float:
    """p-value of H0: mean(a) - mean(b) <= shift (``greater``) or >= shift (not ``greater``)."""
    mean, se, df = _welch(a, b)
    if se == 0.0:  # no spread at all: the hypothesis is decided without error
        return 0.0 if ((mean > shift) if greater else (mean < shift)) else 1.0
    t = (mean - shift) / se
    return t_sf(t, df) if greater else t_cdf(t, df)


def welch_tost_p(a, b, margin: float) -> tuple[float, float]:
    """``(p_equivalent, p_different)`` for ``|mean(a) - mean(b)| < margin`` (independent samples).

    ``p_equivalent`` is the TOST p-value (max of the two one-sided Welch tests); ``p_different``
    tests the complement ``|difference| > margin`` (Bonferroni over its two directions).
    """
    a, b = _samples(a, b)
    p_eq = max(_one_sided_welch(a, b, -margin, True), _one_sided_welch(a, b, margin, False))
    p_out = min(1.0, 2.0 * min(_one_sided_welch(a, b, margin, True),
                               _one_sided_welch(a, b, -margin, False)))
    return p_eq, p_out


def welch_noninferiority_p(a, b, margin: float) -> tuple[float, float]:
    """``(p_not_worse, p_worse)``: H0 mean(a) - mean(b) <= -margin, and its complement."""
    a, b = _samples(a, b)
    return (_one_sided_welch(a, b, -margin, True), _one_sided_welch(a, b, -margin, False))
