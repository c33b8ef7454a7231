r"""Symbols, domains and the paper's formulas as sympy expressions.

Powers :math:`\gamma^\alpha` are not algebraic in :math:`(\alpha, \gamma)`, so the algebra of
Theorem 8 is decided in the variables

.. math:: x = \gamma^\alpha, \qquad p = \gamma^{1-\alpha}, \qquad \gamma = x\,p,

which map :math:`(\alpha, \gamma)\in(0,1)^2` one-to-one onto :math:`(x, p)\in(0,1)^2`
(:math:`\alpha = \log x/\log(xp)`); every expression of the proofs is rational in :math:`x, p`.
For RPG (:math:`\alpha = 1/2`) the variable is :math:`y = \sqrt\gamma`, :math:`\gamma = y^2`.
"""

from __future__ import annotations

import functools

import sympy as sp

from .primitives import Domain

__all__ = [
    "gamma", "alpha", "x", "p", "y", "k", "t", "K", "lam", "a_", "b_",
    "G2", "F", "r_max", "eps", "m", "eta", "L", "nu", "J_gap", "Kit",
    "GAMMA", "XP", "Y", "LAMBDA_XP", "LAMBDA_GAMMA", "GAMMA_X",
    "f1_printed", "f2_printed", "f1_closed", "f2_closed", "in_paper_notation", "sstr",
    "eq_str", "le_str", "lt_str",
]

# --- variables ---------------------------------------------------------------------------
gamma = sp.Symbol("gamma", positive=True)
alpha = sp.Symbol("alpha", positive=True)
x = sp.Symbol("x", positive=True)      # gamma**alpha
p = sp.Symbol("p", positive=True)      # gamma**(1 - alpha)
y = sp.Symbol("y", positive=True)      # sqrt(gamma)
lam = sp.Symbol("lambda", positive=True)  # a mode of a Markov chain, E r_t = lambda**t
k, t, K = sp.symbols("k t K", integer=True, nonnegative=True)
a_, b_, c_ = sp.symbols("a b c", positive=True)  # positive parameters of the positivity argument

# --- constants of the assumptions and of Corollary 3 --------------------------------------
G2 = sp.Symbol("G2", positive=True)          # G^2 of Assumption 5
F = sp.Symbol("F", positive=True)
r_max = sp.Symbol("r_max", positive=True)
eps = sp.Symbol("epsilon", positive=True)
m = sp.Symbol("m", positive=True)
eta = sp.Symbol("eta", positive=True)
L = sp.Symbol("L", positive=True)
nu = sp.Symbol("nu", positive=True)
J_gap = sp.Symbol("J_gap", positive=True)    # J* - J^(0)
Kit = sp.Symbol("K_iter", positive=True)     # number of iterations K of Corollary 3

_HALF_OPEN = (sp.Integer(0), sp.Integer(1))

# --- domains -------------------------------------------------------------------------------
#: 0 < gamma < 1.
GAMMA = Domain("0 < gamma < 1", box={gamma: _HALF_OPEN}, to_positive={gamma: 1 / (1 + a_)})
#: (x, p) in (0, 1)^2, i.e. 0 < alpha < 1, 0 < gamma < 1 with x = gamma^alpha, p = gamma^(1-alpha).
XP = Domain("0 < x = gamma**alpha < 1, 0 < p = gamma**(1 - alpha) < 1 (0 < alpha, gamma < 1)",
            box={x: _HALF_OPEN, p: _HALF_OPEN}, to_positive={x: 1 / (1 + a_), p: 1 / (1 + b_)},
            dependent={gamma: x * p})
#: 0 < gamma < x < 1 (x = gamma^alpha), decided through gamma = x p.
GAMMA_X = Domain("0 < gamma < x < 1 (x = gamma**alpha, 0 < alpha < 1)",
                 box={x: _HALF_OPEN, p: _HALF_OPEN}, to_positive={x: 1 / (1 + a_), p: 1 / (1 + b_)},
                 dependent={gamma: x * p})
