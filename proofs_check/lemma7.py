r"""Lemma 7 (Appendix I): the series (57)-(60) and every line of their proof (S1, S2, S3).

The four series are summed by :func:`sympy.summation`; the series inside the proof lines by the
generating-function rule of :func:`proofs_check.primitives.power_series_sum` (an independent
engine, and much faster).

.. math::
    \sum_{k=0}^{K}(k+1)\gamma^k = \frac{1-\gamma^{K+1}}{(1-\gamma)^2} - \frac{(K+1)\gamma^{K+1}}{1-\gamma},
    \quad \sum_{k\ge0}(k+1)\gamma^k = \frac{1}{(1-\gamma)^2},

    \sum_{k\ge0}(k+1)^2\gamma^k = \frac{2}{(1-\gamma)^3} - \frac{1}{(1-\gamma)^2},
    \quad \sum_{k\ge0}(k+1)^2(k+2)\gamma^k = \frac{6}{(1-\gamma)^4} - \frac{4}{(1-\gamma)^3}.
"""

from __future__ import annotations

import functools

import sympy as sp

from .notation import GAMMA, K, a_, eq_str, gamma, k, le_str, sstr, t
from .primitives import (Domain, all_hold, power_series_sum, prove_equal, prove_inequality, prove_limit,
                         prove_series, sympy_sum)
from .registry import Registry, outcome

__all__ = ["registry", "EQ57_RHS", "EQ58_RHS", "EQ59_RHS", "EQ60_RHS"]

registry = Registry()
g = gamma
oo = sp.oo

#: Right-hand sides as printed.
EQ57_RHS = (1 - g ** (K + 1)) / (1 - g) ** 2 - (K + 1) * g ** (K + 1) / (1 - g)
EQ58_RHS = 1 / (1 - g) ** 2
EQ59_RHS = 2 / (1 - g) ** 3 - 1 / (1 - g) ** 2
EQ60_RHS = 6 / (1 - g) ** 4 - 4 / (1 - g) ** 3

#: 0 < gamma < 1 with the finite upper index K in 0..8 for numeric evaluation.
GAMMA_K = Domain("0 < gamma < 1, K = 0, 1, 2, ...", box=GAMMA.box, integers={K: (0, 8)},
                 to_positive=GAMMA.to_positive)
_SRC = "Lemma 7, Appendix I"


@functools.lru_cache(maxsize=None)
def _sum(summand, var, lo, hi):
    """Closed form of a sum: generating-function rule for series, sympy summation for finite sums."""
    if hi == oo:
        return power_series_sum(summand, var, lo)[0]
    return sympy_sum(summand, var, lo, hi, GAMMA_K)


def _series_check(summand, var, lo, hi, closed, domain=GAMMA):
    statement = eq_str(sp.Sum(summand, (var, lo, hi)), closed)
    return outcome(statement, prove_series(summand, var, closed, domain, lower=lo, upper=hi))


# ----------------------------------------------------------------------------------------
# the four series
# ----------------------------------------------------------------------------------------
@registry.check("lemma7.eq57", f"eq. (57), {_SRC}")
def eq57():
    return _series_check((k + 1) * g**k, k, 0, K, EQ57_RHS, GAMMA_K)


@registry.check("lemma7.eq58", f"eq. (58), {_SRC}")
def eq58():
    return _series_check((k + 1) * g**k, k, 0, oo, EQ58_RHS)


@registry.check("lemma7.eq58.from_eq57", f"eq. (58) from (57) as K -> oo, proof of {_SRC}")
def eq58_from_eq57():
    v = prove_limit(EQ57_RHS, K, oo, EQ58_RHS, GAMMA, substitution={g: 1 / (1 + a_)})
    return outcome(eq_str(sp.Limit(EQ57_RHS, K, oo), EQ58_RHS), v,
                   note="Decided with gamma = 1/(1+a), a > 0, so that gamma**K -> 0 is known to sympy.")


@registry.check("lemma7.eq59", f"eq. (59), equality, {_SRC}")
def eq59():
    return _series_check((k + 1) ** 2 * g**k, k, 0, oo, EQ59_RHS)


@registry.check("lemma7.eq59.bound", f"eq. (59), inequality, {_SRC}")
def eq59_bound():
    return outcome(le_str(EQ59_RHS, 2 / (1 - g) ** 3), prove_inequality(EQ59_RHS, 2 / (1 - g) ** 3, GAMMA))


@registry.check("lemma7.eq60", f"eq. (60), equality, {_SRC}")
def eq60():
    return _series_check((k + 1) ** 2 * (k + 2) * g**k, k, 0, oo, EQ60_RHS)


@registry.check("lemma7.eq60.bound", f"eq. (60), inequality, {_SRC}")
def eq60_bound():
    return outcome(le_str(EQ60_RHS, 6 / (1 - g) ** 4), prove_inequality(EQ60_RHS, 6 / (1 - g) ** 4, GAMMA))


