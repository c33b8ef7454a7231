r"""Shared constants of Corollary 3 (Appendix G.3) and Remarks 9-10 (Appendix G.1, G.3).

The printed :math:`\nu` of eq. (29) for UGPOMDP, Q-PGT and RPG, the printed sample complexities
(51)-(53), the three readings of :math:`\mathbb{E}[H]`, the lines of the Remark 9 and Remark 10
chains and the :math:`\gamma\to1` profile :math:`\psi(\alpha)` of α-UGPOMDP.  The check modules
:mod:`~proofs_check.corollary3`, :mod:`~proofs_check.remarks` and
:mod:`~proofs_check.figures_claims` all import them from here, so none of them imports another.

RPG quantities are written in :math:`y = \sqrt\gamma` (:math:`\gamma = y^2`), where they are rational:

.. math:: \nu_{\mathrm{RPG}} = \frac{2 G^2 r_{\max}^2}{(1-y^2)^3 (1-y^3)}, \qquad
   (53) = \frac{16 C}{(1-y^2)^5 (1-y)(1-y^3)} .
"""

from __future__ import annotations

import functools

import sympy as sp

from .notation import Y, F, G2, J_gap, alpha, eps, gamma, k, r_max, y
from .primitives import Domain, power_series_sum, prove_equal

__all__ = ["smoothness_L", "NU_PRINTED", "EQ51", "EQ52", "EQ53", "mean_horizon", "expected_horizons",
           "HORIZON_LABELS", "NU_ZHANG", "REMARK9_LINES", "REMARK10_LINES", "YP", "alpha_domain",
           "psi_limit_profile"]

g = gamma

#: The Y domain (0 < y < 1) with the constants G^2 and r_max positive.
YP = Domain(Y.description, box=Y.box, to_positive=Y.to_positive, dependent=Y.dependent,
            positive_parameters=(G2, r_max))


def smoothness_L(gg=g):
    """Lemma 3: the smoothness constant :math:`L = r_{\\max}(G^2 + F)/(1-\\gamma)^2`.

    Parameters
    ----------
    gg : sympy expression, optional
        The discount factor (``gamma`` by default).

    Returns
    -------
    sympy expression
    """
    return r_max * (G2 + F) / (1 - gg) ** 2


#: nu of eq. (29) as printed (gamma = y**2 for RPG).
NU_PRINTED = {
    "ugpomdp": 3 * G2 * r_max**2 / (1 - g) ** 3,
    "qpgt": 2 * G2 * r_max**2 / (1 - g) ** 4,
    "rpg": 2 * G2 * r_max**2 / ((1 - y**2) ** 3 * (1 - y**3)),
}
_C = J_gap * G2 * r_max**3 * (G2 + F) / eps**4
#: Eqs. (51), (52), (53) as printed ((53) in y = sqrt(gamma)).
EQ51 = 24 * _C / (1 - g) ** 6
EQ52 = 16 * _C / (1 - g) ** 7
EQ53 = 16 * _C / ((1 - y**2) ** 5 * (1 - y) * (1 - y**3))


def mean_horizon(q):
    """E[H] for :math:`H - 1 \\sim \\mathrm{Geom}(1 - q)`, by the generating-function sum.

    Parameters
    ----------
    q : sympy expression
        The continuation probability.

    Returns
    -------
    sympy expression
        :math:`\\sum_k (1-q) q^k (k+1) = 1/(1-q)`, summed by :func:`~proofs_check.primitives.power_series_sum`.
    """
    return power_series_sum((1 - q) * q**k * (k + 1), k)[0]


def expected_horizons():
    """E[H] under the three readings, for UGPOMDP (gamma), Q-PGT (gamma) and RPG (y = sqrt(gamma)).

    Returns
    -------
    dict
        ``{estimator: {"lemma": ..., "text": ..., "sampled": ...}}``: Lemmas 1-2 (one horizon), the
        text of the proof of Corollary 3, and E[H1 + H2 - 1] of Algorithms 4 and 7.
    """
    eh1_q, eh2_q = mean_horizon(g), mean_horizon(g)
    eh1_r, eh2_r = mean_horizon(y**2), mean_horizon(y)
    return {
        "ugpomdp": {"lemma": mean_horizon(g), "text": 1 / (1 - g), "sampled": mean_horizon(g)},
        "qpgt": {"lemma": eh2_q, "text": 2 / (1 - g), "sampled": eh1_q + eh2_q - 1},
        "rpg": {"lemma": eh2_r, "text": 2 / (1 - y), "sampled": eh1_r + eh2_r - 1},
    }


