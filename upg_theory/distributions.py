r"""Tail and quantile functions of the normal, chi-square and Student-t distributions.

These are the :mod:`scipy.special` functions that :mod:`scipy.stats`' distributions evaluate for
an argument inside the support: ``norm.sf(x) = ndtr(-x)``,
``norm.isf(q) = -ndtri(q)``, ``norm.pdf(x) = exp(-x^2/2)/sqrt(2 pi)``,
``chi2.sf(x, k) = chdtrc(k, x)``, ``t.ppf(q, k) = stdtrit(k, q)``, ``t.sf(x, k) = stdtr(k, -x)``
and ``t.cdf(x, k) = stdtr(k, x)``. The values are bitwise those of the installed
:mod:`scipy.stats` (``tests/test_distributions.py`` compares them), without importing it: its
import costs about 0.6 CPU s, more than the z, chi-square and t computations of a whole
``upg-theory verify``. (The experiments' Wilcoxon and Kendall tests still use :mod:`scipy.stats`.)

Each function takes and returns Python floats. A ``nan`` statistic gives ``nan``, as in
:mod:`scipy.stats` (callers report it as untestable); degrees of freedom that are not positive
and probabilities outside [0, 1] are refused with a ``ValueError`` (:mod:`scipy.stats` would
return ``nan`` for them too, hiding a caller's bug).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

__all__ = ["norm_sf", "norm_isf", "norm_pdf", "chi2_sf", "t_ppf", "t_sf", "t_cdf"]

_NORM_PDF_C = np.sqrt(2 * np.pi)   # as scipy.stats' normal density divides by it


def _probability(q, name: str) -> float:
    q = float(q)
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1]; got {q!r}")
    return q


def _dof(df) -> float:
    df = float(df)
    if not df > 0.0:
        raise ValueError(f"degrees of freedom must be > 0; got {df!r}")
    return df


def norm_sf(x) -> float:
    """Standard normal survival function :math:`P(Z > x)` (``scipy.stats.norm.sf``)."""
    return float(special.ndtr(-float(x)))


def _quantile(value, q: float, at_zero: float) -> float:
    """As :mod:`scipy.stats` returns a quantile: the support's ends at ``q`` = 0 and 1, and the
    location shift ``+ 0.0`` inside (so that ``-0.0`` comes back as ``0.0``)."""
    if q == 0.0:
        return at_zero
    if q == 1.0:
        return -at_zero
    return float(value) * 1.0 + 0.0


def norm_isf(q) -> float:
    """Standard normal inverse survival function: the ``z`` with :math:`P(Z > z) = q`."""
    q = _probability(q, "q")
    return _quantile(-special.ndtri(q), q, math.inf)


def norm_pdf(x) -> float:
    """Standard normal density (``scipy.stats.norm.pdf``)."""
    x = np.float64(x)
    return float(np.exp(-x**2 / 2.0) / _NORM_PDF_C)


def chi2_sf(x, df) -> float:
    r"""Chi-square survival function :math:`P(\chi^2_{df} > x)`; 1 for ``x <= 0``."""
    x, df = float(x), _dof(df)
    return 1.0 if x <= 0.0 else float(special.chdtrc(df, x))   # nan <= 0 is False: nan stays nan


def t_ppf(q, df) -> float:
    r"""Student-t quantile: the ``t`` with :math:`P(T_{df} \le t) = q` (``scipy.stats.t.ppf``)."""
    q, df = _probability(q, "q"), _dof(df)
    return _quantile(special.stdtrit(df, q), q, -math.inf)


def t_sf(x, df) -> float:
    r"""Student-t survival function :math:`P(T_{df} > x)`."""
    return float(special.stdtr(_dof(df), -float(x)))


def t_cdf(x, df) -> float:
    r"""Student-t distribution function :math:`P(T_{df} \le x)`."""
    return float(special.stdtr(_dof(df), float(x)))