# ----------------------------------------------------------------------------------------
# proof of (57): S1
# ----------------------------------------------------------------------------------------
_S1 = sp.Sum((k + 1) * g**k, (k, 0, K))


@registry.check("lemma7.proof.s1.shift", f"proof of (57), gamma*S1 = sum_(k=1)^(K+1) k gamma^k, {_SRC}")
def s1_shift():
    lhs = g * _sum((k + 1) * g**k, k, 0, K)
    rhs = _sum(k * g**k, k, 1, K + 1)
    return outcome(eq_str(g * _S1, sp.Sum(k * g**k, (k, 1, K + 1))), prove_equal(lhs, rhs, GAMMA_K))


@registry.check("lemma7.proof.s1.difference", f"proof of (57), (1-gamma)*S1 = 1 + sum gamma^k - (K+1)gamma^(K+1), {_SRC}")
def s1_difference():
    lhs = _sum((k + 1) * g**k, k, 0, K) - _sum(k * g**k, k, 1, K + 1)
    rhs = 1 + _sum(g**k, k, 1, K) - (K + 1) * g ** (K + 1)
    st = eq_str((1 - g) * _S1, 1 + sp.Sum(g**k, (k, 1, K)) - (K + 1) * g ** (K + 1))
    return outcome(st, prove_equal(lhs, rhs, GAMMA_K))


@registry.check("lemma7.proof.s1.geometric", f"proof of (57), geometric sum, {_SRC}")
def s1_geometric():
    lhs = 1 + _sum(g**k, k, 1, K) - (K + 1) * g ** (K + 1)
    rhs = (1 - g ** (K + 1)) / (1 - g) - (K + 1) * g ** (K + 1)
    st = eq_str(sp.Sum(g**k, (k, 0, K)) - (K + 1) * g ** (K + 1), rhs)
    return outcome(st, prove_equal(lhs, rhs, GAMMA_K))


@registry.check("lemma7.proof.s1.divide", f"proof of (57), dividing by 1 - gamma, {_SRC}")
def s1_divide():
    lhs = ((1 - g ** (K + 1)) / (1 - g) - (K + 1) * g ** (K + 1)) / (1 - g)
    return outcome(eq_str(lhs, EQ57_RHS), prove_equal(lhs, EQ57_RHS, GAMMA_K))


# ----------------------------------------------------------------------------------------
# proof of (59): S2
# ----------------------------------------------------------------------------------------
@registry.check("lemma7.proof.s2.shift", f"proof of (59), gamma*S2 = sum_(t>=1) t^2 gamma^t, {_SRC}")
def s2_shift():
    lhs = g * _sum((t + 1) ** 2 * g**t, t, 0, oo)
    rhs = _sum(t**2 * g**t, t, 1, oo)
    st = eq_str(g * sp.Sum((t + 1) ** 2 * g**t, (t, 0, oo)), sp.Sum(t**2 * g**t, (t, 1, oo)))
    return outcome(st, prove_equal(lhs, rhs, GAMMA))


@registry.check("lemma7.proof.s2.difference", f"proof of (59), (1-gamma)*S2 = sum (2t+1) gamma^t, {_SRC}")
def s2_difference():
    lhs = _sum((t + 1) ** 2 * g**t, t, 0, oo) - _sum(t**2 * g**t, t, 1, oo)
    mid = 1 + _sum(((t + 1) ** 2 - t**2) * g**t, t, 1, oo)
    rhs = _sum((2 * t + 1) * g**t, t, 0, oo)
    st = eq_str((1 - g) * sp.Sum((t + 1) ** 2 * g**t, (t, 0, oo)), sp.Sum((2 * t + 1) * g**t, (t, 0, oo)))
    v1 = prove_equal(lhs, mid, GAMMA)
    v2 = prove_equal(mid, rhs, GAMMA)
    return outcome(st, all_hold(v1, v2))


@registry.check("lemma7.proof.s2.split", f"proof of (59), 2*sum(t+1)gamma^t - sum gamma^t = 2/(1-gamma)^2 - 1/(1-gamma), {_SRC}")
def s2_split():
    lhs = _sum((2 * t + 1) * g**t, t, 0, oo)
    rhs = 2 * EQ58_RHS - 1 / (1 - g)
    return outcome(eq_str(sp.Sum((2 * t + 1) * g**t, (t, 0, oo)), rhs), prove_equal(lhs, rhs, GAMMA))


@registry.check("lemma7.proof.s2.bound", f"proof of (59), 2/(1-gamma)^2 - 1/(1-gamma) <= 2/(1-gamma)^2, {_SRC}")
def s2_bound():
    lhs = 2 / (1 - g) ** 2 - 1 / (1 - g)
    return outcome(le_str(lhs, 2 / (1 - g) ** 2), prove_inequality(lhs, 2 / (1 - g) ** 2, GAMMA))


