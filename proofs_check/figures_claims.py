r"""What Sections 4.2, 5 and Remark 10 say Figs. 1, 2, 6 and 7 show, checked against the formulas.

The figures plot, for :math:`\alpha\in[0,1)`, :math:`\gamma\in[0.9,1)` and :math:`G=r_{\max}=1`,

.. math::
    \nu_1 = f_1(\gamma^\alpha) \ (\text{Fig. 1}),\quad \nu_1\,\mathbb{E}[H] \ (\text{Fig. 2}),\quad
    \nu_2 = \frac{f_2(\gamma^\alpha)}{(1-\gamma)^2} \ (\text{Fig. 6}),\quad \nu_2\,\mathbb{E}[H] \ (\text{Fig. 7}),
    \qquad \mathbb{E}[H] = \frac{1}{1-\gamma^{1-\alpha}} .

With the cancelled forms of :mod:`proofs_check.f1f2`,
:math:`\nu_1 = \frac{1+\gamma-\gamma^2-\gamma^{2+\alpha}}{(1-\gamma)^2(1-\gamma^{1+\alpha})^2}` and
:math:`\nu_2 = \frac{1+\gamma}{(1-\gamma)^3(1-\gamma^{1+\alpha})}`.  Monotonicity is decided
symbolically (positivity of partial derivatives in :math:`x=\gamma^\alpha`); statements about
particular :math:`\gamma` and the optimal :math:`\alpha` by 50-digit mpmath evaluation.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import mpmath as mp
import sympy as sp

from .notation import GAMMA, GAMMA_X, Y, alpha, f1_closed, f2_closed, gamma, lt_str, x, y
from .primitives import MP_DIGITS, Verdict, all_hold, prove_equal, prove_inequality, prove_limit, prove_order
from .findings import Reading
from .registry import Outcome, Registry, outcome, outcome_readings, reading
from .sample_complexity import REMARK10_LINES, YP, alpha_domain, psi_limit_profile
from .sites import declare
from .verdicts import HOLDS, HOLDS_LOOSELY, NOT_CHECKABLE, REFUTED

__all__ = ["registry", "psi_limit_profile", "nu1", "nu2", "expected_horizon", "sample_complexity_1", "sample_complexity_2",
           "sample_complexity_2_sampled", "optimal_alpha", "grid_argmin", "GRID_SCREEN_MARGIN", "GAMMA_TABLE",
           "PLOTTED", "plotted", "mp_formula", "SLOPE"]

registry = Registry()
g = gamma
#: The discount factors of the optimal-alpha table.
GAMMA_TABLE = ("0.9", "0.95", "0.99", "0.999")
_S42 = "Section 4.2 (Fig. 1)"
_S42F2 = "Section 4.2 (Fig. 2)"
_S5 = "Section 5 (Figs. 2, 3, 4)"
_R10 = "Remark 10 (Figs. 6, 7), Appendix G.3"
_EVAL = f"mpmath evaluation ({MP_DIGITS} digits) of the closed forms"


# ----------------------------------------------------------------------------------------
# the plotted quantities, in mpmath
# ----------------------------------------------------------------------------------------
def _one_minus_pow(gg, c):
    """1 - gamma^c without cancellation (in double precision when ``gg`` is a float)."""
    if isinstance(gg, float):
        return -math.expm1(c * math.log(gg))
    return -mp.expm1(c * _log(gg, mp.mp.prec))


@functools.lru_cache(maxsize=4096)
def _log(gg, prec):
    """log(gamma) at the working precision ``prec`` (memoised: the minimisations over alpha reuse it)."""
    return mp.log(gg)


def nu1(a, gg):
    r""":math:`\nu_1 = f_1(\gamma^\alpha)` (Fig. 1), cancelled form."""
    return (1 + gg - gg**2 - gg ** (2 + a)) / ((1 - gg) ** 2 * _one_minus_pow(gg, 1 + a) ** 2)


def nu2(a, gg):
    r""":math:`\nu_2 = f_2(\gamma^\alpha)/(1-\gamma)^2` (Fig. 6), cancelled form."""
    return (1 + gg) / ((1 - gg) ** 3 * _one_minus_pow(gg, 1 + a))


def expected_horizon(a, gg):
    r""":math:`\mathbb{E}[H] = 1/(1-\gamma^{1-\alpha})` (Lemma 2), as used for Figs. 2 and 7."""
    return 1 / _one_minus_pow(gg, 1 - a)


def sample_complexity_1(a, gg):
    r""":math:`\nu_1\,\mathbb{E}[H]` (Fig. 2)."""
    return nu1(a, gg) * expected_horizon(a, gg)


def sample_complexity_2(a, gg):
    r""":math:`\nu_2\,\mathbb{E}[H]` (Fig. 7)."""
    return nu2(a, gg) * expected_horizon(a, gg)


def sample_complexity_2_sampled(a, gg):
    r""":math:`\nu_2\,\mathbb{E}[H_1+H_2-1]`, the length Algorithm 7 actually samples."""
    return nu2(a, gg) * (1 / (1 - gg) + gg ** (1 - a) / _one_minus_pow(gg, 1 - a))


#: The plotted formulas as printed (sympy, in alpha and gamma). A check that evaluates one passes it
#: through :func:`~proofs_check.sites.declare` (:func:`plotted`), so a mutation run can perturb it.
PLOTTED = {
    "nu1": (1 + g - g**2 - g ** (2 + alpha)) / ((1 - g) ** 2 * (1 - g ** (1 + alpha)) ** 2),
    "nu2": (1 + g) / ((1 - g) ** 3 * (1 - g ** (1 + alpha))),
    "E[H]": 1 / (1 - g ** (1 - alpha)),
}
_STABLE = {"nu1": nu1, "nu2": nu2, "E[H]": expected_horizon}


def mp_formula(expr):
    """``(alpha, gamma) -> value`` of a sympy expression, evaluated by mpmath at the working precision."""
    fn = sp.lambdify((alpha, g), expr, modules="mpmath")
    return lambda a, gg: fn(a, gg)


def plotted(*names):
    r"""The product of the plotted formulas ``names`` (keys of :data:`PLOTTED`) as an mpmath callable.

    Each formula goes through :func:`~proofs_check.sites.declare`; as printed it is evaluated by its
    cancellation-free form (:func:`nu1`, :func:`nu2`, :func:`expected_horizon`; equal to the printed
    expression, tested), a mutant of it by :func:`mp_formula`.
    """
    fns = []
    for name in names:
        expr = declare(PLOTTED[name], f"{name} as plotted")
        fns.append(_STABLE[name] if expr is PLOTTED[name] else mp_formula(expr))
    if len(fns) == 1:
        return fns[0]
    return lambda a, gg: functools.reduce(lambda acc, f: acc * f(a, gg), fns[1:], fns[0](a, gg))


#: Relative margin of the double-precision screen of :func:`optimal_alpha`'s grid. The closed forms
#: lose at most ~1e-9 in double precision for 1 - gamma >= 1e-6 (rounding gamma to a double moves
#: 1 - gamma by 1e-10 relative, raised to at most the fifth power), so every grid point whose
#: 50-digit value could be the smallest is within this margin of the smallest double value.
GRID_SCREEN_MARGIN = 1e-6


def grid_argmin(fn, gg, grid) -> int:
    """Index of the smallest ``fn(alpha, gg)`` over ``grid`` in 50-digit arithmetic (first if tied).

    The grid is screened in double precision; only the points within :data:`GRID_SCREEN_MARGIN` of
    the smallest double value are evaluated at full precision, which gives the index that
    evaluating every point at full precision gives (tested) at a fraction of the cost. If a
    double value is not finite and positive, every point is evaluated at full precision.
    """
    gf = float(gg)
    approx = [fn(float(a), gf) for a in grid]
    if not all(math.isfinite(v) and v > 0 for v in approx):
        return min(range(len(grid)), key=lambda j: fn(grid[j], gg))
    cut = min(approx) * (1 + GRID_SCREEN_MARGIN)
    return min((j for j, v in enumerate(approx) if v <= cut), key=lambda j: fn(grid[j], gg))


def optimal_alpha(fn, gg, n: int = 200):
    r"""Minimiser of ``fn(alpha, gamma)`` over :math:`\alpha\in[0,1)`: grid search, then golden section.

    The smallest of ``n`` grid values (:func:`grid_argmin`) brackets the minimum; golden section
    narrows the bracket to 1e-25, all in 50-digit arithmetic.

    Returns
    -------
    (alpha_star, value) : (mpf, mpf)
    """
    with mp.workdps(MP_DIGITS):
        grid = [mp.mpf(i) / n for i in range(n)]
        i = grid_argmin(fn, gg, grid)
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, n - 1)]
        phi = (mp.sqrt(5) - 1) / 2
        c, d = hi - phi * (hi - lo), lo + phi * (hi - lo)
        fc, fd = fn(c, gg), fn(d, gg)
        while hi - lo > mp.mpf("1e-25"):
            if fc < fd:
                hi, d, fd = d, c, fc
                c = hi - phi * (hi - lo)
                fc = fn(c, gg)
            else:
                lo, c, fc = c, d, fd
                d = lo + phi * (hi - lo)
                fd = fn(d, gg)
        a_star = (lo + hi) / 2
        return a_star, fn(a_star, gg)


def _mpf(s):
    return mp.mpf(s)


def _fmt(v, digits=6):
    return mp.nstr(v, digits)


# ----------------------------------------------------------------------------------------
# symbolic monotonicity
# ----------------------------------------------------------------------------------------
def _dx_positive(f):
    return prove_inequality(0, sp.diff(f, x), GAMMA_X, strict=True)


def _dgamma_positive(f):
    return prove_inequality(0, sp.diff(f, g), GAMMA_X, strict=True)


_ALPHA_CHAIN = "d/dalpha = d/dx * x log(gamma) with x = gamma^alpha and log(gamma) < 0"
_GAMMA_CHAIN = "d/dgamma nu(gamma^alpha, gamma) = d/dgamma|_x + d/dx * alpha x/gamma"


@registry.check("fig1.nu1_decreasing_in_alpha", f"{_S42}: 'if alpha increases, the variance of alpha-UGPOMDP decreases'")
def fig1_decreasing():
    v = _dx_positive(f1_closed())
    return outcome(lt_str(sp.Derivative(sp.Function("f1")(g**alpha), alpha), 0, paper=False),
                   Verdict(v.holds, f"0 < d f1/dx on gamma < x < 1 ({v.method}); {_ALPHA_CHAIN}", v.detail))


@registry.check("fig1.nu1_extremes", f"{_S42}: 'minimal variance when alpha -> 1, maximum when alpha = 0'")
def fig1_extremes():
    v_mono = _dx_positive(f1_closed())
    v_max = prove_equal(f1_closed(1, g), (1 + 2 * g) / (1 - g) ** 3, GAMMA)
    v_min = prove_equal(f1_closed(g, g), 1 / (1 - g) ** 3, GAMMA)
    v = all_hold(v_mono, v_max, v_min)
    return outcome("Eq(Max(f1(gamma**alpha), alpha in [0, 1)), (1 + 2*gamma)/(1 - gamma)**3) & "
                   "Eq(Inf(f1(gamma**alpha), alpha in [0, 1)), 1/(1 - gamma)**3)",
                   Verdict(v.holds, f"monotone in alpha ({v_mono.method}) and the values at x = 1, x = gamma", v.detail),
                   note="The infimum (alpha -> 1, GPOMDP) is not attained on [0, 1).")


@registry.check("fig1.nu1_increasing_in_gamma", f"{_S42} (the heat map's gradient in gamma)")
def fig1_increasing_gamma():
    v = all_hold(_dgamma_positive(f1_closed()), _dx_positive(f1_closed()))
    return outcome(lt_str(0, sp.Derivative(sp.Function("f1")(g**alpha), g), paper=False),
                   Verdict(v.holds, f"{_GAMMA_CHAIN}, both terms > 0 ({v.method})", v.detail))


def _phi1():
    """lim_(gamma->1) (1-gamma)^3 nu1 = (3+alpha)/(1+alpha)^2, by sympy (gamma = exp(-s), s -> 0+)."""
    s = sp.Symbol("s", positive=True)
    gg = sp.exp(-s)
    expr = (1 + gg - gg**2 - gg ** (2 + alpha)) / ((1 - gg) ** 2 * (1 - gg ** (1 + alpha)) ** 2) * (1 - gg) ** 3
    return sp.simplify(sp.limit(expr, s, 0, "+"))


#: The level-set slope in the partial derivatives of F (implicit function theorem): d gamma/d alpha.
F_ALPHA, F_GAMMA = sp.symbols("F_alpha F_gamma")
SLOPE = -F_ALPHA / F_GAMMA


def _slope_verdict(fn, limit_coefficient, alphas, label):
    r"""Level-set slope :math:`d\gamma/d\alpha = -\partial_\alpha F/\partial_\gamma F` -> 0 like (1-gamma).

    ``limit_coefficient`` (a sympy expression in alpha) is the toolkit's leading-order coefficient
    of slope/(1-gamma); the slope formula, that coefficient and the limit 0 are declared (mutable).
    """
    rows = []
    ok = True
    target = declare(0, "limit of the level-set slope (horizontal contour)")
    slope_of = sp.lambdify((F_ALPHA, F_GAMMA), declare(SLOPE, "level-set slope -dF/dalpha / dF/dgamma"), "mpmath")
    coef_of = sp.lambdify(alpha, declare(limit_coefficient, "slope/(1-gamma) as gamma -> 1"), "mpmath")
    with mp.workdps(MP_DIGITS):
        for a in alphas:
            a = _mpf(a)
            c = coef_of(a)
            prev = None
            for e in range(2, 7):
                u = mp.mpf(10) ** (-e)
                gg = 1 - u
                da = mp.diff(lambda aa: fn(aa, gg), a)
                dg = mp.diff(lambda g2: fn(a, g2), gg)
                slope = slope_of(da, dg)
                if prev is not None and abs(slope) >= abs(prev):
                    ok = False
                prev = slope
            rel = abs(slope / u - c) / max(abs(c), mp.mpf("1e-3"))
            ok = ok and rel < mp.mpf("1e-3") and abs(slope - target) < mp.mpf("1e-4")
            rows.append(f"alpha = {_fmt(a, 3)}: slope at 1-gamma = 1e-6 is {_fmt(slope, 4)}, "
                        f"slope/(1-gamma) = {_fmt(slope / u, 6)} (limit {_fmt(c, 6)})")
    return Verdict(ok, f"mpmath ({MP_DIGITS} digits): slope d gamma/d alpha = -dF/dalpha / dF/dgamma of the level "
                       f"sets of {label}, at 1-gamma = 1e-2 ... 1e-6; |slope| decreases and slope/(1-gamma) "
                       "converges to the coefficient of the leading-order profile", "; ".join(rows))


@registry.check("fig1.horizontal_contours", f"{_S42}: 'when gamma -> 1, the contour line becomes horizontal'")
def fig1_contours():
    phi = _phi1()
    v_phi = prove_equal(phi, (3 + alpha) / (1 + alpha) ** 2, alpha_domain())
    coef = (5 + alpha) / (3 * (1 + alpha) * (3 + alpha))  # -phi'/(3 phi)
    v = _slope_verdict(plotted("nu1"), coef, ("0.1", "0.3", "0.5", "0.7", "0.9"), "nu1 = f1(gamma^alpha)")
    both = all_hold(v_phi, v)
    return outcome("Eq(Limit(Derivative(gamma(alpha), alpha) on level sets of f1(gamma**alpha), gamma, 1), 0)",
                   Verdict(both.holds, f"(1-gamma)^3 nu1 -> phi(alpha) = (3+alpha)/(1+alpha)^2 (sympy limit; "
                                       f"{v_phi.method}); {v.method}", v.detail),
                   note="In absolute gamma units the level sets flatten because nu1 ~ phi(alpha)/(1-gamma)^3 varies "
                        "much faster in gamma than in alpha; see sec4_2.alpha_no_impact_as_gamma_to_1 for the "
                        "relative variation in alpha, which does not vanish.")


@registry.check("sec4_2.alpha_no_impact_as_gamma_to_1",
                f"{_S42}: 'In this case [gamma -> 1], changing alpha will not have impact for the variance'")
def no_impact():
    phi = (3 + alpha) / (1 + alpha) ** 2
    v = prove_equal(phi / phi.subs(alpha, 0), 1, alpha_domain())
    return outcome("Eq(Limit(f1(gamma**alpha)/f1(1), gamma, 1), 1)", v,
                   if_refuted="lim_(gamma->1) nu1(alpha)/nu1(0) = (3+alpha)/(3(1+alpha)^2), from 1 at alpha = 0 down "
                              "to 1/3 as alpha -> 1: at every gamma the variance bound still varies by a factor up "
                              "to 1+2 gamma (-> 3) across alpha. Only the order (1-gamma)^-3 is alpha-independent.")


@registry.check("sec4_2.ugpomdp_matches_gpomdp",
                f"{_S42}: 'when gamma -> 1, the variance of UGPOMDP (alpha = 0) matches the one of GPOMDP (alpha = 1)'")
def ugpomdp_vs_gpomdp():
    a_ug, a_gp = declare(0, "alpha = 0 (UGPOMDP)"), declare(1, "alpha = 1 (GPOMDP)")
    ratio = f1_closed(g**a_ug, g) / f1_closed(g**a_gp, g)
    v_ratio = prove_equal(ratio, 1 + 2 * g, GAMMA)
    v = prove_limit(ratio, g, 1, 1, GAMMA, rational=True)
    if v.holds is False and v_ratio.holds is not True:  # the explanation below states the exact ratio
        v = Verdict(None, f"{v.method}; the exact ratio 1 + 2 gamma is not confirmed ({v_ratio.method})", v.detail)
    return outcome("Eq(Limit(f1(1)/f1(gamma), gamma, 1), 1)", v,
                   if_refuted=f"f1(1)/f1(gamma) = 1 + 2 gamma exactly ({v_ratio.method}), -> 3; with the printed "
                              "UGPOMDP nu 3/(1-gamma)^3 the ratio is exactly 3. The two bounds share the order "
                              "(1-gamma)^-3 but differ by a factor 3 as gamma -> 1.")


_NO_BEST = '"no explicit best alpha to minimize nu"'
_IT_DEPENDS = '"it also depends on gamma"'


def _grid_minimisers(n: int = 100) -> list:
    """Grid minimisers of nu1 and nu2 over alpha in {0, 1/n, ..., (n-1)/n} at each gamma of GAMMA_TABLE."""
    with mp.workdps(MP_DIGITS):
        grid = [mp.mpf(i) / n for i in range(n)]
        return [(gs, grid[grid_argmin(nu1, _mpf(gs), grid)], grid[grid_argmin(nu2, _mpf(gs), grid)])
                for gs in GAMMA_TABLE]


def _best_alpha_moves(decreasing: Verdict) -> Verdict:
    """Whether the alpha minimising nu over [0, 1) depends on gamma (the sentence's 'it' = the best alpha).

    Proved false when nu1 and nu2 strictly decrease in alpha at every gamma (the infimum is the limit
    alpha -> 1 whatever gamma); otherwise decided on the grid minimisers at the gammas of the table.
    """
    rows = _grid_minimisers()
    table = "; ".join(f"gamma = {gs}: argmin nu1 = {_fmt(a1, 3)}, argmin nu2 = {_fmt(a2, 3)}" for gs, a1, a2 in rows)
    if decreasing.holds is True:
        return Verdict(False, f"nu1 and nu2 strictly decrease in alpha for every gamma ({decreasing.method})",
                       f"grid minimisers: {table}")
    moved = len({a1 for _, a1, _ in rows}) > 1 or len({a2 for _, _, a2 in rows}) > 1
    return Verdict(True if moved else None, f"{_EVAL}: grid minimisers of nu1, nu2 at gamma in {GAMMA_TABLE}",
                   f"grid minimisers: {table}", instances=len(rows) if moved else 0)


def _no_best_alpha(decreasing: Verdict) -> Verdict:
    """'no explicit best alpha': holds when nu strictly decreases in alpha (no minimiser on [0, 1)).

    Refuted when nu strictly increases in alpha (then alpha = 0 is an explicit best); otherwise undecided.
    """
    if decreasing.holds is True:
        return Verdict(True, f"nu1 and nu2 strictly decrease in alpha ({decreasing.method}): the infimum is only "
                             "approached as alpha -> 1 and no alpha in [0, 1) attains it", decreasing.detail)
    increasing = all_hold(prove_inequality(sp.diff(f1_closed(), x), 0, GAMMA_X, strict=True),
                          prove_inequality(sp.diff(f2_closed(), x), 0, GAMMA_X, strict=True))
    if increasing.holds is True:
        return Verdict(False, f"nu1 and nu2 strictly increase in alpha ({increasing.method})",
                       "alpha = 0 minimises nu at every gamma: an explicit best alpha")
    return Verdict(None, f"neither monotone decrease ({decreasing.method}) nor increase ({increasing.method})",
                   decreasing.detail)


@registry.check("sec4_2.best_alpha_for_nu_depends_on_gamma",
                "Section 4.2: 'There is no explicit best alpha to minimize nu and it also depends on gamma'")
def best_alpha_nu():
    decreasing = all_hold(_dx_positive(f1_closed()), _dx_positive(f2_closed()))
    depends = all_hold(_dgamma_positive(f1_closed()), _dgamma_positive(f2_closed() / (1 - g) ** 2))
    readings = (
        reading(f"{_NO_BEST}: no alpha in [0, 1) minimises nu1 or nu2",
                _no_best_alpha(decreasing), explicit=True),
        reading(f"{_IT_DEPENDS}, 'it' = the best alpha (the sentence's subject): the minimiser moves with gamma",
                _best_alpha_moves(decreasing), explicit=True,
                if_fails="For both alpha-UGPOMDP and alpha-QPGT the variance bound decreases strictly in alpha at "
                         "every gamma, so its infimum is approached as alpha -> 1 whatever gamma (not attained on "
                         "[0, 1)); the same section says so for Fig. 1. The best alpha does not depend on gamma."),
        reading(f"{_IT_DEPENDS}, 'it' = nu (subject of the sentence before, 'nu depends on alpha'): nu depends "
                "on gamma", depends,
                if_holds="nu1 = f1(gamma^alpha) and nu2 = f2(gamma^alpha)/(1-gamma)^2 strictly increase in gamma."),
    )
    return outcome_readings("no alpha in [0, 1) minimises nu (eq. 29) & the minimising alpha depends on gamma",
                            "sign of d nu/d alpha and d nu/d gamma (positivity in x = gamma^alpha); grid "
                            "minimisers at the gammas of the table", readings)


@registry.check("sec4_2.qpgt_nu_larger_by_order",
                "Section 4.2: 'the nu for Q-PGT is 1/(1-gamma) bigger than the one for UGPOMDP'")
def qpgt_nu_order():
    ratio = (2 / (1 - g) ** 4) / (3 / (1 - g) ** 3)
    v = prove_order(ratio, 1 / (1 - g), (g,))
    return outcome("Eq(nu_QPGT/nu_UGPOMDP, O(1/(1 - gamma)))", v,
                   note="Exactly, nu_QPGT/nu_UGPOMDP = 2/(3(1-gamma)): the statement holds as an order.")


# ----------------------------------------------------------------------------------------
# Fig. 2 and Section 5
# ----------------------------------------------------------------------------------------
def _s1_sym():
    return x * f1_closed() / (x - g)


@registry.check("fig2.optimal_alpha_interior",
                f"{_S42F2}: 'to achieve the lowest sample complexity, the optimal alpha is between 0 and 1'")
def fig2_interior():
    s1 = _s1_sym()
    d_at_1 = sp.factor(sp.diff(s1, x).subs(x, 1))
    v_start = prove_inequality(0, d_at_1, GAMMA, strict=True)
    v_end = prove_inequality(0, (x * f1_closed()).subs(x, g), GAMMA, strict=True)
    v = all_hold(v_start, v_end)
    return outcome("0 < argmin(f1(gamma**alpha)/(1 - gamma**(1 - alpha)), alpha in [0, 1)) < 1",
                   Verdict(v.holds, f"with x = gamma^alpha, nu1 E[H] = x f1(x)/(x - gamma): d/dx at x = 1 is "
                                    f"{sp.sstr(d_at_1)} > 0 ({v_start.method}), so d/dalpha < 0 at alpha = 0; as "
                                    f"alpha -> 1 (x -> gamma+) the numerator tends to gamma f1(gamma) > 0 and the "
                                    f"denominator to 0+, so nu1 E[H] -> oo", v.detail))


#: Relative sample-complexity penalty below which Fig. 2's colour scale cannot show a difference;
#: the "material" reading of "alpha* varies w.r.t. gamma" asks that a fixed alpha lose more than this.
MATERIAL_PENALTY = "0.01"


def _optimal_alpha_rows():
    """alpha*(gamma) on GAMMA_TABLE, the table rows, and the penalty of the fixed alpha = sqrt(5) - 2."""
    rows = ["gamma | alpha* of nu1 E[H] | (1-gamma)^4 * min | (alpha = 0.5)/min | (alpha = 0)/min | "
            "(alpha = sqrt(5)-2)/min | alpha* of nu2 E[H]", "--- | --- | --- | --- | --- | --- | ---"]
    stars, penalties = [], []
    s1, s2 = plotted("nu1", "E[H]"), plotted("nu2", "E[H]")
    with mp.workdps(MP_DIGITS):
        fixed = mp.sqrt(5) - 2
        for gs in GAMMA_TABLE:
            gg = _mpf(declare(gs, f"gamma = {gs} of the table"))
            a_star, val = optimal_alpha(s1, gg)
            a2, _ = optimal_alpha(s2, gg)
            stars.append(a_star)
            penalties.append(s1(fixed, gg) / val - 1)
            a2_txt = "0 (boundary)" if a2 < mp.mpf("1e-12") else _fmt(a2, 3)
            rows.append(f"{gs} | {_fmt(a_star, 6)} | {_fmt(val * (1 - gg) ** 4, 6)} | "
                        f"{_fmt(s1(mp.mpf('0.5'), gg) / val, 5)} | "
                        f"{_fmt(s1(mp.mpf(0), gg) / val, 5)} | {_fmt(1 + penalties[-1], 8)} | {a2_txt}")
        p_star = _psi(fixed)
        rows.append(f"-> 1 | sqrt(5) - 2 = {_fmt(fixed, 6)} | {_fmt(p_star, 6)} | "
                    f"{_fmt(_psi(mp.mpf('0.5')) / p_star, 5)} | {_fmt(_psi(mp.mpf(0)) / p_star, 5)} | 1 | 0 (boundary)")
    rows.append("(last row: psi(alpha) = (3+alpha)/((1+alpha)^2 (1-alpha)) = lim (1-gamma)^4 nu1 E[H])")
    return stars, penalties, rows


@registry.check("fig2.optimal_alpha_vs_gamma",
                f"{_S42F2}: 'the optimal alpha ... varies w.r.t. gamma' (optimal alpha as a function of gamma)")
def fig2_optimal_table():
    stars, penalties, rows = _optimal_alpha_rows()
    v_lim = _psi_argmin()
    interior = all(0 < a < 1 for a in stars)
    # golden section to 1e-25: differences between table entries far above it are real
    increasing = all(b - a > mp.mpf("1e-20") for a, b in zip(stars, stars[1:]))
    worst = max(penalties)
    material = worst > mp.mpf(declare(MATERIAL_PENALTY, "material penalty"))
    spread = f"alpha* = {_fmt(stars[0], 4)} at gamma = {GAMMA_TABLE[0]} to {_fmt(stars[-1], 4)} at {GAMMA_TABLE[-1]}"
    method = f"{_EVAL}: grid of 200 alpha then golden section to 1e-25; limit: {v_lim.method}"
    readings = (
        reading("literal, 'it varies w.r.t. gamma': alpha*(gamma) is not constant", Verdict(interior and increasing and v_lim.holds is True,
                method, ""), explicit=True,
                if_holds=f"{spread}, strictly increasing, towards sqrt(5) - 2 = 0.23607 as gamma -> 1.",
                if_fails=f"{spread}; not strictly increasing on the table, or the limit is not sqrt(5) - 2."),
        reading(f"material: one fixed alpha loses more than {float(MATERIAL_PENALTY):.0%} of the optimum at some gamma "
                "of Fig. 2 (what a reader of the heat map would act on)",
                Verdict(bool(material), method, ""),
                if_holds=f"the fixed alpha = sqrt(5) - 2 is {_fmt(100 * worst, 3)}% above the optimum at worst.",
                if_fails=f"{spread}: essentially constant. The fixed alpha = sqrt(5) - 2 is within "
                         f"{_fmt(100 * worst, 3)}% of the optimal sample complexity at every gamma of the table, "
                         "far below what Fig. 2 can show."),
    )
    out = outcome_readings("alpha*(gamma) = argmin(f1(gamma**alpha)/(1 - gamma**(1 - alpha)), alpha) is not constant "
                           "in gamma", method, readings,
                           note="For alpha-QPGT (Fig. 7) the optimum is alpha = 0 at every gamma.")
    return dataclasses.replace(out, detail=out.detail + "\n" + "\n".join(rows))


def _psi_argmin():
    """argmin of psi = (3+a)/((1+a)^2(1-a)) on (0,1) is sqrt(5) - 2 (psi'/psi numerator a^2 + 4a - 1)."""
    psi, v_lim = psi_limit_profile()
    num = sp.factor(sp.numer(sp.together(sp.diff(sp.log(psi), alpha))))
    roots = [r for r in sp.solve(num, alpha) if r.is_real and 0 < r < 1]
    ok = v_lim.holds is True and roots == [sp.sqrt(5) - 2]
    return Verdict(ok, f"sympy limit (gamma = exp(-s), s -> 0+) gives psi ({v_lim.method}); "
                       f"d log psi/d alpha has numerator {sp.sstr(num)}, root in (0,1): {roots}")


def _sc1_or_inf(a, gg, s1=sample_complexity_1):
    """``s1`` (default :func:`sample_complexity_1`), ``inf`` where E[H] diverges (alpha = 1)."""
    try:
        return s1(a, gg)
    except ZeroDivisionError:
        return mp.inf


def _half_vs_optimum():
    """At 16 gamma with 1 - gamma log-spaced in [1e-6, 0.1]: S(1/2)/S*, S(0)/S*, and whether S(0) < S(1/2)."""
    half = declare(HALF, "alpha = 0.5")
    ratios, zero_ratios, zero_better = [], [], True
    s1 = plotted("nu1", "E[H]")
    with mp.workdps(MP_DIGITS):
        for e in range(0, 16):
            gg = 1 - mp.mpf("0.1") * mp.mpf(10) ** (-mp.mpf(e) / 3)
            _, best = optimal_alpha(s1, gg, n=50)
            s_half, s_zero = _sc1_or_inf(mp.mpf(half), gg, s1), s1(mp.mpf(0), gg)
            ratios.append((gg, s_half / best))
            zero_ratios.append(s_zero / best)
            zero_better = zero_better and s_zero < s_half
    return ratios, zero_ratios, zero_better


@registry.check("fig2.alpha_half_good_choice",
                f"{_S42F2}: 'The alpha = 0.5 seems to be a good choice to keep the sample complexity low for different gamma'")
def fig2_alpha_half():
    ratios, zero_ratios, zero_better = _half_vs_optimum()
    worst_g, worst = max(ratios, key=lambda r: r[1])
    least = min(r for _, r in ratios)
    limit = _half_limit_ratio()
    optimal = worst - 1 < mp.mpf("1e-12")  # the golden-section minimum is accurate to ~1e-25 relative
    factor = _fmt(worst, 5)
    # "a factor that does not grow with gamma": the ratio's limit as gamma -> 1 is finite
    status = HOLDS if optimal else HOLDS_LOOSELY if mp.isfinite(limit) else REFUTED
    method = f"{_EVAL} at {len(ratios)} values of gamma with 1-gamma log-spaced in [1e-6, 0.1]"
    near = (f"S(0.5)/S(alpha*) lies in [{_fmt(least, 5)}, {_fmt(worst, 5)}] (largest at gamma = {_fmt(worst_g, 4)}) "
            f"and tends to psi(1/2)/psi(sqrt(5)-2) = {_fmt(limit, 5)} as gamma -> 1: one alpha serves every gamma, "
            f"at most {_fmt(100 * (worst - 1), 3)}% above the optimum (alpha* ~ 0.23 at every gamma).")
    readings = (
        Reading("'to keep the sample complexity low for different gamma': near the optimal sample complexity, by a factor that does not grow with gamma",
                status, near, factor if status == HOLDS_LOOSELY else "", explicit=True),
        reading("a good choice among the alpha of Fig. 2: no simple choice, in particular alpha = 0 (UGPOMDP), "
                "does better", Verdict(not zero_better, method, ""),
                if_fails=f"alpha = 0 is better than alpha = 0.5 at every gamma checked (S(0)/S(alpha*) in "
                         f"[{_fmt(min(zero_ratios), 5)}, {_fmt(max(zero_ratios), 5)}]); every alpha in [0, 0.5) "
                         "beats 0.5."),
    )
    return outcome_readings("S(1/2, gamma) ~ min_alpha S(alpha, gamma) for 0.9 <= gamma < 1 | S(1/2, gamma) <= "
                            "S(0, gamma), S = f1(gamma**alpha)/(1 - gamma**(1 - alpha))", method, readings)


def _psi(a):
    return (3 + a) / ((1 + a) ** 2 * (1 - a))


#: The alpha the sentence of Section 4.2 calls a good choice.
HALF = "0.5"


def _half_limit_ratio():
    """lim_(gamma->1) S(HALF)/S(alpha*) = psi(HALF)/psi(sqrt(5) - 2), ``inf`` when psi(HALF) diverges."""
    with mp.workdps(MP_DIGITS):
        a = mp.mpf(HALF)
        if a >= 1:
            return mp.inf
        return _psi(a) / _psi(mp.sqrt(5) - 2)


@registry.check("fig2.worst_as_alpha_to_1",
                f"{_S42F2}: 'The worst sample complexity is achieved when alpha -> 1 as E[H] -> oo (GPOMDP)'")
def fig2_worst():
    v = prove_inequality(0, (x * f1_closed()).subs(x, g), GAMMA, strict=True)
    return outcome("Eq(Limit(f1(gamma**alpha)/(1 - gamma**(1 - alpha)), alpha, 1), oo)",
                   Verdict(v.holds, f"nu1 -> f1(gamma) = 1/(1-gamma)^3 > 0 ({v.method}) while E[H] -> oo", v.detail))


@registry.check("fig2.horizontal_contours", f"{_S42F2}: 'when gamma -> 1, we observe the same horizontal contour line'")
def fig2_contours():
    coef = -(1 / (3 + alpha) - 2 / (1 + alpha) + 1 / (1 - alpha)) / 4  # -psi'/(4 psi)
    v = _slope_verdict(plotted("nu1", "E[H]"), coef, ("0.1", "0.5", "0.7", "0.9"), "nu1 E[H]")
    return outcome("Eq(Limit(Derivative(gamma(alpha), alpha) on level sets of f1(gamma**alpha)/(1 - gamma**(1 - alpha)), "
                   "gamma, 1), 0)", v,
                   note="Leading order: (1-gamma)^4 nu1 E[H] -> psi(alpha) = (3+alpha)/((1+alpha)^2(1-alpha)).")


def _sc_table(gs, alphas=("0", "0.25", "0.5", "0.75"), s1=None, gamma_printed=True):
    """nu1 E[H] at ``alphas`` and gamma = ``gs`` (``s1``: the plotted formula; declared gamma if ``gamma_printed``)."""
    s1 = s1 or plotted("nu1", "E[H]")
    with mp.workdps(MP_DIGITS):
        gg = _mpf(declare(gs, f"gamma = {gs}") if gamma_printed else gs)
        vals = {a: s1(_mpf(a), gg) for a in alphas}
        printed0 = 3 / (1 - gg) ** 4
    return gg, vals, printed0


def _fmt_sc(gg, vals, printed0):
    parts = [f"alpha = {a}: {_fmt(v * (1 - gg) ** 4, 6)}" for a, v in vals.items()]
    return (f"(1-gamma)^4 nu1 E[H] at gamma = {_fmt(gg, 4)}: " + ", ".join(parts)
            + f"; printed UGPOMDP nu: {_fmt(printed0 * (1 - gg) ** 4, 6)}")


@registry.check("sec5.acrobot_alpha075_worse",
                f"{_S5}: 'alpha = 0, 0.25, or 0.5 leads to better sample complexity than alpha = 0.75 with gamma = 0.99'")
def acrobot():
    gg, vals, printed0 = _sc_table("0.99")
    worse = declare(sp.Gt(sp.Symbol("S_075"), sp.Symbol("S_other")), "alpha = 0.75 is worse")
    cmp_ = (lambda a, b: a > b) if isinstance(worse, sp.StrictGreaterThan) else (lambda a, b: a < b)
    ok = all(cmp_(vals["0.75"], vals[a]) for a in ("0", "0.25", "0.5")) and cmp_(vals["0.75"], printed0)
    return outcome("Gt(S1(0.75, 0.99), Max(S1(0, 0.99), S1(0.25, 0.99), S1(0.5, 0.99))), "
                   "S1(alpha, gamma) = f1(gamma**alpha)/(1 - gamma**(1 - alpha))",
                   Verdict(ok, _EVAL, _fmt_sc(gg, vals, printed0)))


@registry.check("sec5.pendulum_alpha075_better",
                f"{_S5}: 'alpha = 0.75 leads to better sample complexity than alpha = 0, 0.25, or 0.5 with gamma = 0.95'")
def pendulum():
    gg, vals, printed0 = _sc_table("0.95")
    better = declare(sp.Lt(sp.Symbol("S_075"), sp.Symbol("S_other")), "alpha = 0.75 is better")
    cmp_ = (lambda a, b: a < b) if isinstance(better, sp.StrictLessThan) else (lambda a, b: a > b)
    ok = all(cmp_(vals["0.75"], vals[a]) for a in ("0", "0.25", "0.5"))
    return outcome("Lt(S1(0.75, 0.95), Min(S1(0, 0.95), S1(0.25, 0.95), S1(0.5, 0.95))), "
                   "S1(alpha, gamma) = f1(gamma**alpha)/(1 - gamma**(1 - alpha))",
                   Verdict(ok, _EVAL, _fmt_sc(gg, vals, printed0)),
                   if_refuted="At gamma = 0.95 alpha = 0.75 has the largest nu1 E[H] of the four (the ranking is "
                              "the same as at gamma = 0.99, and also with the printed UGPOMDP nu at alpha = 0); the "
                              "formulas of Fig. 2 do not support the explanation of the Pendulum result.")


#: The sentence's ranking (alpha of the better estimator, alpha of the worse): 0.5-UGPOMDP beats UGPOMDP.
HALF_VS_ZERO = ("0.5", "0")


@registry.check("sec5.half_beats_zero_per_fig2",
                f"{_S5}: '0.5-UGPOMDP outperforms UGPOMDP on Acrobot (gamma = 0.99) and Pendulum (gamma = 0.95), "
                "which validates the sample complexity analysis in Section 4.2 and Fig. 2'")
def half_vs_zero():
    better, worse = HALF_VS_ZERO
    rows, gaps = [], []
    for gs in ("0.99", "0.95"):  # the experiments' gamma: illustration; the verdict is proved for every gamma
        gg, vals, printed0 = _sc_table(gs, alphas=(worse, better), s1=sample_complexity_1, gamma_printed=False)
        gaps.append((gs, vals[better] / vals[worse] - 1, vals[better] / printed0 - 1))
        rows.append(_fmt_sc(gg, vals, printed0))
    gap_txt = "; ".join(f"gamma = {gs}: nu1 E[H] at alpha = {better} is {_fmt(100 * abs(gap), 3)}% "
                        f"{'above' if gap > 0 else 'below'} alpha = {worse}'s ({_fmt(100 * gp, 3)}% against the "
                        f"printed UGPOMDP nu)" for gs, gap, gp in gaps)
    s_b, s_w = (_s1_sym().subs(x, g ** sp.Rational(a)) for a in (better, worse))
    agrees = prove_inequality(s_b, s_w, Y, strict=True)      # Fig. 2 ranks them as the experiment does
    opposes = prove_inequality(s_w, s_b, Y, strict=True)     # Fig. 2 ranks them the other way round
    statement = f"Lt(S1({better}, gamma), S1({worse}, gamma)) for 0 < gamma < 1 (the experiments: 0.99, 0.95)"
    method = f"sign of S1({worse}) - S1({better}) for every gamma (positivity in y = sqrt(gamma)); {_EVAL} at 0.99, 0.95"
    if agrees.holds is True:
        return Outcome(statement, method, HOLDS, f"{gap_txt}: Fig. 2's nu1 E[H] ranks the two as the experiment does "
                       f"at every gamma ({agrees.method}). " + "; ".join(rows))
    if opposes.holds is True:
        # as for Fig. 3: an upper bound implies no empirical ranking, but the one it gives is the opposite
        return Outcome(statement, method, REFUTED,
                       f"{gap_txt}. Fig. 2's nu1 E[H] ranks alpha = {worse} ahead of alpha = {better} at every gamma "
                       f"({opposes.method}): the observed ranking does not validate the analysis, it is the opposite "
                       "of the one the analysis gives. Being upper bounds, they imply no empirical ordering; the "
                       "experiment can only be said to validate Fig. 2 if Fig. 2 ranks the estimators as observed. "
                       + "; ".join(rows))
    return Outcome(statement, method, NOT_CHECKABLE,
                   f"{gap_txt}. The ranking of Fig. 2 is not one-signed in gamma ({agrees.method}; {opposes.method}). "
                   + "; ".join(rows))


@registry.check("sec5.fig3_variance_expectation",
                f"{_S5}: '(0.5-)UGPOMDP does not exhibit higher variance than GPOMDP with gamma = 0.99', "
                "'as expected from the variance analysis in Section 4.2 and Fig. 1'")
def fig3_variance():
    with mp.workdps(MP_DIGITS):
        gg = _mpf(declare("0.99", "gamma = 0.99"))
        gpomdp = 1 / (1 - gg) ** 3  # f1(gamma), alpha -> 1
        nu1_ = plotted("nu1")
        r0 = nu1_(mp.mpf(declare(0, "alpha = 0")), gg) / gpomdp
        r5 = nu1_(mp.mpf(declare("0.5", "alpha = 0.5")), gg) / gpomdp
    not_higher = declare(sp.Le(sp.Symbol("nu_alpha"), sp.Symbol("nu_GPOMDP")), "does not exhibit higher variance")
    cmp_ = (lambda a: a <= 1) if isinstance(not_higher, sp.LessThan) else (lambda a: a >= 1)
    ok = cmp_(r0) and cmp_(r5)
    return outcome("Le(f1(gamma**alpha), f1(gamma)) for alpha in (0, 0.5), gamma = 0.99",
                   Verdict(ok, _EVAL, f"nu1(0)/nu1(1-) = {_fmt(r0, 6)} (= 1 + 2 gamma), nu1(0.5)/nu1(1-) = {_fmt(r5, 6)}"),
                   if_refuted="The variance analysis bounds UGPOMDP's and 0.5-UGPOMDP's second moments by about 3 and "
                              "1.55 times GPOMDP's (alpha -> 1) bound at gamma = 0.99; Fig. 1 shows nu decreasing "
                              "in alpha. Being upper bounds, they imply no empirical ordering, but they do not lead "
                              "one to expect the observed one.")


# ----------------------------------------------------------------------------------------
# Figs. 6 and 7 (Remark 10)
# ----------------------------------------------------------------------------------------
@registry.check("fig6.nu2_decreasing_in_alpha", f"{_R10}: 'increasing alpha induces decreasing variance'")
def fig6_decreasing():
    v = _dx_positive(f2_closed())
    return outcome(lt_str(sp.Derivative(sp.Function("f2")(g**alpha) / (1 - g) ** 2, alpha), 0, paper=False),
                   Verdict(v.holds, f"0 < d f2/dx ({v.method}); {_ALPHA_CHAIN}", v.detail))


@registry.check("fig6.nu2_increasing_in_gamma", f"{_R10} (the heat map's gradient in gamma)")
def fig6_increasing_gamma():
    f = f2_closed() / (1 - g) ** 2
    v = all_hold(_dgamma_positive(f), _dx_positive(f))
    return outcome(lt_str(0, sp.Derivative(sp.Function("f2")(g**alpha) / (1 - g) ** 2, g), paper=False),
                   Verdict(v.holds, f"{_GAMMA_CHAIN}, both terms > 0 ({v.method})", v.detail))


@registry.check("remark10.qpgt_larger_variance_than_rpg",
                f"{_R10}: 'Q-PGT (alpha = 0) has bigger variance than RPG (alpha = 0.5)'")
def qpgt_variance():
    printed = prove_inequality(2 / ((1 - y**2) ** 3 * (1 - y**3)), 2 / (1 - y**2) ** 4, Y, strict=True)
    exact = prove_inequality(f2_closed(y, y**2), f2_closed(1, y**2), Y, strict=True)
    v = all_hold(printed, exact)
    return outcome("Lt(nu_RPG, nu_QPGT) (printed rows of (29) and f2(gamma**alpha)/(1 - gamma)**2)", v)


#: lim (1-gamma)^5 nu2 E[H1 + H2 - 1] as gamma -> 1 (alpha-QPGT, the length Algorithm 7 samples).
FIG7_SAMPLED_PROFILE = 2 * (2 - alpha) / (1 - alpha**2)


def _fig7_sampled_reading():
    nu2_ = plotted("nu2")

    def sampled(a, gg):  # nu2 times E[H1 + H2 - 1], the length Algorithm 7 samples
        return nu2_(a, gg) * (1 / (1 - gg) + gg ** (1 - a) / _one_minus_pow(gg, 1 - a))
    with mp.workdps(MP_DIGITS):
        gg = _mpf("0.99")
        s0 = sampled(mp.mpf(0), gg)
        s25 = sampled(mp.mpf("0.25"), gg)
        s5 = sampled(mp.mpf("0.5"), gg)
        a_star, _ = optimal_alpha(sampled, gg)
    s = sp.Symbol("s", positive=True)
    gs = sp.exp(-s)
    nu2_s = (1 + gs) / ((1 - gs) ** 3 * (1 - gs ** (1 + alpha)))
    eh_s = 1 / (1 - gs) + gs ** (1 - alpha) / (1 - gs ** (1 - alpha))
    profile = sp.limit(nu2_s * eh_s * (1 - gs) ** 5, s, 0, "+")
    v_profile = prove_equal(profile, FIG7_SAMPLED_PROFILE, alpha_domain())
    # the explanation of a failure rests on the profile: unconfirmed, the reading is not decided
    holds = not (s25 < s0) if v_profile.holds is True else None
    return reading("E[H] = E[H1 + H2 - 1], the length Algorithm 7 samples",
                   Verdict(holds, f"{_EVAL}: counterexample search at gamma = 0.99; leading-order profile by "
                           f"sympy limit ({'confirmed' if v_profile.holds else 'NOT confirmed'}: {v_profile.method})",
                           f"(1-gamma)^5 nu2 E[H1+H2-1] at gamma = 0.99: alpha = 0: {_fmt(s0 * (1 - gg) ** 5, 6)}, "
                           f"alpha = 0.25: {_fmt(s25 * (1 - gg) ** 5, 6)}, alpha = 0.5: {_fmt(s5 * (1 - gg) ** 5, 6)}; "
                           f"minimiser alpha = {_fmt(a_star, 5)}"),
                   if_fails="Counting both horizons of Algorithm 7, the sample complexity is not monotone in alpha: "
                            "its leading-order profile (1-gamma)^5 nu2 E[H1+H2-1] -> 2(2-alpha)/(1-alpha^2) is minimal "
                            "at alpha = 2 - sqrt(3) ~ 0.268 and equal at alpha = 0 and 1/2.")


@registry.check("fig7.sample_complexity_increasing_in_alpha",
                f"{_R10}: 'from Fig. 7 we observe that increasing alpha will also increase the sample complexity'")
def fig7_increasing():
    h = x * f2_closed() / (x - g)
    v = prove_inequality(sp.diff(h, x), 0, GAMMA_X, strict=True)
    lemma = reading("'from Fig. 7 we observe': E[H] = 1/(1 - gamma^(1-alpha)) (Lemma 2), as Fig. 7 plots",
                    Verdict(v.holds, f"nu2 E[H] = x f2(x)/((1-gamma)^2 (x - gamma)) with x = gamma^alpha; d/dx < 0 "
                                     f"({v.method}); {_ALPHA_CHAIN}", v.detail), explicit=True)
    return outcome_readings(lt_str(0, sp.Derivative(sp.Function("f2")(g**alpha) / ((1 - g) ** 2 * sp.Symbol("E[H]")),
                                                     alpha), paper=False),
                            "sign of the alpha-derivative of nu2 E[H] under each reading of E[H]",
                            (lemma, _fig7_sampled_reading()))


@registry.check("remark10.qpgt_below_rpg_any_gamma",
                f"{_R10}: 'Q-PGT has lower sample complexity than RPG, independent to the choice of gamma' "
                "(and the ratio (53)/(52) of Remark 10)")
def qpgt_below_rpg():
    lower = declare(sp.Lt(sp.Symbol("S_QPGT"), sp.Symbol("S_RPG")), "Q-PGT lower than RPG")

    def lt(a, b, dom):  # the printed comparison (a mutant may reverse it)
        return prove_inequality(a, b, dom, strict=True) if isinstance(lower, sp.StrictLessThan) \
            else prove_inequality(b, a, dom, strict=True)

    eqs = lt(1, REMARK10_LINES[-1], YP)
    # Fig. 7's quantity: nu2 E[H] at alpha = 0 and 1/2 (gamma = y^2)
    fig7 = lt(f2_closed(1, y**2) / (1 - y**2) ** 3, f2_closed(y, y**2) / ((1 - y**2) ** 2 * (1 - y)), Y)
    sampled = lt(1, (1 + y) / (1 + y**2), Y)
    readings = (
        reading("the printed constants (52) < (53)", eqs, explicit=True,
                if_holds="(53)/(52) = 1 + sqrt(gamma)/(1 + sqrt(gamma) + gamma) > 1 for every gamma in (0, 1)."),
        reading("Fig. 7's quantity nu2 E[H] (Lemma-2 horizon), alpha = 0 against alpha = 1/2", fig7),
        reading("with the sampled horizons E[H1 + H2 - 1]", sampled,
                if_holds="the ratio is (1 + sqrt(gamma))/(1 + gamma) > 1, but it tends to 1 as gamma -> 1."),
    )
    return outcome_readings("Lt(S2(0, gamma), S2(1/2, gamma)) for 0 < gamma < 1",
                            "positivity in y = sqrt(gamma) of each reading's difference", readings)