#: 0 < y = sqrt(gamma) < 1.
Y = Domain("0 < y = sqrt(gamma) < 1", box={y: _HALF_OPEN}, to_positive={y: 1 / (1 + a_)},
           dependent={gamma: y**2})
#: (x, p) as in XP and a chain mode 0 < lambda < 1.
LAMBDA_XP = Domain("0 < x, p, lambda < 1", box={x: _HALF_OPEN, p: _HALF_OPEN, lam: _HALF_OPEN},
                   to_positive={x: 1 / (1 + a_), p: 1 / (1 + b_), lam: 1 / (1 + c_)},
                   dependent={gamma: x * p})
#: 0 < gamma < 1 and a chain mode 0 < lambda < 1.
LAMBDA_GAMMA = Domain("0 < gamma, lambda < 1", box={gamma: _HALF_OPEN, lam: _HALF_OPEN},
                      to_positive={gamma: 1 / (1 + a_), lam: 1 / (1 + c_)})


# --- eqs. (30), (31) -----------------------------------------------------------------------
def f1_printed(xx=x, g=gamma):
    r"""Eq. (30) as printed, :math:`f_1(x)`."""
    return (((1 - xx) ** 2 - (1 - xx) * (xx - g) - (xx - g) ** 2) / ((1 - g) ** 2 * (1 - xx) ** 3)
            + xx * (xx - g) * ((1 - xx) + (1 - g * xx)) / ((1 - xx) ** 3 * (1 - g * xx) ** 2))


def f2_printed(xx=x, g=gamma):
    r"""Eq. (31) as printed, :math:`f_2(x)`."""
    return ((1 - g) - 2 * (xx - g)) / ((1 - g) * (1 - xx) ** 2) + xx * (xx - g) / ((1 - xx) ** 2 * (1 - g * xx))


def f1_closed(xx=x, g=gamma):
    r""":math:`f_1` with the :math:`(1-x)^3` factor cancelled: :math:`\frac{1+\gamma-\gamma^2-\gamma^2x}{(1-\gamma)^2(1-\gamma x)^2}`."""
    return (1 + g - g**2 - g**2 * xx) / ((1 - g) ** 2 * (1 - g * xx) ** 2)


def f2_closed(xx=x, g=gamma):
    r""":math:`f_2` with the :math:`(1-x)^2` factor cancelled: :math:`\frac{1+\gamma}{(1-\gamma)(1-\gamma x)}`."""
    return (1 + g) / ((1 - g) * (1 - g * xx))


def in_paper_notation(expr):
    r"""Rewrite ``x -> gamma**alpha``, ``p -> gamma**(1-alpha)``, ``y -> sqrt(gamma)`` for display."""
    e = sp.sympify(expr).subs(x * p, gamma)
    e = e.subs({x: gamma**alpha, p: gamma ** (1 - alpha), y: sp.sqrt(gamma)})
    return sp.powsimp(e, force=True)


def sstr(expr, paper: bool = True) -> str:
    """Sympy string of ``expr`` (in paper notation unless ``paper=False``)."""
    try:
        return _sstr(expr, paper)
    except TypeError:  # an unhashable argument (e.g. a mutable matrix) is printed without the memo
        return _sstr.__wrapped__(expr, paper)


@functools.lru_cache(maxsize=None)
def _sstr(expr, paper):
    """:func:`sstr`, memoised (printing in paper notation rewrites and re-simplifies powers)."""
    return sp.sstr(in_paper_notation(expr) if paper else expr)


def eq_str(lhs, rhs, paper: bool = True) -> str:
    """``"Eq(lhs, rhs)"`` without evaluating the equation."""
    return f"Eq({sstr(lhs, paper)}, {sstr(rhs, paper)})"


def le_str(lhs, rhs, paper: bool = True) -> str:
    """``"Le(lhs, rhs)"`` (lhs <= rhs) without evaluating."""
    return f"Le({sstr(lhs, paper)}, {sstr(rhs, paper)})"


def lt_str(lhs, rhs, paper: bool = True) -> str:
    """``"Lt(lhs, rhs)"`` (lhs < rhs) without evaluating."""
    return f"Lt({sstr(lhs, paper)}, {sstr(rhs, paper)})"