@registry.check("lemma7.proof.s2.divide", f"proof of (59), dividing by 1 - gamma, {_SRC}")
def s2_divide():
    lhs = (2 / (1 - g) ** 2 - 1 / (1 - g)) / (1 - g)
    return outcome(eq_str(lhs, EQ59_RHS), prove_equal(lhs, EQ59_RHS, GAMMA))


# ----------------------------------------------------------------------------------------
# proof of (60): S3
# ----------------------------------------------------------------------------------------
_S3_TERM = g**k * (k + 1) ** 2 * (k + 2)


@registry.check("lemma7.proof.s3.shift", f"proof of (60), gamma*S3 = sum_(k>=1) gamma^k k^2 (k+1), {_SRC}")
def s3_shift():
    lhs = g * _sum(_S3_TERM, k, 0, oo)
    rhs = _sum(g**k * k**2 * (k + 1), k, 1, oo)
    st = eq_str(g * sp.Sum(_S3_TERM, (k, 0, oo)), sp.Sum(g**k * k**2 * (k + 1), (k, 1, oo)))
    return outcome(st, prove_equal(lhs, rhs, GAMMA))


@registry.check("lemma7.proof.s3.difference", f"proof of (60), (1-gamma)*S3 = 2 + sum_(k>=1) (...) gamma^k, {_SRC}")
def s3_difference():
    lhs = _sum(_S3_TERM, k, 0, oo) - _sum(g**k * k**2 * (k + 1), k, 1, oo)
    summand = ((k + 1) ** 2 * (k + 2) - k**2 * (k + 1)) * g**k
    rhs = 2 + _sum(summand, k, 1, oo)
    st = eq_str((1 - g) * sp.Sum(_S3_TERM, (k, 0, oo)), 2 + sp.Sum(summand, (k, 1, oo)))
    return outcome(st, prove_equal(lhs, rhs, GAMMA))


@registry.check("lemma7.proof.s3.factor", f"proof of (60), (k+1)^2(k+2) - k^2(k+1) = (k+1)(3k+2), {_SRC}")
def s3_factor():
    lhs = (k + 1) ** 2 * (k + 2) - k**2 * (k + 1)
    rhs = (k + 1) * (3 * k + 2)
    dom = Domain("k = 0, 1, 2, ...", integers={k: (0, 10)})
    return outcome(eq_str(lhs, rhs), prove_equal(lhs, rhs, dom))


@registry.check("lemma7.proof.s3.reindex", f"proof of (60), 2 + sum_(k>=1) = sum_(k>=0) (k+1)((3k+3)-1) gamma^k, {_SRC}")
def s3_reindex():
    lhs = 2 + _sum((k + 1) * (3 * k + 2) * g**k, k, 1, oo)
    rhs = _sum((k + 1) * ((3 * k + 3) - 1) * g**k, k, 0, oo)
    st = eq_str(2 + sp.Sum((k + 1) * (3 * k + 2) * g**k, (k, 1, oo)),
                sp.Sum((k + 1) * ((3 * k + 3) - 1) * g**k, (k, 0, oo)))
    return outcome(st, prove_equal(lhs, rhs, GAMMA))


@registry.check("lemma7.proof.s3.split", f"proof of (60), = 3 sum (k+1)^2 gamma^k - sum (k+1) gamma^k, {_SRC}")
def s3_split():
    lhs = _sum((k + 1) * ((3 * k + 3) - 1) * g**k, k, 0, oo)
    rhs = 3 * _sum((k + 1) ** 2 * g**k, k, 0, oo) - _sum((k + 1) * g**k, k, 0, oo)
    st = eq_str(sp.Sum((k + 1) * ((3 * k + 3) - 1) * g**k, (k, 0, oo)),
                3 * sp.Sum((k + 1) ** 2 * g**k, (k, 0, oo)) - sp.Sum((k + 1) * g**k, (k, 0, oo)))
    return outcome(st, prove_equal(lhs, rhs, GAMMA))


@registry.check("lemma7.proof.s3.value", f"proof of (60), by (59) and (58): 6/(1-gamma)^3 - 4/(1-gamma)^2, {_SRC}")
def s3_value():
    lhs = 3 * EQ59_RHS - EQ58_RHS
    rhs = 6 / (1 - g) ** 3 - 4 / (1 - g) ** 2
    st = f"Eq(3*({sstr(EQ59_RHS)}) - ({sstr(EQ58_RHS)}), {sstr(rhs)})"
    return outcome(st, prove_equal(lhs, rhs, GAMMA))


@registry.check("lemma7.proof.s3.divide", f"proof of (60), dividing by 1 - gamma, {_SRC}")
def s3_divide():
    lhs = (6 / (1 - g) ** 3 - 4 / (1 - g) ** 2) / (1 - g)
    return outcome(eq_str(lhs, EQ60_RHS), prove_equal(lhs, EQ60_RHS, GAMMA))
