"""The re-graded findings of the audit: each verdict together with the numbers that decide it.

The numbers are recomputed here from the formulas as the paper prints them ((29), (30), (31),
Lemmas 1-2, (50)-(53), Algorithms 4 and 7), with mpmath at 40 digits or exact fractions, not taken
from :mod:`proofs_check`; the test then checks that the finding's verdict (and factor) is the one
those numbers imply.
"""

from __future__ import annotations

import re
from fractions import Fraction

import mpmath as mp
import pytest
import sympy as sp

from proofs_check import run_all

mp.mp.dps = 40
GAMMAS = ("0.5", "0.9", "0.99", "0.999")


@pytest.fixture(scope="module")
def by_id():
    ids = ("f1f2.eq29", "theorem8.part5.nu", "corollary3", "remark10", "remark9.limit", "sec4_2.best_alpha",
           "fig2.optimal_alpha_vs_gamma", "fig2.alpha_half", "sec5.half_beats", "fig7")
    return {f.id: f for prefix in ids for f in run_all(prefix=prefix)}


# ------------------------------------------------------------------------------------------
# the paper's formulas, written out again
# ------------------------------------------------------------------------------------------
def f1_printed(x, g):
    """Eq. (30) exactly as printed."""
    return (((1 - x) ** 2 - (1 - x) * (x - g) - (x - g) ** 2) / ((1 - g) ** 2 * (1 - x) ** 3)
            + x * (x - g) * ((1 - x) + (1 - g * x)) / ((1 - x) ** 3 * (1 - g * x) ** 2))


def f2_printed(x, g):
    """Eq. (31) exactly as printed."""
    return ((1 - g) - 2 * (x - g)) / ((1 - g) * (1 - x) ** 2) + x * (x - g) / ((1 - x) ** 2 * (1 - g * x))


_X, _G = sp.symbols("x g", positive=True)
#: (30) and (31) with the removable (1-x)^k factors cancelled by sympy here (defined at x = 1, alpha = 0).
F1_CANCELLED = sp.lambdify((_X, _G), sp.factor(sp.cancel(sp.together(f1_printed(_X, _G)))), modules="mpmath")
F2_CANCELLED = sp.lambdify((_X, _G), sp.factor(sp.cancel(sp.together(f2_printed(_X, _G)))), modules="mpmath")


def sample_complexity(alpha, g):
    """Fig. 2's quantity nu1 E[H] = f1(gamma^alpha)/(1 - gamma^(1-alpha)) (G = r_max = 1)."""
    return F1_CANCELLED(g**alpha, g) / (1 - g ** (1 - alpha))


def argmin_alpha(g, lo=mp.mpf("0.05"), hi=mp.mpf("0.5")):
    """The minimiser of sample_complexity on [0.05, 0.5] by ternary search (unimodal there), to 1e-30."""
    while hi - lo > mp.mpf("1e-30"):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if sample_complexity(m1, g) < sample_complexity(m2, g):
            hi = m2
        else:
            lo = m1
    return (lo + hi) / 2


def at_x_to_1(f, g):
    """f(x, gamma) as x = gamma^alpha -> 1 (alpha -> 0): at 1 - x = 1e-30 with 150 digits.

    The printed forms cancel like (1-x)^-3, so 150 digits leave ~60 correct ones; the distance to
    the removable singularity adds an O(1e-30) relative error.
    """
    with mp.workdps(150):
        return +f(1 - mp.mpf("1e-30"), mp.mpf(g))


def _factor_value(text, g):
    """Evaluate a finding's factor string (an expression in gamma) at gamma = g."""
    return sp.sympify(text.replace("gamma", "g")).subs(sp.Symbol("g"), sp.Float(str(g), 40))


# ------------------------------------------------------------------------------------------
# eq. (29) rows against the alpha -> 0 limits, and Part V
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("gs", GAMMAS)
def test_eq29_ugpomdp_row_holds_loosely_with_factor_3_over_1_plus_2gamma(by_id, gs):
    g = mp.mpf(gs)
    limit = at_x_to_1(f1_printed, gs)
    printed = 3 / (1 - g) ** 3
    assert limit < printed and mp.almosteq(printed / limit, 3 / (1 + 2 * g), rel_eps=mp.mpf("1e-15"))
    f = by_id["f1f2.eq29.ugpomdp_row_vs_alpha0_limit"]
    assert f.status == "holds_loosely"
    assert mp.almosteq(_factor_value(f.factor, gs), printed / limit, rel_eps=mp.mpf("1e-15"))


