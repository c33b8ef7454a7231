r"""The display after Theorem 6 (Section 4.2) on the variance of the batch estimator.

The paper prints

.. math:: \mathrm{Var}\big[\|\widehat G(\theta)\|^2\big] = E\|\widehat G(\theta)\|^2 - \|G(\theta)\|^2
   \le (\nu - \|G(\theta)\|^2)/m \le \nu/m \quad (=\nu \text{ if } m = 1).

The first equality is decided for a random vector with finitely many values (symbolic values and
probabilities): read literally (the variance of the scalar :math:`\|\widehat G\|^2`) it fails;
read as the total variance :math:`E\|\widehat G - G\|^2` (the trace of the covariance, with
:math:`G = E\widehat G`) it holds.  The inequalities follow from (19),
:math:`E\|\widehat G\|^2 = (1-1/m)\|G\|^2 + \nu/m - s` with :math:`s \ge 0`.
"""

from __future__ import annotations

import sympy as sp

from .notation import a_, eq_str, m, nu
from .primitives import Domain, all_hold, prove_equal, prove_inequality
from .registry import Registry, outcome_with_correction
from .sites import declare

__all__ = ["registry", "printed_identity", "corrected_identity"]

registry = Registry()
_q1, _q2 = sp.symbols("q1 q2", positive=True)
_X = sp.symbols("x1:4 y1:4", real=True)          # three values (x_i, y_i) in R^2
_DIST = Domain("a random vector of R^2 with three values (x_i, y_i) of probabilities q1, q2, 1 - q1 - q2",
               box={_q1: (0, sp.Rational(1, 2)), _q2: (0, sp.Rational(1, 2)), **{v: (-2, 2) for v in _X}})
_gsq, _s = sp.symbols("Gsq s", positive=True)


def _moments():
    """E||X||^2, ||E X||^2, E||X - EX||^2 and Var(||X||^2) of the three-valued vector."""
    probs = (_q1, _q2, 1 - _q1 - _q2)
    pts = list(zip(_X[:3], _X[3:]))
    mean = [sum(p * c[i] for p, c in zip(probs, pts)) for i in range(2)]
    sq = [c[0] ** 2 + c[1] ** 2 for c in pts]
    e2 = sum(p * v for p, v in zip(probs, sq))
    e4 = sum(p * v**2 for p, v in zip(probs, sq))
    centred = sum(p * ((c[0] - mean[0]) ** 2 + (c[1] - mean[1]) ** 2) for p, c in zip(probs, pts))
    return e2, mean[0] ** 2 + mean[1] ** 2, centred, e4 - e2**2


def printed_identity():
    """Verdict of Var[||X||^2] = E||X||^2 - ||EX||^2 (the display read literally)."""
    e2, m2, _, var_norm = _moments()
    return prove_equal(var_norm, declare(e2 - m2, "E||G_hat||^2 - ||G||^2 of the display"), _DIST)


def corrected_identity():
    """Verdict of E||X - EX||^2 = E||X||^2 - ||EX||^2 (the total variance)."""
    e2, m2, centred, _ = _moments()
    return prove_equal(centred, e2 - m2, _DIST)


def _chain():
    """(19) as E||G_hat||^2 = (1 - 1/m)||G||^2 + nu/m - s  =>  E||G_hat||^2 - ||G||^2 <= (nu - ||G||^2)/m <= nu/m."""
    e_hat = (1 - 1 / m) * _gsq + nu / m - _s
    mid = declare((nu - _gsq) / m, "(nu - ||G||^2)/m of the display")
    top = declare(nu / m, "nu/m of the display")
    dom = Domain("m >= 1 (m = 1 + a), nu, ||G||^2, s >= 0", box={}, dependent={m: 1 + a_}, to_positive={a_: a_},
                 positive_parameters=(nu, _gsq, _s))
    first = prove_inequality(e_hat - _gsq, mid, dom)
    second = prove_inequality(mid, top, dom)
    at_one = prove_equal(top.subs(m, 1), nu, Domain("nu > 0", box={}, positive_parameters=(nu,)))
    return all_hold(first, second, at_one)


@registry.check("theorem6.batch_variance",
                "Section 4.2, the display after Theorem 6: 'Var[||G_hat||^2] = E[||G_hat||^2] - ||G||^2 <= "
                "(nu - ||G||^2)/m <= nu/m (= nu, if m = 1)'")
def batch_variance():
    chain = _chain()
    printed = all_hold(printed_identity(), chain)
    corrected = all_hold(corrected_identity(), chain)
    st = (eq_str(sp.Symbol("Var[||G_hat||^2]"), sp.Symbol("E||G_hat||^2 - ||G||^2"), paper=False)
          + " <= (nu - ||G||^2)/m <= nu/m")
    return outcome_with_correction(
        st, printed, corrected,
        correction="Var[G_hat] = E||G_hat - G||^2 (the trace of the covariance of G_hat), not Var[||G_hat||^2]",
        consequence="The bound E||G_hat - G||^2 <= nu/m of the batch estimator stands; the variance of the scalar "
                    "||G_hat||^2 needs fourth moments and is not bounded by the display")
