r"""Paired comparisons of two estimators across seeds, with Holm's correction.

The claims no longer use the paired tests (runs of different estimators are independent samples;
see :mod:`upg_theory.experiments.twosample` and :mod:`upg_theory.experiments.power`): this module
keeps :func:`holm` and :func:`average_ranks`, which they use, and the paired tests for callers
that pair their own samples.

For runs paired by seed (run ``i`` of both estimators starts from the same ``SeedSequence``
child) the differences :math:`d_i = T_i^{A} - T_i^{B}` of a statistic ``T`` are tested:

* **superiority** ("A outperforms B"): the two-sided Wilcoxon signed-rank test (exact null
  distribution for n <= 50 without ties, as scipy computes it), distribution-free and exact
  whenever :math:`d` is symmetric about 0 -- in particular when A and B are the same algorithm
  on independent streams; the sign of the median difference gives the direction;
* **equivalence** ("A and B are competitive", |mean d| < margin): two one-sided paired t-tests
  (TOST);
* **non-inferiority** ("A is not worse than B by more than the margin"): one one-sided paired t-test.

Each claim is a family of such comparisons; its p-values are adjusted by Holm's step-down method
so that the claim's family-wise error rate is at most ``alpha_fw``. Effect sizes: the mean
difference with its 95 % t-interval and the matched-pairs rank-biserial correlation
:math:`r = (W^+ - W^-)/(W^+ + W^-)` in [-1, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..distributions import t_cdf, t_ppf, t_sf

__all__ = ["PairedSummary", "summarise_pairs", "average_ranks", "wilcoxon_p", "holm", "tost_p", "noninferiority_p"]


@dataclass(frozen=True)
class PairedSummary:
    """Effect sizes of paired differences ``d = a - b``."""

    n: int
    mean: float
    ci_low: float
    ci_high: float
    median: float
    rank_biserial: float

    def to_dict(self) -> dict:
        return {"n": self.n, "mean_diff": self.mean, "ci95_low": self.ci_low,
                "ci95_high": self.ci_high, "median_diff": self.median,
                "rank_biserial": self.rank_biserial}


def average_ranks(x) -> np.ndarray:
    """Ranks 1..n of ``x`` with ties given their mean rank (``scipy.stats.rankdata``'s default)."""
    x = np.asarray(x, dtype=np.float64)
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    starts = np.flatnonzero(np.r_[True, xs[1:] != xs[:-1]])      # first index of each tie group
    ends = np.r_[starts[1:], xs.size]
    ranks = np.empty(xs.size)
    ranks[order] = np.repeat((starts + ends + 1) / 2.0, ends - starts)   # mean of ranks start+1..end
    return ranks


def _diffs(a, b) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size < 2:
        raise ValueError(f"paired samples must be 1-D of equal length >= 2; got {a.shape}, {b.shape}")
    return a - b


def _t_stats(d: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of ``d``."""
    n = d.size
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(n))


def summarise_pairs(a, b) -> PairedSummary:
    """:class:`PairedSummary` of ``a - b``."""
    d = _diffs(a, b)
    mean, se = _t_stats(d)
    half = t_ppf(0.975, d.size - 1) * se
    nz = d[d != 0]
    if nz.size:
        ranks = average_ranks(np.abs(nz))
        wp, wm = float(ranks[nz > 0].sum()), float(ranks[nz < 0].sum())
        rb = (wp - wm) / (wp + wm)
    else:
        rb = 0.0
    return PairedSummary(n=int(d.size), mean=mean, ci_low=mean - half, ci_high=mean + half,
                         median=float(np.median(d)), rank_biserial=rb)


def wilcoxon_p(a, b) -> float:
    """Two-sided Wilcoxon signed-rank p-value of ``a - b`` (zeros dropped; 1.0 if all are zero)."""
    from scipy import stats

    d = _diffs(a, b)
    if not np.any(d != 0):
        return 1.0
    return float(stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)


def _one_sided_t(d: np.ndarray, shift: float, greater: bool) -> float:
    """p-value of H0: mean(d) <= shift (``greater``) or >= shift (not ``greater``), paired t."""
    mean, se = _t_stats(d)
    if se == 0.0:  # all differences equal: the hypothesis is decided without error
        return 0.0 if ((mean > shift) if greater else (mean < shift)) else 1.0
    t = (mean - shift) / se
    return t_sf(t, d.size - 1) if greater else t_cdf(t, d.size - 1)


def tost_p(a, b, margin: float) -> tuple[float, float]:
    """``(p_equivalent, p_different)`` for the margin ``|mean(a - b)| < margin``.

    ``p_equivalent`` is the TOST p-value (max of the two one-sided tests); ``p_different`` tests
    the complement, ``|mean| > margin`` (Bonferroni over its two directions).
    """
    d = _diffs(a, b)
    p_eq = max(_one_sided_t(d, -margin, True), _one_sided_t(d, margin, False))
    p_out = min(1.0, 2.0 * min(_one_sided_t(d, margin, True), _one_sided_t(d, -margin, False)))
    return p_eq, p_out


def noninferiority_p(a, b, margin: float) -> tuple[float, float]:
    """``(p_not_worse, p_worse)``: H0 mean(a - b) <= -margin, and its complement H0 >= -margin."""
    d = _diffs(a, b)
    return _one_sided_t(d, -margin, True), _one_sided_t(d, -margin, False)


def holm(pvalues) -> np.ndarray:
    """Holm's step-down adjusted p-values (reject ``i`` at level ``a`` iff ``adjusted[i] <= a``)."""
    p = np.asarray(pvalues, dtype=np.float64)
    n = p.size
    if n == 0:
        return p.copy()
    order = np.argsort(p, kind="stable")
    adj = np.empty(n)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (n - rank) * p[i]))
        adj[i] = running
    return adj