@pytest.mark.parametrize("gs", GAMMAS)
def test_eq29_qpgt_row_holds_loosely_with_factor_2_over_1_plus_gamma(by_id, gs):
    g = mp.mpf(gs)
    limit = at_x_to_1(f2_printed, gs) / (1 - g) ** 2
    printed = 2 / (1 - g) ** 4
    assert limit < printed and mp.almosteq(printed / limit, 2 / (1 + g), rel_eps=mp.mpf("1e-15"))
    f = by_id["f1f2.eq29.qpgt_row_vs_alpha0_limit"]
    assert f.status == "holds_loosely"
    assert mp.almosteq(_factor_value(f.factor, gs), printed / limit, rel_eps=mp.mpf("1e-15"))


@pytest.mark.parametrize("gs", GAMMAS)
def test_rpg_row_and_part5_nu_are_one_finding_holding_loosely_by_2_over_1_plus_gamma(by_id, gs):
    g = mp.mpf(gs)
    alpha_row = f2_printed(mp.sqrt(g), g) / (1 - g) ** 2   # alpha-QPGT row at alpha = 1/2
    rpg_row = 2 / ((1 - g) ** 3 * (1 - g * mp.sqrt(g)))
    assert alpha_row < rpg_row
    f = by_id["theorem8.part5.nu"]
    assert f.status == "holds_loosely" and "(29)" in f.source
    # exact forms: the ratio is 2/(1+gamma) up to the 40-digit rounding
    assert mp.almosteq(_factor_value(f.factor, gs), rpg_row / alpha_row, rel_eps=mp.mpf("1e-30"))
    assert not [x for x in by_id if x.startswith("f1f2.eq29.") and "rpg" in x]  # no duplicate finding


# ------------------------------------------------------------------------------------------
# Corollary 3: horizons and the constants (52), (53)
# ------------------------------------------------------------------------------------------
def _mean_geometric(q):
    """E[H] for H - 1 ~ Geom(1 - q), by summing k Pr(H = k) to 4000 terms (q <= 1/2: tail < 1e-1000)."""
    q = Fraction(q)
    return sum((k + 1) * (1 - q) * q**k for k in range(4000))


def test_qpgt_horizon_sentence_holds_as_h1_plus_h2_and_loosely_as_a_pair_count(by_id):
    g = Fraction(1, 2)
    eh = _mean_geometric(g)
    assert abs(2 * eh - 2 / (1 - g)) < Fraction(1, 10**100)              # E[H1 + H2] = 2/(1-gamma)
    assert abs((2 * eh - 1) - (1 + g) / (1 - g)) < Fraction(1, 10**100)  # pairs: (1+gamma)/(1-gamma)
    f = by_id["corollary3.horizon_text.qpgt"]
    assert f.status == "holds"
    assert [r.status for r in f.readings] == ["holds", "holds_loosely"]
    assert _factor_value(f.readings[1].factor, 0.5) == pytest.approx(float(2 / (1 + g)), rel=1e-12)


def test_rpg_horizon_sentence_disagrees_with_algorithm_7_headed_inconsistent_and_holds_as_a_bound(by_id):
    g = Fraction(1, 4)   # sqrt(gamma) = 1/2
    eh1 = _mean_geometric(g)                 # Algorithm 7: H1 - 1 ~ Geom(1 - gamma)
    printed = 1 / (1 - Fraction(1, 2))       # 1/(1 - sqrt(gamma)) = 2
    assert eh1 < printed and abs(printed / eh1 - Fraction(3, 2)) < Fraction(1, 10**100)  # 1 + sqrt(gamma)
    f = by_id["corollary3.horizon_text.rpg"]
    assert f.status == "inconsistent" and [r.status for r in f.readings] == ["inconsistent", "holds_loosely"]
    assert [r.explicit for r in f.readings] == [True, False]   # the printed sentence heads the finding
    assert _factor_value(f.readings[1].factor, 0.25) == pytest.approx(1.5, rel=1e-12)


def _eq50_over_printed(nu, eh, printed_power, g):
    """(50) = 8 L nu E[H] (J*-J0)/eps^4 with L = r_max (G^2+F)/(1-gamma)^2, over the printed 16/(1-gamma)^k."""
    return 8 * nu * eh / (1 - g) ** 2 / (16 / (1 - g) ** printed_power)


