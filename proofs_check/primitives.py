r"""Checking primitives: decide an identity, an inequality, a series or a limit.

Every primitive returns a :class:`Verdict` -- ``holds`` is ``True`` (proved, or confirmed
numerically where no symbolic argument was found), ``False`` (a counterexample or a symbolic
disproof) or ``None`` (undecided) -- with a ``method`` string saying what decided it.

Decision order
--------------
* Identities: a 50-digit mpmath evaluation at the first three grid points looks for a
  counterexample (the cheap search, first in the audit and in its mutation runs alike); then a
  canonical form of ``lhs - rhs`` is ``0``: the numerator of ``together(.)`` expanded in a
  polynomial ring (``numerator(together(.))``); else the rest of the grid is searched; else ``cancel(together(.))``,
  ``cancel(expand_power_exp(expand(.)))`` for symbolic exponents, caller-supplied substitutions,
  ``simplify``; else agreement on the numeric grid is reported as such.
* Inequalities ``lesser <= greater``: after a substitution mapping positive variables onto the
  domain (e.g. :math:`\gamma = 1/(1+a)`, :math:`a>0`), the numerator and denominator of
  ``greater - lesser`` are polynomials with coefficients of one sign (a sum of positive terms);
  else a dense 50-digit mpmath grid, clustered towards the endpoints (:math:`\alpha\to0`,
  :math:`\gamma\to1`).
* Series: :func:`sympy.summation`, or the generating-function rule
  :math:`\sum_{k\ge0}k^j b^k = (b\,\tfrac{d}{db})^j\,\tfrac{1}{1-b}` for :math:`0<b<1`
  (:func:`power_series_sum`), followed by the identity check.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import mpmath as mp
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.rings import PolyRing, sring

from .memo import memoised
from .sites import mutable

__all__ = [
    "MP_DIGITS",
    "Verdict",
    "Domain",
    "all_hold",
    "canonical_zero",
    "prove_equal",
    "prove_inequality",
    "prove_series",
    "prove_limit",
    "prove_order",
    "prove_implication",
    "power_series_sum",
    "mp_callable",
    "strip_convergence_conditions",
    "sympy_sum",
]

#: Working precision (decimal digits) of every numeric evaluation.
MP_DIGITS = 50
# Relative size below which a 50-digit difference counts as zero: 20 digits of margin over the
# working precision absorb the rounding of expressions with a few hundred operations and
# condition numbers up to 1e15 (the grids reach 1 - gamma = 1e-6, where terms ~ (1-x)^-3 appear).
_ZERO_REL = mp.mpf("1e-30")


@dataclass(frozen=True)
class Verdict:
    """Outcome of one primitive.

    Attributes
    ----------
    holds : bool or None
        ``True`` proved / confirmed, ``False`` refuted, ``None`` undecided.
    method : str
        What decided it.
    detail : str
        Counterexample or other particulars.
    """

    holds: bool | None
    method: str
    detail: str = ""
    #: Number of instances (grid points) the verdict rests on when it is numeric; 0 for a proof.
    instances: int = 0


@dataclass(frozen=True)
class Domain:
    r"""Where a claim is asserted, with what is needed to decide it there.

    Attributes
    ----------
    description : str
        Human-readable, e.g. ``"0 < gamma < 1"``.
    box : dict
        ``symbol -> (lo, hi)``: open interval of each continuous variable.
    integers : dict
        ``symbol -> (lo, hi)``: inclusive range of each integer variable used numerically.
    to_positive : dict
        ``symbol -> expression`` in new positive symbols that maps :math:`(0,\infty)^n` onto
        the box (used by the positivity argument), e.g. ``{gamma: 1/(1 + a)}``.
    dependent : dict
        ``symbol -> expression`` substituted first, e.g. ``{gamma: x*p}`` when the claim is
        stated in :math:`\gamma` but decided in :math:`x = \gamma^\alpha`, :math:`p =
        \gamma^{1-\alpha}`.
    positive_parameters : tuple
        Further symbols that are positive but otherwise free (e.g. :math:`r_{\max}`, :math:`G^2`);
        they are allowed in the polynomials of the positivity argument and sampled in ``(0, 3)``.
    closed : tuple
        Variables of ``box`` whose interval is closed: the grid also takes both endpoints (e.g.
        :math:`u_t = \pm1` in :math:`r_t = r_{\max} u_t`, the premise :math:`|r_t| \le r_{\max}` attained).
    """

    description: str
    box: dict = field(default_factory=dict)
    integers: dict = field(default_factory=dict)
    to_positive: dict = field(default_factory=dict)
    dependent: dict = field(default_factory=dict)
    positive_parameters: tuple = ()
    closed: tuple = ()

    def memo_key(self) -> tuple:
        """Hashable identity of the domain (dict fields in their order: the grid follows it)."""
        return (self.description, tuple(self.box.items()), tuple(self.integers.items()),
                tuple(self.to_positive.items()), tuple(self.dependent.items()), tuple(self.positive_parameters),
                tuple(self.closed))

    def prepare(self, expr):
        """Sympify ``expr`` and apply :attr:`dependent`."""
        e = sp.sympify(expr)
        return e.subs(self.dependent) if self.dependent else e

    def _all_box(self):
        box = dict(self.box)
        for s in self.positive_parameters:
            box.setdefault(s, (sp.Rational(1, 4), sp.Integer(3)))
        return box

    def sample_point(self) -> dict:
        """An interior point with exact rational coordinates (irrational-looking, not special)."""
        pt = {}
        fracs = [sp.Rational(3, 7), sp.Rational(5, 8), sp.Rational(2, 9), sp.Rational(7, 11),
                 sp.Rational(4, 13), sp.Rational(9, 17)]
        for i, (s, (lo, hi)) in enumerate(self._all_box().items()):
            pt[s] = lo + (hi - lo) * fracs[i % len(fracs)]
        for s, (lo, hi) in self.integers.items():
            pt[s] = sp.Integer(min(hi, lo + 2))
        return pt

    def grid(self, n: int, max_points: int = 4096):
        """Grid points (dicts of mpmath numbers), generated lazily.

        Each continuous variable gets the ``n`` midpoints of a uniform partition and the points at
        relative distance 1e-3 and 1e-6 from both ends (to probe ``alpha -> 0``, ``gamma -> 1``),
        and both ends themselves when the variable is in :attr:`closed`;
        positive parameters get three values; integer variables every value of their range.  If the
        full product exceeds ``max_points``, a deterministic Kronecker (golden-ratio) selection of
        ``max_points`` points of the product is used instead.
        """
        axes = []
        syms = []
        with mp.workdps(MP_DIGITS):
            box = self._all_box()
            for s, (lo, hi) in box.items():
                lo_m, hi_m = _to_mpf(lo), _to_mpf(hi)
                if s in self.positive_parameters and s not in self.box:
                    us = [mp.mpf(1) / 4, mp.mpf(1) / 2, mp.mpf(5) / 6]
                else:
                    us = [mp.mpf(2 * i + 1) / (2 * n) for i in range(n)]
                    us += [mp.mpf("1e-3"), mp.mpf("1e-6"), 1 - mp.mpf("1e-3"), 1 - mp.mpf("1e-6")]
                    if s in self.closed:
                        us += [mp.mpf(0), mp.mpf(1)]
                axes.append([lo_m + (hi_m - lo_m) * u for u in us])
                syms.append(s)
            for s, (lo, hi) in self.integers.items():
                axes.append([mp.mpf(v) for v in range(int(lo), int(hi) + 1)])
                syms.append(s)
        size = 1
        for ax in axes:
            size *= len(ax)
        if size <= max_points:
            for combo in itertools.product(*axes):
                yield dict(zip(syms, combo))
            return
        # Kronecker sequence: coordinate j of point i is axis_j[floor(frac(i * theta_j) * len)]
        thetas = [mp.frac(mp.sqrt(int(sp.prime(j + 1)))) for j in range(len(axes))]
        for i in range(1, max_points + 1):
            yield {s: ax[int(mp.floor(mp.frac(i * th) * len(ax)))] for s, ax, th in zip(syms, axes, thetas)}


def _to_mpf(value):
    """An exact-as-possible mpmath number from a sympy/Python number."""
    v = sp.nsimplify(value) if isinstance(value, float) else sp.sympify(value)
    if v.is_Rational:
        return mp.mpf(int(v.p)) / int(v.q)
    return mp.mpf(str(sp.N(v, MP_DIGITS + 10)))


def all_hold(*verdicts: Verdict, method: str | None = None) -> Verdict:
    """Conjunction: ``False`` if any is ``False``, ``None`` if any is undecided, else ``True``."""
    holds = True
    for v in verdicts:
        if v.holds is False:
            holds = False
            break
        if v.holds is None:
            holds = None
    meth = method or "; ".join(v.method for v in verdicts)
    detail = "; ".join(v.detail for v in verdicts if v.detail and (holds is not True or v.holds is not True)) \
        if holds is not True else "; ".join(v.detail for v in verdicts if v.detail)
    return Verdict(holds, meth, detail, max((v.instances for v in verdicts), default=0))


# ----------------------------------------------------------------------------------------
# numeric evaluation
# ----------------------------------------------------------------------------------------
def mp_callable(expr, symbols):
    """``sympy.lambdify`` to mpmath: a function of the values of ``symbols`` (in that order)."""
    return sp.lambdify(list(symbols), sp.sympify(expr), modules="mpmath")


def _fmt_point(pt: dict) -> str:
    """``"at x = .., y = ..: "`` (empty for a claim without free variables)."""
    if not pt:
        return ""
    return "at " + ", ".join(f"{s} = {mp.nstr(v, 8)}" for s, v in pt.items()) + ": "


def _evaluate(exprs, domain: Domain, n: int):
    """Yield ``(point, values)`` for the grid points where every expression evaluates finitely."""
    exprs = [domain.prepare(e) for e in exprs]
    free = set().union(*(e.free_symbols for e in exprs))
    known = set(domain._all_box()) | set(domain.integers)
    missing = free - known
    if missing:
        raise ValueError(f"domain {domain.description!r} gives no values for {sorted(map(str, missing))}")
    syms = [s for s in (*domain._all_box(), *domain.integers) if s in free]
    fns = [mp_callable(e, syms) for e in exprs]
    with mp.workdps(MP_DIGITS):
        for pt in domain.grid(n):
            args = [pt[s] for s in syms]
            try:
                raw = [fn(*args) for fn in fns]
            except (ZeroDivisionError, ValueError, OverflowError, TypeError):
                continue
            if any(isinstance(v, mp.mpc) and abs(mp.im(v)) > _ZERO_REL * (1 + abs(v)) for v in raw):
                continue
            vals = [mp.re(v) if isinstance(v, mp.mpc) else mp.mpf(v) for v in raw]
            if all(mp.isfinite(v) for v in vals):
                yield {s: pt[s] for s in syms}, vals


# ----------------------------------------------------------------------------------------
# identities
# ----------------------------------------------------------------------------------------
class _NotRational(Exception):
    """An expression the direct conversion to a fraction of polynomials does not handle."""


def _generator(e):
    """``(generator, power)`` of an atom: ``b**(c*t)`` with rational ``c = n/q`` is ``(b**(t/q))**n``."""
    if e.is_Pow and not e.exp.is_Integer:
        c, tail = e.exp.as_coeff_Mul()
        if c.is_Rational and c != 1:
            return e.base ** (tail / c.q), int(c.p)
    return e, 1


def _collect_generators(e, gens: dict) -> None:
    if e.is_Rational:
        return
    if e.is_Float:
        raise _NotRational("floating-point coefficient")
    if e.is_Add or e.is_Mul:
        for a in e.args:
            _collect_generators(a, gens)
    elif e.is_Pow and e.exp.is_Integer:
        _collect_generators(e.base, gens)
    else:
        gens.setdefault(_generator(e)[0], None)


def _to_fraction(e, ring, index):
    """``(numerator, denominator)`` of ``e`` as elements of ``ring`` (sums over common denominators)."""
    if e.is_Rational:
        return ring(QQ(int(e.p), int(e.q))), ring.one
    if e.is_Add:
        num, den = _to_fraction(e.args[0], ring, index)
        for a in e.args[1:]:
            n2, d2 = _to_fraction(a, ring, index)
            num, den = (num + n2, den) if d2 == den else (num * d2 + n2 * den, den * d2)
        return num, den
    if e.is_Mul:
        num, den = ring.one, ring.one
        for a in e.args:
            n2, d2 = _to_fraction(a, ring, index)
            num, den = num * n2, den * d2
        return num, den
    if e.is_Pow and e.exp.is_Integer:
        num, den = _to_fraction(e.base, ring, index)
        power = int(e.exp)
        return (num**power, den**power) if power > 0 else (den**-power, num**-power)
    gen, power = _generator(e)
    return ring.gens[index[gen]] ** power, ring.one


def _ring_numerator_is_zero(expr) -> bool:
    """Whether ``expr``, written as one fraction directly in a polynomial ring over QQ, has numerator 0."""
    gens: dict = {}
    try:
        _collect_generators(expr, gens)
    except _NotRational:
        return False
    if not gens:
        return expr == 0
    ring = PolyRing(list(gens), QQ)
    num, _ = _to_fraction(expr, ring, {g: i for i, g in enumerate(gens)})
    return not num


def _together_numerator(expr):
    """The numerator of ``expr`` over a common denominator if it is a non-zero polynomial, else 0.

    The fraction is first built directly in a sparse polynomial ring over QQ (sums over the product
    of their denominators; atoms such as ``gamma**alpha`` are generators); if its numerator is not
    0 there (e.g. a relation between two generators), the numerator of :func:`sympy.together` is
    expanded in a polynomial ring over its own generators.  Both are exact and several times cheaper
    than :func:`sympy.cancel`: deciding that a rational function is 0 needs no gcd of numerator and
    denominator.

    Raises
    ------
    ValueError
        If the denominator vanishes identically (``expr`` is not a rational function).
    """
    if _ring_numerator_is_zero(expr):
        return sp.Integer(0)
    num, den = sp.fraction(sp.together(expr))
    if den == 0:
        raise ValueError("together(.) has denominator 0")
    if num.is_number:
        return num
    _, poly = sring(num)
    return sp.Integer(0) if not poly else num


_STRATEGIES = (
    ("numerator(together(.))", _together_numerator),
    ("cancel(together(.))", lambda e: sp.cancel(sp.together(e))),
    ("cancel(expand_power_exp(expand(.)))",
     lambda e: sp.cancel(sp.expand_power_exp(sp.expand(sp.expand_power_base(e, force=True))))),
)


def canonical_zero(expr, extra=()) -> str | None:
    """Return the name of the first canonical form that reduces ``expr`` to 0, else ``None``.

    Parameters
    ----------
    expr : sympy expression
    extra : sequence of (label, callable)
        Further transformations (e.g. a substitution making the expression rational).
    """
    for label, fn in tuple(_STRATEGIES) + tuple(extra):
        try:
            if fn(expr) == 0:
                return label
        except (sp.PolynomialError, sp.GeneratorsNeeded, TypeError, ValueError, NotImplementedError):
            continue
    return None


def _equal_counterexample(lhs, rhs, domain, n, limit=None):
    """``(Verdict(False, ...) or None, points evaluated)``: the first grid point where lhs != rhs."""
    count = 0
    for pt, (lv, rv) in _evaluate([lhs, rhs], domain, n):
        count += 1
        scale = max(abs(lv), abs(rv), mp.mpf("1e-40"))
        if abs(lv - rv) / scale > _ZERO_REL:
            return Verdict(False, f"mpmath counterexample ({MP_DIGITS} digits)",
                           f"{_fmt_point(pt)}lhs = {mp.nstr(lv, 12)}, rhs = {mp.nstr(rv, 12)}"), count
        if limit is not None and count >= limit:
            break
    return None, count


@mutable("rhs", "lhs")
@memoised
def prove_equal(lhs, rhs, domain: Domain, *, extra=(), n: int = 6, use_simplify: bool = True) -> Verdict:
    """Decide ``lhs == rhs`` on ``domain``.

    Order (the same in the audit and in its mutation runs): a 50-digit numeric search for a
    counterexample at the first three grid points; the numerator of ``together(lhs - rhs)`` is 0;
    the rest of the numeric search for a counterexample (a relative difference above 1e-30 refutes); the heavier canonical forms
    (``cancel``) and ``extra``;
    :func:`sympy.simplify`; finally agreement on the grid is reported as numeric confirmation.

    Parameters
    ----------
    lhs, rhs : sympy expressions (or sympifiable)
    domain : Domain
    extra : sequence of (label, callable)
        Additional canonical-form transformations, tried after the built-in ones.
    n : int
        Grid points per continuous variable for the numeric search.
    use_simplify : bool
        Whether to try :func:`sympy.simplify` before falling back to numeric agreement.

    Returns
    -------
    Verdict
    """
    lhs, rhs = domain.prepare(lhs), domain.prepare(rhs)
    diff = lhs - rhs
    # the cheap counterexample search comes first, in the audit and in its mutation runs alike:
    # a false identity is refuted at the first grid points long before a canonical form finishes
    # on a large non-zero rational function (the full search below finds the same first point)
    refuted = _equal_counterexample(lhs, rhs, domain, n, limit=3)[0]
    if refuted is not None:
        return refuted
    label = canonical_zero(diff, _STRATEGIES[:1])
    if label:
        return Verdict(True, f"{label} of lhs - rhs == 0")
    refuted, count = _equal_counterexample(lhs, rhs, domain, n)
    if refuted is not None:
        return refuted
    label = canonical_zero(diff, tuple(_STRATEGIES[1:]) + tuple(extra))
    if label:
        return Verdict(True, f"{label} of lhs - rhs == 0")
    if use_simplify:
        try:
            if sp.simplify(diff) == 0:
                return Verdict(True, "simplify(lhs - rhs) == 0")
        except (NotImplementedError, TypeError, ValueError):
            pass
    if count == 0:
        return Verdict(None, "no canonical form reached 0 and no grid point could be evaluated")
    return Verdict(True, f"mpmath agreement at {count} points ({MP_DIGITS} digits, relative difference "
                         f"< 1e-30); symbolic canonical forms inconclusive", instances=count)


# ----------------------------------------------------------------------------------------
# inequalities
# ----------------------------------------------------------------------------------------
def _coefficient_sign(poly_expr, gens):
    """+1 / -1 if all coefficients of the expanded polynomial share that sign, 0 if it is 0, else None.

    A product is decided factor by factor when every factor is one-signed (a product of
    polynomials whose coefficients share a sign has coefficients of one sign: no term can cancel),
    which avoids expanding it; otherwise the product is expanded.
    """
    factors = sp.Mul.make_args(poly_expr)
    if len(factors) > 1 or poly_expr.is_Pow:
        sign = 1
        for f in factors:
            base, e = f.as_base_exp()
            s = _expanded_sign(base, gens) if e.is_Integer and e > 0 else None
            if s is None:
                break
            sign *= s**int(e)
        else:
            return sign
    return _expanded_sign(poly_expr, gens)


def _ring_polynomial(poly_expr, gens):
    """``poly_expr`` as an element of the polynomial ring over QQ in ``gens``, else ``None``.

    Built directly from the expression tree (:func:`_to_fraction`), without :func:`sympy.expand`;
    ``None`` when the expression has another generator (e.g. ``sqrt(x)``), a float coefficient, or
    a denominator (a negative power of a generator).
    """
    found: dict = {}
    try:
        _collect_generators(poly_expr, found)
    except _NotRational:
        return None
    if not set(found) <= set(gens):
        return None
    ring = PolyRing(list(gens), QQ)
    num, den = _to_fraction(poly_expr, ring, {g: i for i, g in enumerate(gens)})
    # rational constants land in the numerator's coefficients: any other denominator is not 1
    return num if den == ring.one else None


def _expanded_sign(poly_expr, gens):
    """:func:`_coefficient_sign` of the expanded polynomial.

    The coefficients are read from :func:`_ring_polynomial` when it applies (the same polynomial
    as ``Poly(expand(.))``, several times cheaper), else from :class:`sympy.Poly` of the expansion.
    """
    poly = _ring_polynomial(poly_expr, gens)
    if poly is not None:
        coeffs = list(poly.values())
        if not coeffs:
            return 0
        if all(c > 0 for c in coeffs):
            return 1
        if all(c < 0 for c in coeffs):
            return -1
        return None
    e = sp.expand(poly_expr)
    if e == 0:
        return 0
    poly = sp.Poly(e, *gens)
    coeffs = poly.coeffs()
    if any(not c.is_number for c in coeffs):
        return None
    if all(c > 0 for c in coeffs):
        return 1
    if all(c < 0 for c in coeffs):
        return -1
    return None


def _fraction_sign(num, den, allowed):
    """``(sign, constant)`` of ``num/den`` by the coefficient argument, or ``(None, False)``.

    ``sign`` is +1 / -1 / 0 when the polynomials ``num`` and ``den`` in the positive symbols
    ``allowed`` have coefficients of one sign each; ``constant`` tells a ratio free of symbols.
    """
    free = num.free_symbols | den.free_symbols
    if not free <= allowed or not all(s.is_positive for s in free):
        return None, False
    gens = sorted(free, key=str)
    if not gens:
        value = sp.nsimplify(num / den)
        return (1 if value > 0 else (-1 if value < 0 else 0)), True
    try:
        sn = _coefficient_sign(num, gens)
        sd = _coefficient_sign(den, gens)
    except (sp.PolynomialError, sp.GeneratorsNeeded):
        return None, False
    if sn is None or sd is None or sd == 0:
        return None, False
    return sn * sd, False


def _positivity(diff, domain: Domain):
    """Sign of ``diff`` on the domain by the positive-coefficient argument: +1, -1, 0 or None.

    The argument is tried on ``together(.)`` first (any numerator/denominator pair with
    one-signed coefficients decides; usually this one does, and cheaply), then on its
    cancelled form (common factors of mixed sign removed).
    """
    if not domain.to_positive:
        return None, ""
    e = diff.subs(domain.to_positive)
    new_syms = set().union(*(sp.sympify(v).free_symbols for v in domain.to_positive.values()))
    allowed = new_syms | set(domain.positive_parameters)
    combined = sp.together(e)
    sign, constant = _fraction_sign(*combined.as_numer_denom(), allowed)
    if sign is None:
        sign, constant = _fraction_sign(*sp.fraction(sp.cancel(combined)), allowed)
    if sign is None:
        return None, ""
    if constant:
        return sign, ""
    subs = ", ".join(f"{k} = {v}" for k, v in domain.to_positive.items())
    return sign, subs


@mutable("greater", "lesser")
@memoised
def prove_inequality(lesser, greater, domain: Domain, *, strict: bool = False, n: int = 40) -> Verdict:
    """Decide ``lesser <= greater`` (``<`` if ``strict``) everywhere on ``domain``.

    Parameters
    ----------
    lesser, greater : sympy expressions
    domain : Domain
    strict : bool
    n : int
        Grid points per continuous variable of the numeric fallback.

    Returns
    -------
    Verdict
    """
    lesser, greater = domain.prepare(lesser), domain.prepare(greater)
    diff = greater - lesser
    sign, subs = _positivity(diff, domain)
    if sign == 1:
        return Verdict(True, f"positivity: with {subs} (all variables > 0), numerator and denominator of "
                             f"greater - lesser are polynomials with positive coefficients")
    if sign == 0:
        if strict:
            return Verdict(False, "greater - lesser is identically 0", "equality, not strict inequality")
        return Verdict(True, "greater - lesser is identically 0 (equality)")
    if sign == -1:
        return Verdict(False, f"positivity: with {subs}, greater - lesser is a ratio of polynomials with "
                              f"coefficients of opposite signs (negative everywhere)")
    count = 0
    for pt, (lv, gv) in _evaluate([lesser, greater], domain, n):
        count += 1
        d = gv - lv
        scale = max(abs(lv), abs(gv), mp.mpf("1e-40"))
        if d < -_ZERO_REL * scale or (strict and d <= _ZERO_REL * scale):
            return Verdict(False, f"mpmath counterexample ({MP_DIGITS} digits, dense grid)",
                           f"{_fmt_point(pt)}lesser = {mp.nstr(lv, 12)}, greater = {mp.nstr(gv, 12)}")
    if count == 0:
        return Verdict(None, "no grid point could be evaluated")
    return Verdict(True, f"mpmath dense grid ({MP_DIGITS} digits, {count} points, clustered at the endpoints)",
                   instances=count)


@mutable("conclusion", "premise")
@memoised
def prove_implication(premise, conclusion, domain: Domain, *, n: int = 12) -> Verdict:
    """Search the grid for a point where the relational ``premise`` holds and ``conclusion`` fails.

    A counterexample refutes the implication; none found is reported as numeric confirmation.
    """
    premise, conclusion = domain.prepare(premise), domain.prepare(conclusion)
    parts = [premise.lhs, premise.rhs, conclusion.lhs, conclusion.rhs]
    count = 0
    for pt, (a, b, c, d) in _evaluate(parts, domain, n):
        count += 1
        if premise.func(a, b) == sp.true and conclusion.func(c, d) == sp.false:
            return Verdict(False, f"mpmath counterexample ({MP_DIGITS} digits)",
                           f"{_fmt_point(pt)}premise {premise} holds, conclusion {conclusion} fails")
    if count == 0:
        return Verdict(None, "no grid point could be evaluated")
    return Verdict(True, f"no counterexample on a grid of {count} points ({MP_DIGITS} digits)", instances=count)


# ----------------------------------------------------------------------------------------
# series, limits, orders
# ----------------------------------------------------------------------------------------
def strip_convergence_conditions(expr, domain: Domain):
    """Replace every ``Piecewise`` by the branch whose condition holds at the domain's sample point.

    Also replaces ``b**oo`` by 0 when ``0 < b < 1`` at the sample point.

    :func:`sympy.summation` returns ``Piecewise((closed form, |b| < 1), (Sum(...), True))`` or
    ``Piecewise((..., Eq(gamma, 1)), (closed form, True))``; on the domain one branch applies.
    """
    pt = domain.sample_point()

    def pick(pw):
        for value, cond in pw.args:
            c = cond.subs(domain.dependent).subs(pt) if cond not in (sp.true, sp.false) else cond
            if c == sp.true or c is True:
                return value
        raise ValueError(f"no Piecewise branch applies at {pt}")

    def vanishing_power(e):
        if not (e.is_Pow and e.exp == sp.oo):
            return False
        b = e.base.subs(domain.dependent).subs(pt)
        return b.is_number and 0 < b < 1

    out = expr.replace(lambda e: isinstance(e, sp.Piecewise), pick)
    # sympy's telescoping shortcut leaves b**oo; on the domain 0 < b < 1 it is the limit 0
    return out.replace(vanishing_power, lambda e: sp.Integer(0))


def _unsummed(value) -> bool:
    """Whether a summation result is unevaluated, infinite or undefined."""
    return value.has(sp.Sum, sp.oo, -sp.oo, sp.zoo, sp.nan)


def sympy_sum(summand, var, lower, upper, domain: Domain):
    r"""Closed form of :math:`\sum_{var=lower}^{upper}` summand by :func:`sympy.summation`, on ``domain``.

    The expanded summand is summed term by term (linearity, valid when every term's series
    converges; much faster than summing the whole, where sympy first tries telescoping); if any
    term's sum is unevaluated, infinite or undefined on the domain, the whole summand is summed
    instead.  Convergence conditions are resolved by :func:`strip_convergence_conditions`.
    """
    expanded = sp.expand(summand)
    terms = sp.Add.make_args(expanded)
    if len(terms) > 1:
        parts = []
        for term in terms:
            coeff, rest = term.as_coeff_Mul()
            parts.append(coeff * strip_convergence_conditions(_summation(rest, var, lower, upper), domain))
        if not any(_unsummed(part) for part in parts):
            return sp.Add(*parts)
    return strip_convergence_conditions(_summation(expanded, var, lower, upper), domain)


@functools.lru_cache(maxsize=None)
def _summation(summand, var, lower, upper):
    """:func:`sympy.summation`, memoised (the audit sums the same few terms many times)."""
    return sp.summation(summand, (var, lower, upper))


def power_series_sum(summand, var, lower=0):
    r"""Closed form of :math:`\sum_{k\ge \mathrm{lower}}` of a sum of terms :math:`c\,k^j b^k`.

    Uses :math:`\sum_{k\ge0}k^j b^k = (b\,\tfrac{d}{db})^j \tfrac{1}{1-b}` for every term after
    expanding the summand; ``b`` is the product of the bases raised to ``k`` (exponents linear
    in ``k``).  Valid when every ``b`` lies in (0, 1) on the domain (the caller's domain ensures
    this; :func:`prove_series` checks it at the sample point).

    Returns
    -------
    (closed_form, bases) : (sympy expression, tuple of sympy expressions)

    Raises
    ------
    ValueError
        If a term is not of the form :math:`c\,k^j b^k`.
    """
    return _power_series_sum(sp.sympify(summand), var, lower)


@functools.lru_cache(maxsize=None)
def _power_series_sum(summand, var, lower):
    """:func:`power_series_sum` on a sympified summand, memoised (pure; the bases come back as a tuple)."""
    s = sp.expand(sp.expand_power_exp(sp.expand_power_base(summand.subs(var, var + lower),
                                                            force=True)))
    z = sp.Dummy("z")
    total = sp.Integer(0)
    bases = []
    for term in sp.Add.make_args(s):
        b = sp.Integer(1)
        rest = sp.Integer(1)
        for factor in sp.Mul.make_args(term):
            base, expo = factor.as_base_exp()
            if expo.has(var) and not base.has(var):
                coeff = sp.expand(expo).coeff(var)
                const = sp.expand(expo - coeff * var)
                if const.has(var) or coeff.has(var):
                    raise ValueError(f"exponent {expo} is not linear in {var}")
                b *= base ** coeff
                rest *= base ** const
            else:
                rest *= factor
        poly = sp.Poly(rest, var)
        if poly.degree() < 0:
            continue
        if b == 1:
            raise ValueError(f"term {term} has no geometric factor: the series diverges")
        bases.append(b)
        for (j,), c in poly.terms():
            g = 1 / (1 - z)
            for _ in range(j):
                g = z * sp.diff(g, z)
            total += c * g.subs(z, b)
    return total, tuple(bases)


@mutable("closed", "summand", "upper", "lower")
@memoised
def prove_series(summand, var, closed, domain: Domain, *, lower=0, upper=sp.oo,
                 engine: str = "sympy", extra=()) -> Verdict:
    r"""Decide :math:`\sum_{var=lower}^{upper} \mathrm{summand} = \mathrm{closed}` on ``domain``.

    Parameters
    ----------
    summand, closed : sympy expressions
    var : sympy Symbol (integer)
    domain : Domain
    lower, upper : sympy expressions
    engine : {"sympy", "generating"}
        ``"sympy"``: :func:`sympy.summation`; ``"generating"``: :func:`power_series_sum`
        (infinite sums only).
    extra : sequence of (label, callable)
        Passed to :func:`prove_equal`.

    Returns
    -------
    Verdict
    """
    summand = domain.prepare(summand)
    if engine == "generating":
        if upper != sp.oo:
            raise ValueError("engine 'generating' only sums to infinity")
        value, bases = power_series_sum(summand, var, lower)
        pt = domain.sample_point()
        for b in bases:
            bv = sp.sympify(b).subs(pt)
            if not (0 < bv < 1):
                return Verdict(False, "generating-function summation",
                               f"the series diverges: base {b} = {bv} is not in (0, 1) at {pt}")
        label = "generating function sum_k k^j b^k = (b d/db)^j 1/(1-b)"
    else:
        value = sympy_sum(summand, var, lower, upper, domain)
        if value.has(sp.Sum):
            return Verdict(None, "sympy summation left the series unevaluated")
        label = "sympy summation"
    v = prove_equal(value, closed, domain, extra=extra)
    return Verdict(v.holds, f"{label}; {v.method}", v.detail)


@mutable("expected", "expr")
@memoised
def prove_limit(expr, var, point, expected, domain: Domain, *, direction: str = "-",
                substitution=None, rational: bool = False) -> Verdict:
    """Decide ``limit(expr, var -> point) == expected`` with :func:`sympy.limit`.

    Parameters
    ----------
    expr, expected : sympy expressions
    var : sympy Symbol
    point : sympy expression (may be ``oo``)
    domain : Domain
        For the identity check of the limit value against ``expected``.
    direction : {"-", "+"}
    substitution : dict, optional
        Applied to ``expr`` and ``expected`` before taking the limit (e.g. ``{gamma: 1/(1+a)}``
        so that ``gamma**K -> 0`` is decidable).
    rational : bool
        ``expr`` is rational in ``var``: cancel it and substitute when the cancelled denominator
        is non-zero at the point (exact and much faster than :func:`sympy.limit`); falls back to
        :func:`sympy.limit` otherwise.
    """
    e = domain.prepare(expr)
    if substitution:
        e = e.subs(substitution)
    if rational and point not in (sp.oo, -sp.oo):
        # a rational function whose cancelled denominator does not vanish at the point is
        # continuous there: the limit is the value of the cancelled form
        num, den = sp.fraction(sp.cancel(sp.together(e)))
        den_at = sp.cancel(den.subs(var, point))
        if den_at != 0 and prove_equal(den_at, 0, domain).holds is False:
            value = sp.cancel(num.subs(var, point)) / den_at
            v = prove_equal(value, expected, domain)
            return Verdict(v.holds, f"cancel(together(.)), denominator non-zero at {var} = {point}, "
                                    f"substitute; {v.method}", v.detail if v.holds else f"limit is {value}; {v.detail}")
    try:
        value = sp.limit(e, var, point, direction)
    except (NotImplementedError, ValueError) as exc:
        return Verdict(None, "sympy limit failed", f"{type(exc).__name__}: {exc}")
    if value.has(sp.Limit):
        return Verdict(None, "sympy limit left unevaluated")
    exp_e = domain.prepare(expected)
    if substitution:
        exp_e = exp_e.subs(substitution)
    if value in (sp.oo, -sp.oo) or exp_e in (sp.oo, -sp.oo):
        ok = value == exp_e
        return Verdict(ok, f"sympy limit = {value}", "" if ok else f"limit is {value}, expected {exp_e}")
    dom = domain
    if substitution:
        new = set().union(*(sp.sympify(v).free_symbols for v in substitution.values()))
        dom = Domain(domain.description, box={s: (sp.Rational(1, 10), sp.Integer(5)) for s in new},
                     positive_parameters=domain.positive_parameters)
    v = prove_equal(value, exp_e, dom)
    return Verdict(v.holds, f"sympy limit; {v.method}", v.detail if v.holds else f"limit is {value}; {v.detail}")


@mutable("scale", "expr")
@memoised
def prove_order(expr, scale, free_of, *, nonzero: bool = True) -> Verdict:
    """Decide ``expr = Theta(scale)`` in the variables ``free_of``: the ratio is free of them.

    Parameters
    ----------
    expr, scale : sympy expressions
    free_of : iterable of Symbols
        Variables in which the order is asserted (e.g. ``(gamma, eps)``).
    nonzero : bool
        Also require the ratio to be non-zero.
    """
    ratio = sp.cancel(sp.together(sp.sympify(expr) / sp.sympify(scale)))
    bad = ratio.free_symbols & set(free_of)
    if bad:
        return Verdict(False, "cancel(expr/scale) depends on the asymptotic variables",
                       f"expr/scale = {ratio} depends on {sorted(map(str, bad))}")
    if nonzero and ratio == 0:
        return Verdict(False, "expr/scale == 0", "expr is of smaller order")
    return Verdict(True, f"cancel(expr/scale) = {ratio} is free of {', '.join(map(str, free_of))}")