#: The readings of E[H] in words, as in :func:`expected_horizons`.
HORIZON_LABELS = {
    "ugpomdp": {"lemma": "1/(1 - gamma)", "text": "1/(1 - gamma)", "sampled": "1/(1 - gamma)"},
    "qpgt": {"lemma": "1/(1 - gamma)", "text": "2/(1 - gamma)", "sampled": "(1 + gamma)/(1 - gamma)"},
    "rpg": {"lemma": "1/(1 - sqrt(gamma))", "text": "2/(1 - sqrt(gamma))",
            "sampled": "1/(1 - gamma) + sqrt(gamma)/(1 - sqrt(gamma))"},
}

#: nu of [61, Theorem 3.4] as quoted in Remark 9.
NU_ZHANG = G2 * r_max**2 / ((1 - y**2) ** 2 * (1 - y) ** 2)

#: The chain of Remark 9 (Appendix G.1), line by line, in y = sqrt(gamma).
REMARK9_LINES = (
    NU_ZHANG / NU_PRINTED["rpg"],
    (1 - y**2) * (1 - y**3) / (2 * (1 - y) ** 2),
    (1 - y) * (1 + y) * (1 - y + y - y**3) / (2 * (1 - y) ** 2),
    (1 + y) * ((1 - y) + y * (1 - y**2)) / (2 * (1 - y)),
    (1 + y) * ((1 - y) + y * (1 - y) * (1 + y)) / (2 * (1 - y)),
    (1 + y) * (1 - y) * (1 + y * (1 + y)) / (2 * (1 - y)),
    (1 + y) * (1 + y**2 + y) / 2,
    (1 + 2 * y**2 + 2 * y + y**3) / 2,
)
#: The chain of Remark 10 (Appendix G.3), (53)/(52) line by line, in y = sqrt(gamma).
REMARK10_LINES = (
    EQ53 / EQ52.subs(g, y**2),
    (1 - y**2) ** 2 / ((1 - y) * (1 - y**3)),
    ((1 - y) * (1 + y)) ** 2 / ((1 - y) * (1 - y) * (1 + y + y**2)),
    (1 + y) ** 2 / (1 + y + y**2),
    (1 + 2 * y + y**2) / (1 + y + y**2),
    1 + y / (1 + y + y**2),
)


def alpha_domain():
    """The domain 0 < alpha < 1 of alpha-UGPOMDP and alpha-QPGT."""
    return Domain("0 < alpha < 1", box={alpha: (0, 1)})


def psi_limit_profile():
    """``(psi, verdict)``: psi = (3+alpha)/((1+alpha)^2 (1-alpha)) = lim_(gamma->1) (1-gamma)^4 nu1 E[H].

    The limit is taken by sympy (gamma = exp(-s), s -> 0+) and compared with psi (Fig. 2 and the
    alpha-UGPOMDP reading of Corollary 3).

    Returns
    -------
    tuple
        ``(psi, Verdict)``.
    """
    psi = (3 + alpha) / ((1 + alpha) ** 2 * (1 - alpha))
    return psi, prove_equal(_psi_limit(), psi, alpha_domain())


@functools.lru_cache(maxsize=None)
def _psi_limit():
    """lim_(s->0+) (1-gamma)^4 nu1 E[H] at gamma = exp(-s), by sympy (pure; shared by several checks)."""
    s = sp.Symbol("s", positive=True)
    gg = sp.exp(-s)
    return sp.limit((1 + gg - gg**2 - gg ** (2 + alpha)) / ((1 - gg) ** 2 * (1 - gg ** (1 + alpha)) ** 2)
                    / (1 - gg ** (1 - alpha)) * (1 - gg) ** 4, s, 0, "+")
