"""Verdicts of claims decided exactly on the instances of :mod:`proofs_check.rational_mdp`.

An identity "lhs = rhs on every instance" is decided by the primitives' route on one exact
rational number, the sum over instances of the squared differences (zero iff every difference is
zero); a bound "value <= bound" on the largest ratio value/bound.  The worst instance is named in
the detail, computed from the same numbers.
"""

from __future__ import annotations

import sympy as sp

from .primitives import Domain, Verdict, prove_equal, prove_inequality
from .rational_mdp import Fr

__all__ = ["ONE_POINT", "rational", "identity_on_instances", "ratio_bound_on_instances"]

_C = sp.Symbol("c", positive=True)
#: The domain of a claim about numbers already computed on the instances (no free variable); its
#: (unused) positive substitution lets the positivity argument decide the sign of an exact number.
ONE_POINT = Domain("the computed instances (no free variable)", to_positive={_C: _C})


def rational(value) -> sp.Rational:
    """A Fraction (or int) as a sympy Rational."""
    f = Fr(value)
    return sp.Rational(int(f.numerator), int(f.denominator))


def _number(value):
    """A Fraction as an exact Rational; a sympy number unchanged."""
    return rational(value) if isinstance(value, (type(Fr(0)), int)) else sp.sympify(value)


def identity_on_instances(rows, what: str) -> Verdict:
    """Decide that ``lhs == rhs`` (vectors of Fractions) on every instance.

    Parameters
    ----------
    rows : iterable of (name, lhs, rhs)
        ``lhs`` and ``rhs`` are equal-length sequences of Fractions.
    what : str
        How the two sides were computed (goes into the method).

    Returns
    -------
    Verdict
        ``instances`` is the number of instances.
    """
    rows = list(rows)
    residuals = [(name, sum((Fr(a) - Fr(b)) ** 2 for a, b in zip(lhs, rhs))) for name, lhs, rhs in rows]
    total = sum(res for _, res in residuals)
    v = prove_equal(rational(total), 0, ONE_POINT)
    worst_name, worst = max(residuals, key=lambda t: t[1])
    detail = (f"largest squared difference {float(worst):.3g} on the instance {worst_name}" if worst
              else f"every difference is exactly 0 on the {len(rows)} instances")
    return Verdict(v.holds, f"exact rational arithmetic on {len(rows)} instances ({what}); sum of squared "
                            f"differences decided by {v.method}", detail, instances=len(rows))


def ratio_bound_on_instances(rows, what: str) -> Verdict:
    """Decide ``value <= bound`` on every instance, by the largest ratio value/bound against 1.

    Parameters
    ----------
    rows : iterable of (name, value, bound)
        Numbers (Fractions, or sympy numbers such as 50-digit Floats); ``bound > 0``.
    what : str

    Returns
    -------
    Verdict
    """
    rows = list(rows)
    ratios = [(name, _number(v) / _number(b)) for name, v, b in rows]
    # the largest ratio, located at 30 digits, then decided exactly by the primitives' route
    worst_name, worst = max(ratios, key=lambda t: sp.N(t[1], 30))
    v = prove_inequality(worst, 1, ONE_POINT)
    return Verdict(v.holds, f"{what} on {len(rows)} instances; largest ratio value/bound against 1 by "
                            f"{v.method}", f"largest ratio {sp.N(worst, 12)} on the instance {worst_name}",
                   instances=len(rows))
