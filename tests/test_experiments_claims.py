"""The claims of Section 5 and App. H as the paper words them.

* every claim quotes the paper's sentences verbatim (found in the paper's text after whitespace
  normalisation);
* a sentence about sample complexity / sample efficiency is tested per iteration *and* per
  sampled transition (at a stated budget), each with its own verdict;
* "competitive or even better" and "remains competitive" are non-inferiority at the margin;
* every comparison shows the p-value that decided it and that of the opposite direction;
* "competitive" / "not worse" cannot be supported where the reference learned too little.

The synthetic runs below are drawn with a fixed seed, so every test is deterministic; the
decisions they test are far from the level (p-values below 1e-6 or equal to 1), so the family-wise
error of the Monte Carlo is not what decides them.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from upg_theory.experiments import claims, ranking, report, verdicts
from upg_theory.experiments.claims import CLAIMS, LEARNING_FLOOR
from upg_theory.experiments.training import Instance

from paper_text import paper_text

ALPHA = 0.05
MARGIN = 0.05


def _squash(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


@pytest.fixture(scope="module")
def paper() -> str:
    return _squash(paper_text())


def _by_id(cid):
    return next(c for c in CLAIMS if c.id == cid)


# ----------------------------------------------------------------------------- quotations
def _all_quotes():
    return [(c.id, q) for c in CLAIMS for q in c.quote] + [("ranking", ranking.QUOTE)]


@pytest.mark.parametrize("cid, quote", _all_quotes(), ids=[f"{c}-{i}" for i, (c, _) in
                                                           enumerate(_all_quotes())])
def test_every_claim_quotes_the_paper_verbatim(paper, cid, quote):
    assert len(quote) > 40  # a sentence, not a keyword
    assert _squash(quote) in paper, (cid, quote)


def test_quotation_check_power_a_changed_word_is_not_found(paper):
    quote = _by_id("fig11.gpomdp_2h_competitive").quote[1]
    assert _squash(quote) in paper
    assert _squash(quote.replace("competitive or even better", "competitive or better")) not in paper


def test_every_claim_has_a_quotation_and_says_what_it_does_not_test():
    for c in CLAIMS:
        assert c.quote, c.id
    alpha05 = [c for c in CLAIMS if c.id.startswith("fig3.alpha05")]
    assert {c.kind for c in alpha05} == {"superiority", "noninferiority"}
    for c in alpha05:  # the CartPole / LunarLander half: tested as non-inferiority, split stated
        assert "CartPole" in c.note and "not checkable here" in c.note, c.id


# ----------------------------------------------------------------------------- readings
def _sample_complexity(c) -> bool:
    return any(w in q for q in c.quote for w in ("sample complexity", "sample efficiency"))


def test_sample_complexity_sentences_are_read_per_iteration_and_per_transition():
    groups: dict = {}
    for c in CLAIMS:
        if _sample_complexity(c):
            key = (c.quote, c.statement, c.kind, tuple(c.pairs(0.99)), tuple(c.pairs(0.95)))
            groups.setdefault(key, set()).add(c.axis)
    # 0.5-UGPOMDP outperforms, 0.5-UGPOMDP competitive, Fig. 4, Fig. 9, Fig. 12
    assert len(groups) == 5
    for key, axes in groups.items():
        assert axes == {"iterations", "interactions"}, key[1]
    assert len({c.id for c in CLAIMS}) == len(CLAIMS)


def _instance(key="syn@g0.99", gamma=0.99):
    return Instance(key=key, name="syn", gamma=gamma, mdp=None, theta0=np.zeros((1, 1)),
                    eta=0.1, J0=0.0, J_star=1.0, smoothness0=1.0)


def _runs(rate, per_iteration, R=20, K=30, seed=0, sd=0.01):
    """Runs whose normalised J is 1 - exp(-rate k) plus noise, with ``per_iteration`` transitions
    (fixed) per iteration."""
    rng = np.random.default_rng(seed)
    k = np.arange(K + 1)
    J = 1.0 - np.exp(-rate * k)[None, :] + sd * rng.standard_normal((R, 1))
    J[:, 0] = 0.0
    inter = np.tile(per_iteration * k, (R, 1))
    return J, inter


def test_per_transition_reading_can_refute_what_the_per_iteration_reading_holds():
    """0.5-UGPOMDP learning faster per iteration but sampling four times the transitions per
    iteration: better per iteration, worse at equal numbers of transitions."""
    inst = _instance()
    data = {inst.key: {"alpha_ugpomdp_0.5": _runs(0.4, 400, seed=1),
                       "ugpomdp": _runs(0.2, 100, seed=2)}}
    per_it = claims.evaluate_claim(_by_id("fig3.alpha05_outperforms_ugpomdp"), [inst], data)
    per_tr = claims.evaluate_claim(_by_id("fig3.alpha05_outperforms_ugpomdp_per_transition"),
                                   [inst], data)
    assert per_it.verdict == verdicts.HOLDS and per_tr.verdict == verdicts.REFUTED
    # the budget is the smallest total any run reaches: 30 iterations x 100 transitions
    assert per_it.rows[0]["budget"] is None and per_tr.rows[0]["budget"] == 3000.0


def test_per_transition_statistic_is_the_mean_J_over_the_first_B_transitions_by_hand():
    inst = _instance()
    rng = np.random.default_rng(5)
    R, K = 4, 6
    J = rng.uniform(0.0, 1.0, (R, K + 1))
    inter = np.concatenate([np.zeros((R, 1), int), np.cumsum(rng.integers(1, 7, (R, K)), 1)], 1)
    other = (rng.uniform(0.0, 1.0, (R, K + 1)), inter + 3)
    runs = {"a": (J, inter), "b": other}
    stats, B = claims.statistic(inst, runs, ["a", "b"], "interactions")
    assert B == min(inter[:, -1].min(), other[1][:, -1].min())
    # by hand: the J of the iterate in force on each unit interval [t, t + 1), t < B
    brute = [np.mean([J[i, np.flatnonzero(inter[i] <= t)[-1]] for t in range(int(B))])
             for i in range(R)]
    # the same sums of a few products in another order: rounding level
    np.testing.assert_allclose(stats["a"], brute, rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- non-inferiority
@pytest.mark.parametrize("shift, expected", [(0.2, verdicts.HOLDS), (0.0, verdicts.HOLDS),
                                             (-0.2, verdicts.REFUTED)])
def test_fig11_competitive_or_even_better_is_non_inferiority(shift, expected):
    """GPOMDP(2H) much better than UGPOMDP supports "competitive or even better" (an equivalence
    test refuted it); much worse refutes it."""
    c = _by_id("fig11.gpomdp_2h_competitive")
    assert c.kind == "noninferiority"
    inst = _instance()
    base = _runs(0.2, 100, seed=3)
    better = (np.clip(base[0] + shift * (np.arange(31) > 0), -1, 1), base[1])
    data = {inst.key: {"gpomdp_2H": better, "ugpomdp": _runs(0.2, 100, seed=4)}}
    res = claims.evaluate_claim(c, [inst], data, margin=MARGIN)
    assert res.verdict == expected, res.rows


def _flat(area, R=12, K=4, seed=0):
    rng = np.random.default_rng(seed)
    inter = np.tile(np.arange(K + 1) * 10, (R, 1))
    return np.repeat(area + 0.01 * rng.standard_normal((R, 1)), K + 1, axis=1), inter


@pytest.mark.parametrize("cid", [c.id for c in CLAIMS if c.kind != "superiority"])
def test_competitive_cannot_be_supported_when_the_reference_learned_too_little(cid):
    c = _by_id(cid)
    inst = _instance()
    labels = {x for p in c.pairs(inst.gamma) for x in p}
    low = {inst.key: {lab: _flat(0.5 * LEARNING_FLOOR, seed=i) for i, lab in enumerate(labels)}}
    res = claims.evaluate_claim(c, [inst], low)
    assert res.verdict == verdicts.NOT_CHECKABLE and "learned too little" in res.rows[0]["reason"]
    # power check: the same equal estimators above the floor are found competitive
    high = {inst.key: {lab: _flat(4 * LEARNING_FLOOR, seed=i) for i, lab in enumerate(labels)}}
    assert claims.evaluate_claim(c, [inst], high).verdict == verdicts.HOLDS


# ----------------------------------------------------------------------------- p for / against
def _shifted(shift, n=30, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(shift, 1.0, n), rng.normal(0.0, 1.0, n)


@pytest.mark.parametrize("shift", [1.5, -1.5, 0.1])
def test_superiority_p_for_and_against_are_scipys_one_sided_exact_p_doubled(shift):
    from scipy import stats

    a, b = _shifted(shift, seed=7)
    [row] = claims.decide("superiority", [(a, b)])
    for key, alt in (("p_for", "greater"), ("p_against", "less")):
        one = stats.mannwhitneyu(a, b, alternative=alt, method="exact").pvalue
        # the same exact distribution summed in another order: rounding only
        assert row[key] == pytest.approx(min(1.0, 2 * one), rel=1e-10), key


def test_superiority_p_for_and_against_with_ties_are_the_asymptotic_one_sided_p_doubled():
    from scipy import stats

    a, b = np.repeat([0.0, 1.0, 2.0, 3.0], 5), np.repeat([0.0, 1.0, 1.0, 2.0], 5)
    [row] = claims.decide("superiority", [(a, b)])
    for key, alt in (("p_for", "greater"), ("p_against", "less")):
        one = stats.mannwhitneyu(a, b, alternative=alt, method="asymptotic").pvalue
        # both are the same normal tail with continuity correction: rounding only
        assert row[key] == pytest.approx(min(1.0, 2 * one), rel=1e-10), key


def test_a_refutation_shows_the_p_that_decided_it_and_that_of_the_claim():
    rows = claims.decide("superiority", [_shifted(-1.5, seed=s) for s in range(3)])
    for r in rows:
        assert r["verdict"] == verdicts.REFUTED and r["decided_by"] == "against"
        assert r["p_decisive"] == r["p_holm_against"] <= ALPHA < r["p_opposite"] == r["p_holm"]
    # Holm over the three against-p-values by hand: sorted p times 3, 2, 1, running maximum
    p = np.sort([r["p_against"] for r in rows])
    by_hand = np.maximum.accumulate(np.minimum(1.0, p * np.array([3, 2, 1])))
    np.testing.assert_array_equal(np.sort([r["p_holm_against"] for r in rows]), by_hand)


def test_noninferiority_refutation_shows_a_small_p_against_and_a_large_p_for():
    a, b = _shifted(-2.0, n=40, seed=9)   # times 0.1: a difference of -0.2, SE 0.022
    [row] = claims.decide("noninferiority", [(0.1 * a, 0.1 * b)], margin=MARGIN)
    assert row["verdict"] == verdicts.REFUTED
    assert row["p_holm_against"] < 1e-6 and row["p_holm"] > 0.99


def test_report_bolds_the_deciding_p_and_shows_the_opposite_one():
    inst = _instance()
    data = {inst.key: {"alpha_ugpomdp_0.5": _runs(0.4, 400, seed=1),
                       "ugpomdp": _runs(0.2, 100, seed=2)}}
    res = claims.evaluate_claim(_by_id("fig3.alpha05_outperforms_ugpomdp_per_transition"),
                                [inst], data)
    md = report._comparison_table(res.to_dict())
    head, _, row = md.splitlines()
    cells = [x.strip() for x in row.strip("|").split("|")]
    names = [x.strip() for x in head.strip("|").split("|")]
    got = dict(zip(names, cells))
    r = res.rows[0]
    assert got["p for (Holm)"] == f"{r['p_holm']:.3g}"
    assert got["p against (Holm)"] == f"**{r['p_holm_against']:.3g}**"
    assert got["budget B"] == "3000" and got["verdict"] == "refuted"
    quote = "\n".join(report.quotation(res.to_dict()))
    assert quote.startswith("> Notably, 0.5-UGPOMDP outperforms UGPOMDP") and "per transition" in quote


def test_report_rows_have_as_many_cells_as_the_header_checkable_or_not():
    inst, low = _instance(), _instance("low@g0.99")
    data = {inst.key: {"gpomdp_2H": _flat(0.5, seed=1), "ugpomdp": _flat(0.5, seed=2)},
            low.key: {"gpomdp_2H": _flat(0.01, seed=3), "ugpomdp": _flat(0.01, seed=4)}}
    for cid in ("fig11.gpomdp_2h_competitive",
                "fig12.ugpomdp_not_worse_than_gpomdp_2h_per_interaction"):
        res = claims.evaluate_claim(_by_id(cid), [inst, low], data)
        assert [r["checkable"] for r in res.rows] == [True, False]
        lines = report._comparison_table(res.to_dict()).splitlines()
        assert len({ln.count("|") for ln in lines}) == 1, lines