def test_eq52_is_headed_inconsistent_because_the_proof_prints_2_over_1_minus_gamma(by_id):
    g = Fraction(3, 10)
    nu = 2 / (1 - g) ** 4                                    # Q-PGT row of (29), G = r_max = 1
    ratios = {"lemma": _eq50_over_printed(nu, 1 / (1 - g), 7, g),
              "text": _eq50_over_printed(nu, 2 / (1 - g), 7, g),
              "sampled": _eq50_over_printed(nu, (1 + g) / (1 - g), 7, g)}
    assert ratios == {"lemma": 1, "text": 2, "sampled": 1 + g}
    f = by_id["corollary3.eq52"]
    assert f.status == "inconsistent" and [r.status for r in f.readings] == ["holds", "inconsistent", "refuted"]
    assert [r.explicit for r in f.readings] == [True, True, False]   # Lemma 1 and the proof's 2/(1-gamma)
    assert not [x for x in by_id if x.startswith("corollary3.eq52.") and "horizon" in x]


def test_eq53_is_headed_inconsistent_because_the_proof_prints_2_over_1_minus_sqrt_gamma(by_id):
    y = Fraction(1, 3)                                       # sqrt(gamma)
    g = y * y
    nu = 2 / ((1 - g) ** 3 * (1 - y**3))                     # RPG row of (29)
    printed = 16 / ((1 - g) ** 5 * (1 - y) * (1 - y**3))
    eh = {"lemma": 1 / (1 - y), "text": 2 / (1 - y), "sampled": 1 / (1 - g) + y / (1 - y)}
    ratios = {k: 8 * nu * v / (1 - g) ** 2 / printed for k, v in eh.items()}
    assert ratios["lemma"] == 1 and ratios["text"] == 2 and ratios["sampled"] == (1 + y + y**2) / (1 + y)
    f = by_id["corollary3.eq53"]
    assert f.status == "inconsistent" and [r.status for r in f.readings] == ["holds", "inconsistent", "refuted"]


def _psi(a):
    """lim_(gamma->1) (1-gamma)^4 nu1 E[H], taken numerically: 1 - gamma = 1e-12."""
    g = 1 - mp.mpf("1e-12")
    return sample_complexity(a, g) * (1 - g) ** 4


def test_ugpomdp_is_best_in_order_but_not_in_bound_once_alpha_ugpomdp_counts(by_id):
    a_star = mp.sqrt(5) - 2
    ratio = _psi(a_star) / _psi(mp.mpf(0))   # alpha-UGPOMDP's (50) over UGPOMDP's, gamma -> 1
    # 1 - gamma = 1e-12 leaves an O(1e-12) relative error in the profile
    assert ratio < 1 and mp.almosteq(ratio, (3 + a_star) / ((1 + a_star) ** 2 * (1 - a_star)) / 3, rel_eps=1e-9)
    f = by_id["corollary3.ugpomdp_best_near_1"]
    assert f.status == "holds" and [r.status for r in f.readings] == ["holds", "refuted"]
    printed = float(re.search(r"psi\(0\) = ([0-9.]+)", f.readings[1].detail).group(1))
    assert printed == pytest.approx(float(ratio), abs=1e-6)  # the detail prints 6 digits


# ------------------------------------------------------------------------------------------
# Remarks 9, 10 and Fig. 7
# ------------------------------------------------------------------------------------------
def test_remark10_limit_holds_for_the_printed_constants_and_not_for_the_sampled_horizons(by_id):
    y = 1 - mp.mpf("1e-15")
    g = y * y
    printed_ratio = (16 / ((1 - g) ** 5 * (1 - y) * (1 - y**3))) / (16 / (1 - g) ** 7)
    nu_rpg, nu_qpgt = 2 / ((1 - g) ** 3 * (1 - y**3)), 2 / (1 - g) ** 4
    sampled_ratio = nu_rpg * (1 / (1 - g) + y / (1 - y)) / (nu_qpgt * (1 + g) / (1 - g))
    # at 1 - sqrt(gamma) = 1e-15 both ratios are within 1e-14 of their limits 4/3 and 1
    assert mp.almosteq(printed_ratio, mp.mpf(4) / 3, rel_eps=1e-13)
    assert mp.almosteq(sampled_ratio, 1, rel_eps=1e-13)
    f = by_id["remark10.limit"]
    assert f.status == "holds" and [r.status for r in f.readings] == ["holds", "refuted"]
    assert "remark10.limit_sampled_horizon" not in by_id and "remark10.factor_above_1" not in by_id


