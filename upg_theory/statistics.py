r"""Statistical comparison of Monte Carlo estimates with exact values.

:func:`compare_to_exact` tests, for one estimator on one MDP and policy, the joint hypothesis

.. math:: H_0:\; E[g] = m \ (\text{all } d \text{ coordinates}),\quad E\|g\|^2 = M_2,\quad
          E[\text{length}] = \ell

with the exact ``(m, M_2, l)`` of :mod:`upg_theory.exact_moments`, by ``d + 2`` two-sided z-tests
(the CLT for sample means, with estimated standard errors) combined by Bonferroni: each test is run
at level ``alpha_fw / (d + 2)``, so the probability that a correct sampler is rejected is at most
``alpha_fw`` whatever the dependence between the coordinates (the coordinates of a tabular softmax
gradient are linearly dependent, which rules out a plain Hotelling test but not Bonferroni).

Heavy tails. For geometric horizons ``||g||^2`` is strongly right-skewed (UGPOMDP's undiscounted
returns make ``||g||`` grow like a power of ``H``). For a sample mean with skewness ``kappa`` the
Edgeworth expansion of the studentised mean is

.. math:: P(T \le x) = \Phi(x) + \frac{\kappa}{6\sqrt n}(2x^2 + 1)\varphi(x) + O(n^{-1}),

whose ``n^{-1/2}`` term is even in ``x``: it moves mass from the upper to the lower tail and cancels
in a two-sided level only to first order. With the skewness of UGPOMDP the remaining terms are not
negligible at moderate ``n``. Measured on UGPOMDP (gamma = 0.8, S = 3, A = 2, 300-400 independent
replicates; sample skewness of ``||g_i||^2`` about 13 at n = 2e3, growing to ~160 at n = 5e5, i.e.
large and under-estimated by small samples), the two-sided 5% z-test of ``E||g||^2`` rejects a
correct sampler in 11% of runs at n = 2e3, 7% at n = 2e4 and 4.3% at n = 2e5, the excess coming from
the lower tail (when the rare long trajectories are missing the sample mean *and* its standard
error are too small). So the second-moment test is trustworthy only for large ``n``: the tests use
n = 5e5 for it; the mean and length tests are far less affected. The first-order one-sided
distortion ``kappa (2 z^2 + 1) phi(z) / (6 sqrt n)`` at the critical value is reported
(``edgeworth_one_sided``) as a warning sign: when it is not small against ``per_test_alpha / 2``,
increase ``n``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .distributions import chi2_sf, norm_isf, norm_pdf, norm_sf

__all__ = ["ZTest", "ExactComparison", "compare_to_exact", "GoodnessOfFit", "geometric_gof",
           "DEFAULT_ALPHA_FW", "MIN_EXPECTED_CONTRIBUTIONS"]


#: Default family-wise error rate of :func:`compare_to_exact`.
DEFAULT_ALPHA_FW = 1e-3

#: A mean coordinate is z-tested only if ``n`` times its exact expected number of minority-value
#: score draws (:func:`upg_theory.score_visits.expected_score_visits`: visits of far states, or
#: draws of a rare action) is at least this. Below it the coordinate's sample mean rests on N rare
#: terms whose standardised skewness falls only like 1/sqrt(N) (a Bernoulli(p) count has skewness
#: 1/sqrt(np)); at the Bonferroni tail (|z| ~ 4.7) a few hundred leave the statistic far from
#: normal (CliffWalking's cliff states, a garnet action of probability 7e-5 gave |z| of 14-86 for a
#: correct sampler), while 1000 keeps the first-order Edgeworth term below ~5% of the tail.
MIN_EXPECTED_CONTRIBUTIONS = 1000.0


@dataclass(frozen=True)
class ZTest:
    """One two-sided z-test of a sample mean against an exact value."""

    name: str
    estimate: float
    expected: float
    se: float
    z: float
    p_value: float


@dataclass(frozen=True, eq=False)
class ExactComparison:
    """Result of :func:`compare_to_exact`.

    Attributes
    ----------
    tests : tuple of ZTest
        ``mean[0] .. mean[d-1]``, ``second_moment``, ``length`` (those requested).
    alpha_fw : float
        Family-wise error rate.
    per_test_alpha : float
        ``alpha_fw / len(tests)`` (Bonferroni).
    critical_z : float
        Two-sided critical value of each test.
    rejected : tuple of str
        Names of the tests with ``p_value < per_test_alpha``.
    untestable : tuple of str
        Tests whose sample had zero spread away from the exact value (a rare event never drawn);
        they can neither reject nor confirm at this ``n`` (``z = p = nan``).
    n : int
        Monte Carlo sample size.
    second_moment_skewness : float
        Sample skewness of ``||g_i||^2`` (nan if unknown).
    edgeworth_one_sided : float
        First-order Edgeworth distortion of one tail of the second-moment test at the critical
        value (see the module notes); compare with ``per_test_alpha / 2``.
    """

    tests: tuple
    alpha_fw: float
    per_test_alpha: float
    critical_z: float
    rejected: tuple
    n: int
    second_moment_skewness: float
    edgeworth_one_sided: float
    untestable: tuple = ()

    @property
    def reject(self) -> bool:
        """Whether H0 is rejected at family-wise level ``alpha_fw``."""
        return bool(self.rejected)

    @property
    def verdict(self) -> str:
        return "reject" if self.reject else "consistent"

    @property
    def min_p_value(self) -> float:
        return min((t.p_value for t in self.tests if not math.isnan(t.p_value)), default=math.nan)

    @property
    def max_abs_z(self) -> float:
        return max((abs(t.z) for t in self.tests if not math.isnan(t.z)), default=math.nan)

    def test(self, name: str) -> ZTest:
        """The test called ``name`` (e.g. ``"second_moment"``, ``"mean[3]"``)."""
        for t in self.tests:
            if t.name == name:
                return t
        raise KeyError(name)

    def summary(self) -> str:
        """One line: verdict, the worst test and the family-wise level."""
        worst = max(self.tests, key=lambda t: abs(t.z))
        return (f"{self.verdict} at FWER {self.alpha_fw:g} (n = {self.n}, {len(self.tests)} tests, "
                f"|z| <= {self.critical_z:.3f}); worst {worst.name}: {worst.estimate:.6g} vs "
                f"{worst.expected:.6g}, z = {worst.z:.2f}")


def _ztest(name, est, exp, se, n, degenerate: str = "reject") -> ZTest:
    """z-test of a sample mean; ``degenerate`` says what a zero-spread sample that misses is.

    ``"reject"``: the quantity is deterministic under H0 (e.g. a fixed horizon's length), so a
    constant sample at another value refutes H0. ``"untestable"``: the quantity is random under
    H0 but every draw took the same value (a rare event never observed, e.g. a reward reached
    with probability 1e-6); the CLT says nothing then, and the test gets ``z = p = nan``.
    """
    est, exp, se = float(est), float(exp), float(se)
    diff = est - exp
    if not np.isfinite(se):
        raise ValueError(f"standard error of {name} is {se}; need n >= 2")
    if se == 0.0:
        # a deterministic quantity: its sample mean equals the common value up to the rounding of
        # n additions (relative n * 2^-53), so allow 64 n ulps of the larger magnitude
        tol = 64.0 * max(n, 1) * np.finfo(float).eps * max(abs(est), abs(exp), 1e-300)
        ok = abs(diff) <= tol
        if not ok and degenerate == "untestable":
            return ZTest(name, est, exp, se, math.nan, math.nan)
        return ZTest(name, est, exp, se, 0.0 if ok else math.copysign(math.inf, diff),
                     1.0 if ok else 0.0)
    z = diff / se
    return ZTest(name, est, exp, se, z, 2.0 * norm_sf(abs(z)))


def _as_mc(mc):
    if hasattr(mc, "mean_se"):
        return mc
    if hasattr(mc, "grads"):
        from .estimators import MonteCarlo

        return MonteCarlo.from_sample(mc)
    raise ValueError(f"expected a MonteCarlo result or a Sample, got {type(mc).__name__}")


def _rare_coordinates(contributions, n: int, d: int, min_contributions: float) -> set:
    """Coordinates whose exact expected number of contributing trajectories is below the floor."""
    if contributions is None:
        return set()
    v = np.asarray(contributions, dtype=np.float64)
    if v.shape != (d,):
        raise ValueError(f"contributions has shape {v.shape}, expected ({d},)")
    return set(np.flatnonzero(n * v < float(min_contributions)).tolist())


def compare_to_exact(mc, moments, alpha_fw: float = DEFAULT_ALPHA_FW, *, mean=None,
                     check=("mean", "second_moment", "length"), contributions=None,
                     min_contributions: float = MIN_EXPECTED_CONTRIBUTIONS) -> ExactComparison:
    """Test a Monte Carlo result against exact moments at family-wise error rate ``alpha_fw``.

    Parameters
    ----------
    mc : MonteCarlo or Sample
        From :mod:`upg_theory.estimators` (a ``Sample`` is summarised first).
    moments : Moments
        Exact ``mean``, ``second_moment``, ``expected_length``.
    alpha_fw : float
        Family-wise error rate in (0, 1); each of the ``k`` tests runs at ``alpha_fw / k``.
    mean : array_like, optional
        Hypothesised mean instead of ``moments.mean`` (e.g. the exact policy gradient, to test
        a biased estimator *as if* it were unbiased).
    check : iterable of {"mean", "second_moment", "length"}
    contributions : array_like, shape (d,), optional
        Exact expected number of minority-value score draws per trajectory for each coordinate
        (:func:`upg_theory.score_visits.expected_score_visits`). A coordinate with
        ``n * contributions[j] < min_contributions`` is untestable at this ``n`` (``z = p = nan``):
        the central limit theorem does not cover a mean of so few terms. The Bonferroni divisor
        still counts it, so the level stays conservative.
    min_contributions : float
        The floor, :data:`MIN_EXPECTED_CONTRIBUTIONS` by default.

    Returns
    -------
    ExactComparison
    """
    alpha_fw = float(alpha_fw)
    if not (0.0 < alpha_fw < 1.0):
        raise ValueError(f"alpha_fw is {alpha_fw!r}, expected 0 < alpha_fw < 1")
    check = tuple(check)
    bad = [c for c in check if c not in ("mean", "second_moment", "length")]
    if bad or not check:
        raise ValueError(f"check is {check!r}, expected a non-empty subset of "
                         "('mean', 'second_moment', 'length')")
    mc = _as_mc(mc)
    n = int(mc.n)
    tests = []
    if "mean" in check:
        m = np.asarray(moments.mean if mean is None else mean, dtype=np.float64)
        est = np.asarray(mc.mean, dtype=np.float64)
        if m.shape != est.shape:
            raise ValueError(f"exact mean has shape {m.shape}, Monte Carlo mean {est.shape}")
        se = np.asarray(mc.mean_se, dtype=np.float64)
        rare = _rare_coordinates(contributions, n, m.size, min_contributions)
        tests += [ZTest(f"mean[{j}]", float(est[j]), float(m[j]), float(se[j]), math.nan, math.nan)
                  if j in rare else _ztest(f"mean[{j}]", est[j], m[j], se[j], n, degenerate="untestable")
                  for j in range(m.size)]
    if "second_moment" in check:
        tests.append(_ztest("second_moment", mc.second_moment, moments.second_moment,
                            mc.second_moment_se, n, degenerate="untestable"))
    if "length" in check:
        tests.append(_ztest("length", mc.mean_length, moments.expected_length, mc.mean_length_se, n))
    k = len(tests)
    a = alpha_fw / k
    zc = norm_isf(a / 2.0)
    rejected = tuple(t.name for t in tests if t.p_value < a)
    untestable = tuple(t.name for t in tests if math.isnan(t.p_value))
    skew = float(getattr(mc, "second_moment_skewness", math.nan))
    edge = (abs(skew) * (2.0 * zc * zc + 1.0) * norm_pdf(zc) / (6.0 * math.sqrt(n))
            if np.isfinite(skew) else math.nan)
    return ExactComparison(tests=tuple(tests), alpha_fw=alpha_fw, per_test_alpha=a, critical_z=zc,
                           rejected=rejected, n=n, second_moment_skewness=skew,
                           edgeworth_one_sided=edge, untestable=untestable)


# ----------------------------------------------------------------------------- horizon law
@dataclass(frozen=True, eq=False)
class GoodnessOfFit:
    """Pearson chi-square goodness-of-fit result."""

    statistic: float
    dof: int
    p_value: float
    observed: np.ndarray
    expected: np.ndarray


def geometric_gof(horizons, p: float, min_expected: float = 5.0) -> GoodnessOfFit:
    r"""Chi-square test of :math:`P(H - 1 = k) = (1 - p)\,p^k`, k = 0, 1, ... (the printed law).

    Cells ``k = 0 .. K-1`` and a pooled tail ``k >= K``, with ``K`` the largest value for which
    every cell (tail included) has expected count at least ``min_expected``.

    Parameters
    ----------
    horizons : array_like of int
        Sampled horizons ``H >= 1``.
    p : float
        Continuation probability, ``0 <= p < 1``.
    """
    H = np.asarray(horizons).ravel()
    p = float(p)
    if not (0.0 <= p < 1.0):
        raise ValueError(f"p is {p!r}, expected 0 <= p < 1")
    if H.size == 0 or np.any(H < 1):
        raise ValueError("horizons must be a non-empty array of integers >= 1")
    n = H.size
    k = H - 1
    # P(k) = (1-p) p^k, tail P(k >= K) = p^K
    K = 1
    while n * (1 - p) * p**K >= min_expected and n * p ** (K + 1) >= min_expected:
        K += 1
    probs = np.append((1.0 - p) * p ** np.arange(K), p**K)
    obs = np.append(np.bincount(np.minimum(k, K), minlength=K + 1)[:K], np.sum(k >= K))
    exp = n * probs
    keep = exp > 0
    if np.any(obs[~keep] > 0):
        return GoodnessOfFit(math.inf, int(keep.sum()) - 1, 0.0, obs, exp)
    obs, exp = obs[keep], exp[keep]
    dof = obs.size - 1
    if dof < 1:
        return GoodnessOfFit(0.0, 0, 1.0, obs, exp)
    stat = float(np.sum((obs - exp) ** 2 / exp))
    return GoodnessOfFit(stat, dof, chi2_sf(stat, dof), obs, exp)