def test_fig7_monotone_with_the_lemma_horizon_but_not_with_the_sampled_one(by_id):
    g = mp.mpf("0.99")

    def sc(a, sampled):
        nu2 = F2_CANCELLED(g**a, g) / (1 - g) ** 2
        eh = 1 / (1 - g) + g ** (1 - a) / (1 - g ** (1 - a)) if sampled else 1 / (1 - g ** (1 - a))
        return nu2 * eh

    lemma = [sc(mp.mpf(a) / 20, False) for a in range(20)]
    assert all(b > a for a, b in zip(lemma, lemma[1:]))
    assert sc(mp.mpf("0.25"), True) < sc(mp.mpf(0), True)
    f = by_id["fig7.sample_complexity_increasing_in_alpha"]
    assert f.status == "holds" and [r.status for r in f.readings] == ["holds", "refuted"]


# ------------------------------------------------------------------------------------------
# Section 4.2 and Fig. 2
# ------------------------------------------------------------------------------------------
def test_best_alpha_for_nu_is_headed_refuted_as_the_sentence_says_the_best_alpha_depends_on_gamma(by_id):
    for gs in GAMMAS:
        g = mp.mpf(gs)
        d_alpha = [mp.diff(lambda a: f1_printed(g**a, g), mp.mpf(a) / 10) for a in range(1, 10)]
        assert all(d < 0 for d in d_alpha)          # nu decreases in alpha at every gamma
    f = by_id["sec4_2.best_alpha_for_nu_depends_on_gamma"]
    # "no explicit best alpha" holds; "it [the best alpha] also depends on gamma" is refuted and, being
    # the printed sentence, heads the finding; "it" = nu (depends on gamma) stays visible as a reading
    assert f.status == "refuted" and [r.status for r in f.readings] == ["holds", "refuted", "holds"]
    assert [r.explicit for r in f.readings] == [True, True, False]


def test_optimal_alpha_varies_literally_but_not_materially(by_id):
    stars = [argmin_alpha(mp.mpf(gs)) for gs in ("0.9", "0.95", "0.99", "0.999")]
    assert all(b > a for a, b in zip(stars, stars[1:]))                  # not constant
    assert mp.mpf("0.229") < stars[0] < stars[-1] < mp.mpf("0.2361")
    fixed = mp.sqrt(5) - 2
    penalty = max(sample_complexity(fixed, mp.mpf(gs)) / sample_complexity(a, mp.mpf(gs)) - 1
                  for gs, a in zip(("0.9", "0.95", "0.99", "0.999"), stars))
    assert penalty < mp.mpf("1e-3")   # far below the 1 % the material reading asks for
    f = by_id["fig2.optimal_alpha_vs_gamma"]
    assert f.status == "holds" and [r.status for r in f.readings] == ["holds", "refuted"]


def test_alpha_half_is_a_loose_good_choice_and_alpha_zero_is_better(by_id):
    ratios, zero_better = [], True
    for e in range(16):
        g = 1 - mp.mpf("0.1") * mp.mpf(10) ** (-mp.mpf(e) / 3)
        best = sample_complexity(argmin_alpha(g), g)
        ratios.append(sample_complexity(mp.mpf("0.5"), g) / best)
        zero_better = zero_better and sample_complexity(mp.mpf(0), g) < sample_complexity(mp.mpf("0.5"), g)
    assert zero_better and mp.mpf("1.12") < min(ratios) <= max(ratios) < mp.mpf("1.13")
    f = by_id["fig2.alpha_half_good_choice"]
    assert f.status == "holds_loosely" and [r.status for r in f.readings] == ["holds_loosely", "refuted"]
    assert float(f.factor) == pytest.approx(float(max(ratios)), abs=5e-5)  # printed to 5 digits


def test_half_beats_zero_is_refuted_because_fig2_ranks_ugpomdp_ahead_at_every_gamma(by_id):
    gaps = [sample_complexity(mp.mpf("0.5"), mp.mpf(gs)) / sample_complexity(mp.mpf(0), mp.mpf(gs)) - 1
            for gs in ("0.99", "0.95")]
    assert all(mp.mpf("0.03") < gap < mp.mpf("0.05") for gap in gaps)   # 3.8 % and 4.2 %
    # independently of the audit's positivity proof: the gap is positive on a grid of gamma in (0, 1)
    grid = [mp.mpf(i) / 50 for i in range(1, 50)] + [1 - mp.mpf(10) ** -e for e in range(2, 7)]
    assert all(sample_complexity(mp.mpf("0.5"), g) > sample_complexity(mp.mpf(0), g) for g in grid)
    f = by_id["sec5.half_beats_zero_per_fig2"]
    assert f.status == "refuted"   # as sec5.fig3_variance_expectation: the analysis ranks them the other way
    assert "ranks alpha = 0 ahead of alpha = 0.5 at every gamma" in f.detail
    for gap in gaps:
        assert f"{mp.nstr(100 * gap, 3)}% above" in f.detail
